"""acc lead-replay: the recorded estimates replayed through the controller's filter give
back the recorded /acc/lead with the run's settings, and other settings score apart."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from acc_bringup import lead_replay
from acc_bringup.engine import run_in_process
from acc_bringup.errors import RunError
from acc_bringup.lead_replay import (
    find_bags,
    pooled,
    replay_lead,
    scaled_error,
    score_bag,
    supervisor_params_of,
)
from acc_bringup.report import read_series
from acc_controller.lead_filter import LeadFilterParams
from acc_msgs_py import contract, convert
from acc_msgs_py.bag import read_messages
from acc_perception.inference import ModelRange, PairEstimate
from acc_sim.scenario import scenario_from_dict


class _NoisyPerception:
    """The truth plus a Gauss-Markov error (sigma 0.3 m, 0.3 s), no images: a stand-in
    for the ensemble whose errors are correlated from frame to frame."""

    names = ('noisy_truth',)
    needs_images = False
    range = ModelRange(1.0, 25.0, 60.0, True)     # no-lead distance not 3 R: read, not assumed
    path = 'truth with correlated noise'

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.error = 0.0

    def __call__(self, frame: object) -> PairEstimate:
        phi = math.exp(-0.1 / 0.3)
        self.error = phi * self.error + self.rng.normal(0.0, 0.3 * math.sqrt(1 - phi * phi))
        mean = float(frame.headway_m) + self.error       # type: ignore[attr-defined]
        return PairEstimate(mean, 0.09, 0.09, 0.0, (mean,), (0.09,), 0.0)


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 20 s run behind a lead that accelerates at 2 m/s^2 from 10 s, recorded with the
    default filter."""
    scenario = scenario_from_dict({
        'name': 'replay', 'duration_s': 20.0, 'set_speed_mps': 20.0,
        'initial_headway_m': 20.0, 'initial_relative_speed_mps': -2.0,
        'lead': {'profile': 'step', 'speed_mps': 15.0, 'speed_after_mps': 21.0,
                 'step_time_s': 10.0, 'accel_mps2': 2.0}})
    out = tmp_path_factory.mktemp('lead_replay') / 'run' / 'bag'
    run_in_process(scenario, out, perception=_NoisyPerception(5), record_images=False)
    return out


def _recorded(bag: Path) -> list[convert.LeadEstimate]:
    return [convert.lead_from_msg(m) for _t, _s, m in read_messages(bag, [
        contract.LEAD_STATE.name])]


def test_replay_with_the_runs_settings_gives_back_the_recorded_lead_states(bag: Path) -> None:
    """Every replayed /acc/lead equals the recorded one (stamp, status, values to 1e-12);
    the replay reads the range and the no-lead distance from the bag's controller
    diagnostics."""
    series = read_series(bag)
    sup = supervisor_params_of(series)
    assert (sup.lead_range_max_m, sup.no_lead_min_m) == (25.0, 60.0)
    # the controller's diagnostics carry the manoeuvre probability of the filter
    probs = [float(d['filter_manoeuvre_probability'])
             for d in series.diagnostics[contract.DIAG_CONTROLLER]]
    assert len(probs) == 40 and all(0.0 <= x <= 1.0 for x in probs) and max(probs) > 0.5
    got, want = replay_lead(bag, LeadFilterParams(), sup), _recorded(bag)
    assert len(got) == len(want) == 200
    assert [(g.stamp_ns, g.status) for g in got] == [(w.stamp_ns, w.status) for w in want]
    np.testing.assert_allclose(
        [(g.gap_m, g.gap_var_m2, g.rel_speed_mps, g.rel_speed_var_m2s2) for g in got],
        [(w.gap_m, w.gap_var_m2, w.rel_speed_mps, w.rel_speed_var_m2s2) for w in want],
        atol=1e-12, rtol=0)


def test_other_settings_score_apart_and_pool(bag: Path) -> None:
    """The single quiet model with the old 1 s correlation follows the accelerating lead
    worse than the default filter on the same estimates; the pooled score of one bag is
    that bag's score."""
    recorded, default = score_bag(bag, LeadFilterParams())
    assert recorded == default
    _, single = score_bag(bag, LeadFilterParams(manoeuvre_accel_std_mps2=0.0,
                                                measurement_correlation_s=1.0))
    assert single['in_range_count'] == default['in_range_count'] > 100
    assert default['rel_speed_rmse_in_range_mps'] < single['rel_speed_rmse_in_range_mps']
    one = pooled([default])
    assert one['rel_speed_rmse_in_range_mps'] == pytest.approx(
        default['rel_speed_rmse_in_range_mps'])
    assert pooled([]) == {'in_range_count': 0}
    # without the first 5 s (the filter acquiring the lead) fewer frames are scored
    _, late = score_bag(bag, LeadFilterParams(), start_s=5.0)
    assert 0 < late['in_range_count'] <= default['in_range_count'] - 49


def test_the_error_scale_what_if(bag: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--error-scale A moves each estimate to truth + A (mean - truth) with its variance
    times A^2: at 1 the replay is the recorded run's, at 0.25 the gap and relative-speed
    errors shrink (the gap's to well under half); a bad scale, or a bag without the true
    gap it needs, is a named error."""
    assert scaled_error(20.0, 0.16, 19.0, 0.5) == (19.5, 0.04)
    assert scaled_error(18.0, 1.0, 19.0, 2.0) == (17.0, 4.0)
    recorded, same = score_bag(bag, LeadFilterParams(), error_scale=1.0)
    assert same == recorded
    _, better = score_bag(bag, LeadFilterParams(), error_scale=0.25)
    # the filter's in-range calls near the range's edge follow the estimates
    assert abs(better['in_range_count'] - recorded['in_range_count']) <= 5
    assert better['gap_rmse_in_range_m'] < 0.5 * recorded['gap_rmse_in_range_m']
    assert better['rel_speed_rmse_in_range_mps'] < recorded['rel_speed_rmse_in_range_mps']
    sup = supervisor_params_of(read_series(bag))
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(RunError, match='--error-scale must be a finite number > 0'):
            replay_lead(bag, LeadFilterParams(), sup, error_scale=bad)
    real = lead_replay.read_messages
    monkeypatch.setattr(lead_replay, 'read_messages', lambda b, topics: (
        m for m in real(b, topics) if m[0] != contract.GT_HEADWAY.name))
    with pytest.raises(RunError, match='no true gap stamped'):
        replay_lead(bag, LeadFilterParams(), sup, error_scale=0.5)
    assert len(replay_lead(bag, LeadFilterParams(), sup)) == 200    # 1: no truth needed


def test_command_line_writes_the_scores_and_names_bad_input(bag: Path, tmp_path: Path) -> None:
    """acc lead-replay on a folder finds its bag, writes the JSON; an unknown key and a
    folder without a bag exit with status 2 and a named error."""
    out = tmp_path / 'scores.json'
    acc = [sys.executable, '-m', 'acc_bringup.cli', 'lead-replay']
    proc = subprocess.run([*acc, str(bag.parent), '--set', 'manoeuvre_accel_std_mps2=0',
                           '--skip-first', '2', '--error-scale', '0.5', '--json', str(out)],
                          capture_output=True,
                          text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data['filter']['manoeuvre_accel_std_mps2'] == 0 and data['skip_first_s'] == 2
    assert data['error_scale'] == 0.5
    assert len(data['bags']) == 1 and data['pooled']['replayed']['in_range_count'] > 100
    bad = subprocess.run([*acc, str(bag), '--set', 'nonsense=1'], capture_output=True,
                         text=True, timeout=300, check=False)
    assert bad.returncode == 2 and 'RunError' in bad.stderr
    wrong = subprocess.run([*acc, str(bag), '--set', 'gate_nis=abc'], capture_output=True,
                           text=True, timeout=300, check=False)
    assert wrong.returncode == 2 and 'gate_nis must be a float' in wrong.stderr
    assert 'ParameterError' in wrong.stderr and 'Traceback' not in wrong.stderr
    with pytest.raises(RunError, match='no bag'):
        find_bags([tmp_path])
