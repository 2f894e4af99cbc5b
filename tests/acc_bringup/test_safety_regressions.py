"""The two failures of the paper's formulation that the ``safe`` profile exists for, as
closed-loop regressions with the shipped ensemble: the paper's batch start (ego 5 m
behind the lead and 5 m/s faster, v_s 19 m/s, 0.5 s actuator lag) behind a lead that
slows gently from 12 to 8 m/s, in distribution and out of distribution (firetruck in
HardRainSunset). Full braking from t = 0 avoids both; ``paper`` collides in both,
with the default ensemble (``compact_censored_v2``, censored labels), with the
previous default ``compact_censored`` and with the paper-label one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from acc_bringup.batch import full_braking_collision
from acc_bringup.engine import EnsemblePerception, run_in_process
from acc_controller.profiles import profile_params
from acc_controller.supervisor import SupervisorParams
from acc_sim.scenario import Scenario, scenario_from_dict


@pytest.fixture(scope='module', params=['compact_censored', 'compact_censored_v2', 'compact'])
def estimator(request: pytest.FixtureRequest) -> Any:
    from acc_perception.inference import HeadwayEstimator
    return HeadwayEstimator(request.param)


def _slowing_lead(vehicle: str, weather: str) -> Scenario:
    return scenario_from_dict({
        'name': f'slowing_{vehicle}', 'duration_s': 10.0, 'set_speed_mps': 19.0,
        'initial_headway_m': 5.0, 'initial_relative_speed_mps': -5.0,
        'lead': {'profile': 'step', 'speed_mps': 12.0, 'speed_after_mps': 8.0,
                 'step_time_s': 1.0, 'accel_mps2': 1.0},
        'camera': {'vehicle': vehicle, 'weather': weather}, 'seed': 3})


@pytest.mark.parametrize('vehicle, weather', [('sedan', 'ClearNoon'),
                                              ('firetruck', 'HardRainSunset')])
def test_safe_avoids_what_paper_drives_into(tmp_path: Path, estimator: Any, vehicle: str,
                                            weather: str) -> None:
    """Same scenario, same ensemble: ``paper`` collides, ``safe`` does not, and the case
    is physically avoidable (full braking from t = 0 keeps the ego behind)."""
    scenario = _slowing_lead(vehicle, weather)
    assert full_braking_collision(scenario) is None
    outcome = {}
    for profile in ('paper', 'safe'):
        res = run_in_process(scenario, tmp_path / profile / 'bag',
                             perception=EnsemblePerception(estimator), record_images=False,
                             mpc_params=profile_params(profile),
                             sup_params=SupervisorParams(set_speed_mps=19.0))
        outcome[profile] = res
    assert outcome['paper'].collision_time_s is not None
    assert outcome['safe'].collision_time_s is None
    # safe brakes at a_min from its first tick (the first frame: no blind tick)
    assert outcome['safe'].commands[0][1] == -6.0
