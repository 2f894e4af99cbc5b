"""Perception's diagnostics: the trained-range warning and its inputs."""

from __future__ import annotations

from acc_perception.checkpoint import load_checkpoint
from acc_perception.diagnostics import PairStats, outside_trained_range, pair_diagnostics
from acc_perception.inference import PairEstimate, trained_range


def _est(mean_m: float) -> PairEstimate:
    return PairEstimate(mean_m, 0.5, 0.3, 0.2, (mean_m,) * 2, (0.4, 0.6), 0.01)


def _values(msg: object) -> dict[str, str]:
    status = msg.status[0]  # type: ignore[attr-defined]
    return {kv.key: kv.value for kv in status.values}


def test_trained_range_comes_from_the_manifest() -> None:
    """The shipped model says 1-25 m; a manifest without dataset settings says nothing."""
    _ens, manifest = load_checkpoint(None)
    assert trained_range(manifest) == (1.0, 25.0)
    assert trained_range({'archs': []}) is None
    assert trained_range({'dataset': {'settings': {'min_distance_m': 2}}}) is None


def test_outside_the_trained_range_is_a_warning() -> None:
    """Inside the range (ends included): OK; outside: WARN naming the range; no range
    known: always OK."""
    rng = (1.0, 25.0)
    assert not outside_trained_range(1.0, rng) and not outside_trained_range(25.0, rng)
    assert outside_trained_range(27.3, rng) and outside_trained_range(0.4, rng)
    assert not outside_trained_range(80.0, None)

    ok = pair_diagnostics(5, _est(12.0), processed=3, skipped=0, unpaired=0, rejected=0,
                          mean_epistemic_share=0.4, trained_range_m=rng, outside_range=0)
    assert ok.status[0].level == bytes([0]) and ok.status[0].message == 'ok'
    assert _values(ok)['trained_max_m'] == '25' and _values(ok)['trained_min_m'] == '1'

    warn = pair_diagnostics(5, _est(27.3), processed=4, skipped=0, unpaired=0, rejected=0,
                            mean_epistemic_share=0.4, trained_range_m=rng, outside_range=1)
    assert warn.status[0].level == bytes([1])
    assert '27.3 m outside the trained 1-25 m range' in warn.status[0].message
    assert _values(warn)['outside_trained_range_pairs'] == '1'

    unknown = pair_diagnostics(5, _est(80.0), processed=1, skipped=0, unpaired=0, rejected=0,
                               mean_epistemic_share=0.4)
    assert unknown.status[0].level == bytes([0]) and 'trained_max_m' not in _values(unknown)


def test_pair_stats_count_pairs_share_and_out_of_range() -> None:
    """The running counts the node and the engine report: processed pairs, the mean
    epistemic share (0.2 / 0.5 for every pair here) and the out-of-range count."""
    stats = PairStats((1.0, 25.0))
    for mean in (10.0, 27.3, 0.5, 24.0):
        stats.add(_est(mean))
    assert stats.processed == 4 and stats.outside_range == 2
    values = _values(stats.diagnostics(7, _est(24.0), skipped=1, unpaired=2, rejected=3))
    assert values['processed_pairs'] == '4' and values['outside_trained_range_pairs'] == '2'
    assert values['mean_epistemic_share'] == '0.4' and values['skipped_pairs'] == '1'
    assert PairStats(None).outside_range == 0
