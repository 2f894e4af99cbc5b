"""Perception's diagnostics: what each estimate reads as, and the trained-range warning
for models trained without censored labels."""

from __future__ import annotations

import pytest

from acc_perception.checkpoint import load_checkpoint
from acc_perception.diagnostics import PairStats, outside_trained_range, pair_diagnostics
from acc_perception.inference import ModelRange, PairEstimate, model_range, trained_range

CENSORED = ModelRange(1.0, 25.0, 75.0, True)
UNCENSORED = ModelRange(1.0, 25.0, 75.0, False)


def _est(mean_m: float, var_m2: float = 0.5) -> PairEstimate:
    return PairEstimate(mean_m, var_m2, 0.3, 0.2, (mean_m,) * 2, (0.4, 0.6), 0.01)


def _values(msg: object) -> dict[str, str]:
    status = msg.status[0]  # type: ignore[attr-defined]
    return {kv.key: kv.value for kv in status.values}


def _diag(est: PairEstimate, rng: ModelRange | None, **counts: int) -> object:
    return pair_diagnostics(5, est, processed=3, skipped=0, unpaired=0, rejected=0,
                            mean_epistemic_share=0.4, rng=rng, **counts)


def test_range_comes_from_the_manifest() -> None:
    """The paper-label model says 1-25 m without censored training, the censored one
    (the default) says so, the long-range one 1-100 m (empty frames beyond 300 m); a
    manifest without dataset settings says nothing."""
    _ens, manifest = load_checkpoint('compact')
    assert trained_range(manifest) == (1.0, 25.0)
    assert model_range(manifest) == UNCENSORED
    assert model_range(load_checkpoint(None)[1]) == CENSORED
    assert model_range(load_checkpoint('long_range')[1]) == ModelRange(1.0, 100.0, 300.0, True)
    assert trained_range({'archs': []}) is None and model_range({'archs': []}) is None
    assert trained_range({'dataset': {'settings': {'min_distance_m': 2}}}) is None
    old = {'dataset': {'settings': {'min_distance_m': 1, 'max_distance_m': 25}}}
    assert model_range(old) == UNCENSORED


def test_lead_status_in_the_diagnostics() -> None:
    """A censored model's far or empty reading is a normal status (OK) that says so,
    with P(d > R); in range it is 'ok'."""
    ok = _diag(_est(12.0), CENSORED)
    assert ok.status[0].level == bytes([0]) and ok.status[0].message == 'ok'  # type: ignore[attr-defined]
    assert _values(ok)['lead_status'] == 'in_range' and _values(ok)['trained_max_m'] == '25'
    far = _diag(_est(40.0, 100.0), CENSORED)
    assert far.status[0].level == bytes([0])  # type: ignore[attr-defined]
    assert far.status[0].message == 'lead beyond the 25 m range, distance unknown'  # type: ignore[attr-defined]
    assert _values(far)['lead_status'] == 'beyond_range'
    assert float(_values(far)['p_beyond_range']) > 0.9
    empty = _diag(_est(90.0, 400.0), CENSORED)
    assert _values(empty)['lead_status'] == 'no_lead' and empty.status[0].message == 'no lead'  # type: ignore[attr-defined]


def test_uncensored_model_outside_its_range_is_a_warning() -> None:
    """A model trained without far or empty frames: inside the range (ends included)
    OK; outside WARN naming the range; no range known: always OK."""
    rng = (1.0, 25.0)
    assert not outside_trained_range(1.0, rng) and not outside_trained_range(25.0, rng)
    assert outside_trained_range(27.3, rng) and outside_trained_range(0.4, rng)
    assert not outside_trained_range(80.0, None)
    warn = _diag(_est(27.3), UNCENSORED, outside_range=1)
    assert warn.status[0].level == bytes([1])  # type: ignore[attr-defined]
    assert '27.3 m outside the trained 1-25 m range' in warn.status[0].message  # type: ignore[attr-defined]
    assert _values(warn)['outside_trained_range_pairs'] == '1'
    unknown = _diag(_est(80.0), None)
    assert unknown.status[0].level == bytes([0]) and 'trained_max_m' not in _values(unknown)  # type: ignore[attr-defined]


def test_pair_stats_count_pairs_share_statuses_and_out_of_range() -> None:
    """The running counts the node and the engine report: processed pairs, the mean
    epistemic share (0.2 m^2 of each variance here), per-status and out-of-range
    counts."""
    stats = PairStats(CENSORED)
    for mean, var in ((10.0, 0.5), (27.3, 0.5), (0.5, 0.5), (24.0, 0.5), (50.0, 200.0),
                      (120.0, 900.0)):
        stats.add(_est(mean, var))
    assert stats.processed == 6 and stats.outside_range == 4
    assert stats.status_counts == {'in_range': 3, 'beyond_range': 2, 'no_lead': 1}
    values = _values(stats.diagnostics(7, _est(24.0), skipped=1, unpaired=2, rejected=3))
    assert values['processed_pairs'] == '6' and values['outside_trained_range_pairs'] == '4'
    assert values['beyond_range_pairs'] == '2' and values['no_lead_pairs'] == '1'
    share = (4 * 0.2 / 0.5 + 0.2 / 200.0 + 0.2 / 900.0) / 6
    assert float(values['mean_epistemic_share']) == pytest.approx(share, rel=1e-4)
    assert values['skipped_pairs'] == '1'
    assert PairStats(None).outside_range == 0


def test_diagnostics_name_the_inference_path() -> None:
    """The running counts carry the estimator's path into every status; without one
    (an old caller) the key is absent rather than empty."""
    stats = PairStats(CENSORED, 'frozen fp32 (auto: 0.2 GFLOP per pair)')
    est = _est(12.0)
    stats.add(est)
    values = _values(stats.diagnostics(5, est, skipped=0, unpaired=0, rejected=0))
    assert values['inference_path'] == 'frozen fp32 (auto: 0.2 GFLOP per pair)'
    assert 'inference_path' not in _values(_diag(est, CENSORED))
