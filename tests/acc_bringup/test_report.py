"""Run metrics use the run's own parameters (d_s, T_s, trained range), read from its bag."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from acc_bringup.engine import OraclePerception, run_in_process
from acc_bringup.report import (
    DEFAULT_TRAINED_RANGE_M,
    RunSeries,
    read_series,
    run_params,
    summarize,
)
from acc_bringup.summary import (
    EstimationMetrics,
    LeadStateMetrics,
    RunSummary,
    read_summary,
    write_summary,
)
from acc_sim.scenario import scenario_from_dict


def test_unsafe_share_uses_the_time_headway_the_run_was_given(tmp_path: Path) -> None:
    """A run with T_s = 1.5 s (scenario key controller.time_headway_s): the summary's
    unsafe share is the share of frames with d < d_s + 1.5 v, computed here directly from
    the recorded truth, and it differs from the T_s = 0 share."""
    scenario = scenario_from_dict({
        'name': 'spacing', 'duration_s': 6.0, 'set_speed_mps': 10.0,
        'initial_headway_m': 22.0, 'initial_relative_speed_mps': 0.0,
        'lead': {'profile': 'constant', 'speed_mps': 10.0},
        'controller': {'time_headway_s': 1.5}})
    bag = tmp_path / 'bag'
    run_in_process(scenario, bag, perception=OraclePerception(), record_images=False)
    series = read_series(bag)
    summary = summarize(series)
    assert summary['spacing'] == {'stop_distance_m': 15.0, 'time_headway_s': 1.5,
                                  'from': 'bag'}
    n = min(len(series.gt_d), len(series.ego_v))
    d, v = np.array(series.gt_d[:n]), np.array(series.ego_v[:n])
    want = float(np.mean(d < 15.0 + 1.5 * v))
    assert summary['unsafe_share'] == pytest.approx(want)
    assert want > 0.2
    zero = summarize(series, time_headway_s=0.0)
    assert zero['spacing']['from'] == 'argument'
    assert zero['unsafe_share'] == pytest.approx(float(np.mean(d < 15.0))) and \
        zero['unsafe_share'] < summary['unsafe_share']


def test_run_params_fall_back_to_defaults_and_read_perceptions_range() -> None:
    """Without diagnostics the defaults apply and say so; perception's trained range in
    the bag replaces the default one (an inverted range is ignored)."""
    empty = run_params(RunSeries())
    assert (empty.stop_distance_m, empty.time_headway_s, empty.spacing_from) == (
        15.0, 0.0, 'default')
    assert empty.trained_range_m == DEFAULT_TRAINED_RANGE_M
    assert empty.trained_range_from == 'default'
    s = RunSeries(diagnostics={
        'acc/perception': [{'trained_min_m': '2', 'trained_max_m': '60'}],
        'acc/controller': [{'stop_distance_m': '10', 'time_headway_s': 'nan'},
                           {'stop_distance_m': '12', 'time_headway_s': '1'}]})
    rp = run_params(s)
    assert (rp.stop_distance_m, rp.time_headway_s, rp.spacing_from) == (12.0, 1.0, 'bag')
    assert rp.trained_range_m == (2.0, 60.0) and rp.trained_range_from == 'bag'
    bad = RunSeries(diagnostics={'acc/perception': [{'trained_min_m': '30',
                                                     'trained_max_m': '20'}]})
    assert run_params(bad).trained_range_from == 'default'


def _check_keys(value: dict, typed: Any) -> None:
    keys, required = set(value), set(typed.__required_keys__)
    known = required | set(typed.__optional_keys__)
    assert required <= keys, required - keys
    assert keys <= known, keys - known


def _oracle_run(tmp_path: Path, name: str, duration_s: float) -> RunSummary:
    """The summary of an in-process run behind a constant-speed lead, oracle perception."""
    scenario = scenario_from_dict({
        'name': name, 'duration_s': duration_s, 'set_speed_mps': 12.0,
        'initial_headway_m': 20.0, 'initial_relative_speed_mps': 0.0,
        'lead': {'profile': 'constant', 'speed_mps': 10.0}})
    run_in_process(scenario, tmp_path / 'bag', perception=OraclePerception(),
                   record_images=False)
    return summarize(read_series(tmp_path / 'bag'))


def test_summaries_match_their_types_and_round_trip(tmp_path: Path) -> None:
    """What summarize builds key by key has exactly the keys RunSummary declares (for a
    run with every kind of data and for an empty bag; ``wall_s`` comes from acc cases and
    ``dds_overhead`` from report() on a lockstep DDS run), and write/read round-trips it."""
    full = _oracle_run(tmp_path, 'typed', 3.0)
    _check_keys(dict(full), RunSummary)
    assert set(full) == (RunSummary.__required_keys__ | RunSummary.__optional_keys__) \
        - {'wall_s', 'dds_overhead'}
    _check_keys(dict(full['estimation']), EstimationMetrics)
    _check_keys(dict(full['lead_state']), LeadStateMetrics)
    empty = summarize(RunSeries())
    _check_keys(dict(empty), RunSummary)
    write_summary(tmp_path / 'summary.json', full)
    assert read_summary(tmp_path / 'summary.json') == full


def test_lead_state_metrics_of_a_run_without_lead_states() -> None:
    """A run (or a window of one) with ground truth but no /acc/lead state scores zero
    frames instead of failing (the empty in-range flags are booleans, not floats)."""
    from acc_bringup.report import frame_metrics, lead_state_metrics

    series = RunSeries(gt_t=[0.0, 0.1, 0.2], gt_d=[20.0, 19.9, 19.8], ego_t=[0.0, 0.1, 0.2],
                       ego_v=[10.0, 10.0, 10.0], lead_t=[0.0, 0.1, 0.2],
                       lead_v=[9.0, 9.0, 9.0])
    assert lead_state_metrics(series, frame_metrics(series)) == {'count': 0,
                                                                  'in_range_count': 0}


def test_human_summary_names_the_largest_budget_stages(tmp_path: Path) -> None:
    """With a latency budget, the summary names its largest stages by median, inference
    left out (it is not overhead); without one, no such line."""
    from acc_bringup.latency import latency_budget
    from acc_bringup.report import BUDGET_LINE_STAGES, human_summary

    summary = _oracle_run(tmp_path, 'budget', 1.0)
    assert 'largest stages' not in human_summary(summary)
    ms = 1_000_000
    waits = [{'stamp_ns': k, 'frame_mono_ns': 100 * ms * k,
              'image_called_mono_ns': 100 * ms * k + 2 * ms} for k in range(3)]
    # frame built 2 ms, image delivery 3, conversion 0.5, hand-over 1, inference 44,
    # estimate built 0.25; estimate publish() not logged
    estimates = {k: {'received': 100 * ms * k + 5 * ms,
                     'converted': 100 * ms * k + 5 * ms + ms // 2,
                     'taken': 100 * ms * k + 6 * ms + ms // 2,
                     'inferred': 100 * ms * k + 50 * ms + ms // 2,
                     'called': 100 * ms * k + 50 * ms + 3 * ms // 4} for k in range(3)}
    summary['dds_overhead'] = {'budget': latency_budget(waits, estimates, {})}
    line = [x for x in human_summary(summary).splitlines() if 'largest stages' in x]
    # the three largest of the five measured overhead stages; inference is not overhead
    assert BUDGET_LINE_STAGES == 3
    assert line == ['  largest stages (medians): image delivery 3.00 ms, frame built '
                    '2.00 ms, hand-over 1.00 ms (summary.json: dds_overhead.budget)']
