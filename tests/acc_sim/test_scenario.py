"""Scenario validation and the shipped scenarios."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from acc_sim.errors import ScenarioError
from acc_sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

BASE = {'name': 't', 'duration_s': 10.0, 'set_speed_mps': 20.0, 'initial_headway_m': 20.0,
        'initial_relative_speed_mps': -2.0, 'lead': {'profile': 'constant', 'speed_mps': 15.0}}


@pytest.mark.parametrize('name', sorted(p.stem for p in SCENARIO_DIR.glob('*.yaml')))
def test_shipped_scenarios_load(name: str) -> None:
    """Every shipped scenario is valid."""
    assert load_scenario(name).name == name


def test_step_scenario_is_the_papers_example() -> None:
    """Lead slower than v_s = 20 m/s, then above it."""
    s = load_scenario('step')
    assert s.set_speed_mps == 20.0
    assert s.profile.speed_at(0.0) < 20.0 < s.profile.speed_at(s.duration_s)
    assert s.initial_ego_speed_mps == pytest.approx(20.0)


@pytest.mark.parametrize(('change', 'match'), [
    ({'bogus': 1}, 'bogus'), ({'duration_s': -1.0}, 'duration_s'),
    ({'set_speed_mps': 99.0}, 'set_speed_mps'), ({'initial_headway_m': 0.0}, 'initial_headway_m'),
    ({'seed': 1.5}, 'seed'), ({'camera': {'vehicle': 'bus'}}, 'vehicle'),
    ({'camera': {'weather': 'Snow'}}, 'weather'), ({'lead': {'profile': 'nope'}}, 'profile'),
    ({'initial_relative_speed_mps': 30.0}, 'negative'), ({'duration_s': 'long'}, 'duration_s'),
])
def test_invalid_values_are_named(change: dict[str, object], match: str) -> None:
    """Unknown keys and out-of-range values raise ScenarioError naming the key."""
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict({**BASE, **change})


def test_missing_key_and_file(tmp_path: Path) -> None:
    """A missing key or file is reported."""
    data = dict(BASE)
    del data['lead']
    with pytest.raises(ScenarioError, match='lead'):
        scenario_from_dict(data)
    with pytest.raises(ScenarioError, match='no scenario'):
        load_scenario(tmp_path / 'none.yaml')


def test_csv_path_relative_to_file(tmp_path: Path) -> None:
    """lead.csv resolves against the scenario's folder."""
    (tmp_path / 'lead.csv').write_text('time_s,speed_mps\n0,12\n5,14\n')
    (tmp_path / 's.yaml').write_text(yaml.safe_dump({**BASE, 'lead': {'profile': 'csv',
                                                                       'csv': 'lead.csv'}}))
    assert load_scenario(tmp_path / 's.yaml').profile.speed_at(5.0) == pytest.approx(14.0)
