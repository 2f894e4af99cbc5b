"""Stereo pairing by exact stamp and the newest-pair slot."""

from __future__ import annotations

from acc_perception.pairing import StereoPairer


def test_pairs_by_exact_stamp() -> None:
    """Left and right with the same stamp make a pair; others wait."""
    p: StereoPairer[str] = StereoPairer()
    p.add('left', 1, 'L1')
    assert p.take(0.0) is None
    p.add('right', 2, 'R2')
    p.add('right', 1, 'R1')
    pair = p.take(0.0)
    assert pair is not None and (pair.stamp_ns, pair.left, pair.right) == (1, 'L1', 'R1')


def test_newest_pair_wins_and_skips_are_counted() -> None:
    """Untaken pairs are replaced by newer ones, never queued."""
    p: StereoPairer[int] = StereoPairer()
    for k in range(5):
        p.add('left', k, k)
        p.add('right', k, k)
    pair = p.take(0.0)
    assert pair is not None and pair.stamp_ns == 4
    assert p.skipped == 4 and p.take(0.0) is None


def test_unpaired_frames_dropped_and_counted() -> None:
    """Orphans beyond the buffer, and halves older than a completed pair, are dropped."""
    p: StereoPairer[int] = StereoPairer(capacity=3)
    for k in range(6):
        p.add('left', k, k)
    assert p.unpaired == 3
    p.add('left', 10, 10)
    p.add('right', 10, 10)
    assert p.unpaired == 3 + 3
    assert p.take(0.0).stamp_ns == 10  # type: ignore[union-attr]
    assert p.add('right', 5, 5) is False     # older than the pair already processed
    assert p.unpaired == 3 + 3 and p.stale == 1
