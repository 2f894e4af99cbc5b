"""Case-study plumbing: the full-braking bound and the batch's avoidable-collision count."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from acc_bringup.cases import batch_scenarios, full_braking_collision, open_loop_collision
from acc_sim.plant import PlantParams
from acc_sim.scenario import Scenario, scenario_from_dict
from acc_sim.simcore import SimParams


def _scenario(headway: float, rel_speed: float, lead: dict[str, object]) -> Scenario:
    return scenario_from_dict({'name': 't', 'duration_s': 8.0, 'set_speed_mps': 20.0,
                               'initial_headway_m': headway,
                               'initial_relative_speed_mps': rel_speed, 'lead': lead})


@pytest.mark.parametrize('tau', [0.0, 0.5])
def test_full_braking_bound(tau: float) -> None:
    """A far, steady lead: no collision. A close lead with a 6 m/s closing speed collides
    under full braking once the lag delays it, and then under any weaker constant
    braking too; a start that full braking survives can still be lost by braking less."""
    params = SimParams(plant=PlantParams(actuator_tau_s=tau))
    steady = {'profile': 'constant', 'speed_mps': 15.0}
    assert full_braking_collision(_scenario(40.0, -5.0, steady), params) is None
    tight = _scenario(3.5, -6.0, steady)          # needs 3 m at a_min with no lag
    hit = full_braking_collision(tight, params)
    assert (hit is not None) == (tau > 0)
    if hit is not None:
        assert 0 < hit.time_s < 2.0
        assert all(open_loop_collision(tight, a, params) is not None for a in (-5.0, -3.0, 0.0))
    else:
        assert open_loop_collision(tight, -3.0, params) is not None


def test_batch_reports_avoidable_collisions(tmp_path: Path) -> None:
    """``acc cases batch`` (oracle only, short cases): the unavoidable cases are exactly
    those where full braking collides, and every oracle collision outside them is counted
    as avoidable, in the JSON and in the table."""
    out = tmp_path / 'cases'
    proc = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'cases', 'batch',
                           '--count', '6', '--duration', '4', '--controllers', 'oracle',
                           '--out', str(out)], capture_output=True, text=True, timeout=600,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads((out / 'cases.json').read_text())['batch']
    scenarios, _ = batch_scenarios(6, seed=1, duration_s=4.0)
    expected = [k for k, sc in enumerate(scenarios)
                if full_braking_collision(sc, SimParams()) is not None]
    assert report['unavoidable_cases'] == expected
    oracle = report['oracle']
    # the pooled metrics have exactly the keys PooledMetrics declares (less the histograms)
    from acc_bringup.summary import PooledMetrics
    assert set(oracle) == set(PooledMetrics.__required_keys__)
    collided = [k for k in range(6)
                if json.loads((out / 'batch' / f'batch_{k:02d}' / 'oracle' / 'summary.json')
                              .read_text())['collision']]
    assert oracle['collisions'] == len(collided)
    assert oracle['avoidable_collision_cases'] == [k for k in collided if k not in expected]
    assert set(expected) <= set(collided)       # nothing beats full braking
    table = (out / 'RESULTS.md').read_text()
    assert 'in avoidable cases' in table and f'{len(expected)} of the 6 cases' in table


def test_controller_names() -> None:
    """Every controller name is a profile on a perception, _aeb adds the emergency
    layer, and an unknown name lists the known ones."""
    from acc_bringup.cases import KNOWN_CONTROLLERS, controller_spec

    assert controller_spec('safe') == ('safe', 'ensemble', False)
    assert controller_spec('paper') == ('paper', 'ensemble', False)
    assert controller_spec('certainty_equivalent') == ('safe', 'mean', False)
    assert controller_spec('paper_oracle_aeb') == ('paper', 'truth', True)
    assert len(KNOWN_CONTROLLERS) == 12
    with pytest.raises(ValueError, match='known: safe'):
        controller_spec('ensemble')


def test_ood_condition_changes_only_the_camera() -> None:
    """The ood condition puts the firetruck in HardRainSunset on the same case: same
    lead trace, start and seed."""
    from acc_bringup.cases import with_condition

    sc = batch_scenarios(1, seed=1, duration_s=10.0)[0][0]
    ood = with_condition(sc, 'ood')
    assert (ood.vehicle.value, ood.weather.value) == ('firetruck', 'HardRainSunset')
    assert ood.profile is sc.profile and ood.seed == sc.seed
    assert ood.initial_headway_m == sc.initial_headway_m
    assert with_condition(sc, 'in_distribution') is sc
