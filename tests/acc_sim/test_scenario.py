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
    ({'camera': {'rig': 'fisheye'}}, 'camera.rig'), ({'checkpoint': ''}, 'checkpoint'),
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


def test_overrides_change_a_loaded_scenario() -> None:
    """KEY=VALUE overrides: values read as YAML, camera and lead merged key by key,
    everything else as in the file."""
    base = load_scenario('step')
    s = load_scenario('step', ['seed=3', 'camera.weather=Fog', 'lead.speed_after_mps=28',
                               'duration_s=40'])
    assert (s.seed, s.weather.value, s.vehicle.value, s.duration_s) == (3, 'Fog', 'sedan', 40.0)
    assert s.lead == {**base.lead, 'speed_after_mps': 28}
    assert s.profile.speed_at(39.0) == pytest.approx(28.0)
    assert (s.set_speed_mps, s.initial_headway_m) == (base.set_speed_mps, base.initial_headway_m)
    assert load_scenario('step', []) == base


def test_override_of_the_lead_profile_starts_a_new_lead() -> None:
    """lead.profile=... drops the old profile's keys, whatever the order of the rest;
    a whole mapping works too."""
    sine = ['lead.mean_mps=20', 'lead.amplitude_mps=4', 'lead.period_s=20', 'lead.profile=sine']
    s = load_scenario('step', sine)
    assert s.lead == {'profile': 'sine', 'mean_mps': 20, 'amplitude_mps': 4, 'period_s': 20}
    assert s.profile.speed_at(5.0) == pytest.approx(24.0)
    whole = load_scenario('step', ['lead={profile: constant, speed_mps: 12}'])
    assert whole.lead == {'profile': 'constant', 'speed_mps': 12}


@pytest.mark.parametrize(('items', 'match'), [
    (['seed'], 'not KEY=VALUE'), (['=3'], 'not KEY=VALUE'), (['bogus=1'], 'bogus'),
    (['seed=1.5'], 'seed'), (['camera.colour=red'], 'camera'),
    (['camera.weather=Snow'], 'weather'), (['lead.speed_mps=abc'], 'lead.speed_mps'),
    (['lead.profile=sine'], 'lead.mean_mps is required'), (['lead.extra=1'], 'lead.extra'),
    (['seed=[1'], 'not YAML'), (['a.b.c=1'], 'dotted'), (['name.x=1'], 'dotted'),
    (['set_speed_mps=99'], 'set_speed_mps'), (['lead=3'], 'lead must be a mapping'),
])
def test_bad_overrides_are_named(items: list[str], match: str) -> None:
    """A malformed override, an unknown key or a bad value is a ScenarioError naming it."""
    with pytest.raises(ScenarioError, match=match):
        load_scenario('step', items)


def test_override_paths_resolve_against_the_current_folder(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A relative lead.csv given as an override is read from where the command runs."""
    (tmp_path / 'mine.csv').write_text('time_s,speed_mps\n0,11\n5,13\n')
    monkeypatch.chdir(tmp_path)
    s = load_scenario('step', ['lead.profile=csv', 'lead.csv=mine.csv'])
    assert s.lead['csv'] == str(tmp_path / 'mine.csv')
    assert s.profile.speed_at(5.0) == pytest.approx(13.0)


def test_to_dict_round_trips_from_any_folder(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """to_dict (what ``acc run`` writes as scenario.yaml) loads back to the same scenario,
    with the file's relative lead.csv made absolute."""
    (tmp_path / 'lead.csv').write_text('time_s,speed_mps\n0,12\n5,14\n')
    (tmp_path / 's.yaml').write_text(yaml.safe_dump({**BASE, 'lead': {'profile': 'csv',
                                                                       'csv': 'lead.csv'}}))
    s = load_scenario(tmp_path / 's.yaml', ['seed=4'])
    data = s.to_dict()
    assert data['lead']['csv'] == str(tmp_path / 'lead.csv') and data['seed'] == 4
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    (elsewhere / 'copy.yaml').write_text(yaml.safe_dump(data))
    again = load_scenario(elsewhere / 'copy.yaml')
    assert again.to_dict() == data
    assert again.profile.speed_at(5.0) == pytest.approx(14.0)


def test_controller_profile_key_and_override() -> None:
    """controller.profile selects the controller profile (safe by default), survives
    to_dict, can be overridden with --set, and a bad one is a ScenarioError naming it."""
    sc = load_scenario('step')
    assert sc.controller_profile == 'safe'
    paper = load_scenario('step', ['controller.profile=paper'])
    assert paper.controller_profile == 'paper'
    assert scenario_from_dict(paper.to_dict()).controller_profile == 'paper'
    with pytest.raises(ScenarioError, match='controller.profile'):
        load_scenario('step', ['controller.profile=fast'])
    with pytest.raises(ScenarioError, match='controller'):
        load_scenario('step', ['controller.slack=priority'])


def test_controller_spacing_keys() -> None:
    """controller.stop_distance_m and controller.time_headway_s are optional numbers that
    survive to_dict and --set; absent, the profile's own values apply; bad ones are
    ScenarioErrors naming the key."""
    sc = load_scenario('step')
    assert sc.controller_overrides() == {}
    assert 'time_headway_s' not in sc.to_dict()['controller']
    spaced = load_scenario('step', ['controller.time_headway_s=1.5',
                                    'controller.stop_distance_m=10'])
    assert spaced.controller_overrides() == {'stop_distance_m': 10.0, 'time_headway_s': 1.5}
    assert scenario_from_dict(spaced.to_dict()).controller_overrides() == \
        spaced.controller_overrides()
    for bad in ('controller.time_headway_s=-1', 'controller.time_headway_s=.nan',
                'controller.stop_distance_m=fast', 'controller.stop_distance_m=true'):
        with pytest.raises(ScenarioError, match='controller.(time_headway_s|stop_distance_m)'):
            load_scenario('step', [bad])


def test_rig_and_checkpoint_keys(tmp_path: Path) -> None:
    """camera.rig picks the simulator's rig (the long-range one renders 448 x 224); a
    relative checkpoint path resolves against the scenario's folder, a shipped name
    stays a name, and both survive to_dict."""
    from acc_sim.simcore import SimCore

    hw = load_scenario('highway_approach')
    assert hw.rig == 'long_range' and hw.checkpoint == 'long_range'
    assert hw.resolved_checkpoint == 'long_range'
    core = SimCore(hw)
    assert (core.rig.width_px, core.rig.height_px) == (448, 224)
    assert SimCore(load_scenario('short')).rig.width_px == 224
    (tmp_path / 'ckpt').mkdir()
    path = tmp_path / 's.yaml'
    path.write_text(yaml.safe_dump({**BASE, 'checkpoint': 'ckpt'}))
    s = load_scenario(path)
    assert s.resolved_checkpoint == str(tmp_path / 'ckpt')
    again = scenario_from_dict(s.to_dict())
    assert again.checkpoint == str(tmp_path / 'ckpt') and again.rig == 'default'
