"""Issue #13's closed-loop case: the long-range camera and its ensemble with the safe
controller, closing at 28 m/s on a 12 m/s lead from 150 m (in process)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acc_bringup.engine import EnsemblePerception, run_in_process
from acc_bringup.report import read_series, summarize
from acc_perception.inference import HeadwayEstimator
from acc_sim.scenario import load_scenario


def test_highway_approach_with_the_long_range_model(tmp_path: Path) -> None:
    """No collision, never inside d_s, and the controller reads the estimates against
    the long-range model's 100 m range (beyond-range readings first, then a track), and
    a comfortable approach: the vehicle's peak deceleration within ISO 15622's 3.5 m/s^2
    (the safe profile's approach cap; without it the paper's 3 s horizon braked at 3.9
    m/s^2)."""
    scenario = load_scenario('highway_approach')
    estimator = HeadwayEstimator(scenario.checkpoint)
    res = run_in_process(scenario, tmp_path / 'bag', perception=EnsemblePerception(estimator),
                         record_images=False)
    assert res.collision_time_s is None
    series = read_series(tmp_path / 'bag')
    summary = summarize(series)
    d_s = summary['spacing']['stop_distance_m']
    assert summary['min_headway_m'] >= d_s, summary['min_headway_m']
    # the vehicle's deceleration (the plant lags the commands by its actuator's 0.5 s)
    v, t = np.array(series.ego_v), np.array(series.ego_t)
    accel = np.diff(v) / np.diff(t)
    assert accel.min() >= -3.5, accel.min()
    assert v[-1] < 14.0                     # it came down to the lead's speed
    statuses = [d.get('lead_status') for d in series.diagnostics['acc/controller']]
    assert statuses[0] == 'beyond_range' and statuses[-1] == 'in_range'
    assert summary['trained_range_m']['max'] == 100.0
