"""``acc batch``: the metrics on hand-computed trajectories, the full-braking bound, the
lead sources, a small batch end to end with every controller, resuming, determinism,
the Dask executor and the equality with ``acc run --in-process``."""

from __future__ import annotations

import calendar
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from acc_bringup.batch import (
    BASE_CONTROLLERS,
    KNOWN_CONTROLLERS,
    BatchError,
    BatchSpec,
    aggregate,
    case_record,
    controller_settings,
    controller_spec,
    full_braking_collision,
    generate_cases,
    generated_scenarios,
    job_key,
    lead_traces,
    open_loop_collision,
    run_batch,
    with_condition,
)
from acc_bringup.report import RunSeries
from acc_sim.plant import PlantParams
from acc_sim.profiles import HIGHD_MIN_STD_MPS
from acc_sim.scenario import Scenario, load_scenario, scenario_from_dict
from acc_sim.simcore import SimParams


def _series(d: list[float], v: list[float], v_lead: list[float], dt: float = 0.1) -> RunSeries:
    t = [k * dt for k in range(len(d))]
    return RunSeries(gt_t=t, gt_d=d, ego_t=t, ego_v=v, lead_t=t, lead_v=v_lead,
                     set_speed=20.0)


def _record(series: RunSeries, avoidable: bool = True) -> dict[str, Any]:
    return case_record(series, scenario='hand', controller='safe', condition='in_distribution',
                       avoidable=avoidable)


def test_metrics_when_the_lead_is_faster_and_the_start_is_safe() -> None:
    """A lead 2 m/s faster, 20 m ahead (d_s = 15 m): the time to collision is infinite
    at every frame (no finite ToC at all), the time to safety is 0 (safe at the start),
    and a constant ego speed has zero jerk everywhere after it."""
    n = 30
    d = [20.0 + 0.2 * k for k in range(n)]
    rec = _record(_series(d, [18.0] * n, [20.0] * n))
    assert rec['ttc_finite_frames'] == 0 and rec['ttc_above_4s_finite_frames'] == 0
    assert rec['ttc_below_2s_share'] == 0.0 and rec['min_ttc_s'] is None
    assert rec['time_to_safety_s'] == 0.0
    assert rec['frames_after_safety'] == n - 2 and rec['jerk_ok_frames_after_safety'] == n - 2
    assert not rec['collision'] and rec['min_headway_m'] == pytest.approx(20.0)
    assert rec['mean_speed_mps'] == pytest.approx(18.0)
    assert rec['speed_rmse_mps'] is None          # the lead is never faster than v_s = 20


def test_metrics_of_a_closing_ego_by_hand() -> None:
    """Closing at 2 m/s from 12 m: ToC = d / 2 at each frame, so it exceeds 4 s while
    d > 8 m; never safe (d < 15 m throughout), so no frame counts as after safety."""
    n = 21
    d = [12.0 - 0.2 * k for k in range(n)]        # 12 m down to 8 m
    rec = _record(_series(d, [12.0] * n, [10.0] * n))
    assert rec['ttc_finite_frames'] == n
    assert rec['ttc_above_4s_finite_frames'] == sum(1 for x in d if x / 2.0 > 4.0 + 1e-12)
    assert rec['ttc_below_4s_share'] == pytest.approx(
        sum(1 for x in d if x / 2.0 < 4.0 - 1e-12) / n)
    assert rec['min_ttc_s'] == pytest.approx(4.0)
    assert rec['time_to_safety_s'] is None and rec['frames_after_safety'] == 0
    assert rec['unsafe_share'] == 1.0


def test_time_to_safety_and_jerk_after_it_by_hand() -> None:
    """Safe from t = 1.0 s on (d crosses 15 m there); the ego brakes at -1 m/s^2 for
    1 s from t = 2 s: the speed's second difference is +-10 m/s^3 at the two corners
    of that ramp and 0 elsewhere, so 2 of the frames after safety break the 2 m/s^3
    bound."""
    n = 40
    d = [10.0 + 0.5 * k for k in range(n)]
    v = [20.0 - max(0.0, min(k * 0.1 - 2.0, 1.0)) for k in range(n)]
    rec = _record(_series(d, v, [25.0] * n))
    assert rec['time_to_safety_s'] == pytest.approx(1.0)
    after = sum(1 for k in range(1, n - 1) if k * 0.1 >= 1.0 - 1e-9)
    assert rec['frames_after_safety'] == after
    assert rec['jerk_ok_frames_after_safety'] == after - 2


def test_aggregate_pools_frames_and_names_avoidable_collisions() -> None:
    """Pooled shares weight each case by its frames; time to safety counts cases;
    collisions in unavoidable cases are not counted as avoidable."""
    base = {'controller': 'safe', 'condition': 'ood', 'min_ttc_s': 1.0,
            'jerk_p95_abs_mps3': 1.0, 'controller_fallback_ticks': 0, 'wall_s': 1.0,
            'speed_rmse_mps': None}
    recs = [
        {**base, 'scenario': 'a', 'collision': True, 'avoidable': False, 'frames': 100,
         'min_headway_m': 0.0, 'ttc_below_2s_share': 0.5, 'ttc_below_4s_share': 0.5,
         'ttc_finite_frames': 50, 'ttc_above_4s_finite_frames': 0, 'time_to_safety_s': None,
         'unsafe_share': 1.0, 'frames_after_safety': 0, 'jerk_ok_frames_after_safety': 0,
         'mean_speed_mps': 10.0},
        {**base, 'scenario': 'b', 'collision': True, 'avoidable': True, 'frames': 300,
         'min_headway_m': 0.0, 'ttc_below_2s_share': 0.0, 'ttc_below_4s_share': 0.1,
         'ttc_finite_frames': 150, 'ttc_above_4s_finite_frames': 135,
         'time_to_safety_s': 3.0, 'unsafe_share': 0.1, 'frames_after_safety': 200,
         'jerk_ok_frames_after_safety': 190, 'mean_speed_mps': 20.0},
        {**base, 'scenario': 'c', 'collision': False, 'avoidable': True, 'frames': 100,
         'min_headway_m': 4.0, 'ttc_below_2s_share': 0.0, 'ttc_below_4s_share': 0.0,
         'ttc_finite_frames': 0, 'ttc_above_4s_finite_frames': 0, 'time_to_safety_s': 5.0,
         'unsafe_share': 0.0, 'frames_after_safety': 100, 'jerk_ok_frames_after_safety': 100,
         'mean_speed_mps': 20.0},
    ]
    a = aggregate(recs)['safe/ood']
    assert (a['collisions'], a['avoidable_collisions'], a['avoidable_cases']) == (2, 1, 2)
    assert a['avoidable_collision_cases'] == ['b'] and a['collision_cases'] == ['a', 'b']
    assert a['ttc_above_4s_share_of_finite'] == pytest.approx(135 / 200)
    assert a['ttc_below_2s_share'] == pytest.approx(50 / 500)
    assert a['time_to_safety_within_4s_share'] == pytest.approx(1 / 3)
    assert a['never_safe_cases'] == 1
    assert a['jerk_ok_after_safety_share'] == pytest.approx(290 / 300)
    assert a['mean_speed_mps'] == pytest.approx((1000 + 6000 + 2000) / 500)


def _scenario(headway: float, rel_speed: float, lead: dict[str, object],
              duration: float = 8.0) -> Scenario:
    return scenario_from_dict({'name': 't', 'duration_s': duration, 'set_speed_mps': 20.0,
                               'initial_headway_m': headway,
                               'initial_relative_speed_mps': rel_speed, 'lead': lead})


@pytest.mark.parametrize(('headway', 'collides'), [(2.8, True), (3.2, False)])
def test_full_braking_bound_by_hand(headway: float, collides: bool) -> None:
    """No lag, a steady lead and 6 m/s of closing speed: braking at a_min = -6 m/s^2
    closes the gap by v^2 / (2 |a|) = 3 m before the speeds match."""
    params = SimParams(plant=PlantParams(actuator_tau_s=0.0))
    sc = _scenario(headway, -6.0, {'profile': 'constant', 'speed_mps': 15.0})
    assert (full_braking_collision(sc, params) is not None) is collides


def test_time_to_safety_bound_by_hand() -> None:
    """No lag, a lead at 10 m/s, the ego at 10 m/s 5 m behind: braking at 6 m/s^2 opens
    the gap by 3 t^2 until the ego stops (t = 5/3 s, gap 13.33 m), then at 10 m/s: d_s =
    15 m is reached at 5/3 + 1/6 = 1.83 s, so at the frame of 1.9 s (the bound, like the
    time to safety, is read at the 10 Hz frames). Behind a standing lead that is too
    close it is never reached; a safe start is safe at 0."""
    from acc_bringup.batch import safety_time_bound

    params = SimParams(plant=PlantParams(actuator_tau_s=0.0))
    sc = _scenario(5.0, 0.0, {'profile': 'constant', 'speed_mps': 10.0})
    assert safety_time_bound(sc, params) == pytest.approx(1.9)
    standing = _scenario(10.0, -5.0, {'profile': 'constant', 'speed_mps': 0.0})
    assert safety_time_bound(standing, params) is None
    assert safety_time_bound(_scenario(20.0, 0.0, {'profile': 'constant', 'speed_mps': 10.0}),
                             params) == 0.0


@pytest.mark.parametrize('tau', [0.0, 0.5])
def test_full_braking_bound_beats_weaker_braking(tau: float) -> None:
    """A start that full braking loses is lost by any weaker constant braking too, and
    the lag makes a start lost that is survivable without it."""
    params = SimParams(plant=PlantParams(actuator_tau_s=tau))
    steady = {'profile': 'constant', 'speed_mps': 15.0}
    assert full_braking_collision(_scenario(40.0, -5.0, steady), params) is None
    tight = _scenario(3.5, -6.0, steady)
    hit = full_braking_collision(tight, params)
    assert (hit is not None) == (tau > 0)
    if hit is not None:
        assert 0 < hit.time_s < 2.0
        assert all(open_loop_collision(tight, a, params) is not None for a in (-5.0, -3.0, 0.0))
    else:
        assert open_loop_collision(tight, -3.0, params) is not None


def test_wltc_windows_and_the_paper_start() -> None:
    """56 WLTC windows of 30 s, each with speed std > 4 m/s, distinct and seeded; the
    generated cases start 5 m behind and 5 m/s faster with v_s = the trace's mean."""
    traces, label = lead_traces(56, source='wltc', seed=1, duration_s=30.0)
    assert len(traces) == 56 and 'WLTC' in label
    assert all(float(np.std(t.speeds_mps)) > HIGHD_MIN_STD_MPS for t in traces)
    assert all(t.duration_s == pytest.approx(30.0) for t in traces)
    assert len({t.label for t in traces}) == 56
    again, _ = lead_traces(56, source='wltc', seed=1, duration_s=30.0)
    assert [t.label for t in again] == [t.label for t in traces]
    scenarios, _ = generated_scenarios(3, source='wltc', seed=1, duration_s=30.0)
    for sc in scenarios:
        assert sc.initial_headway_m == 5.0 and sc.initial_relative_speed_mps == -5.0
        assert sc.set_speed_mps == pytest.approx(min(sc.profile.mean_mps, 34.0))  # type: ignore[attr-defined]
    with pytest.raises(BatchError, match='--highd'):
        lead_traces(1, source='highd', seed=1, duration_s=30.0)
    with pytest.raises(BatchError, match='known: synthetic'):
        lead_traces(1, source='ngsim', seed=1, duration_s=30.0)
    from acc_sim.errors import ProfileError
    with pytest.raises(ProfileError, match='speed std above 4'):
        lead_traces(1, source='synthetic', seed=1, duration_s=3.0)   # too short to vary


def test_written_cases_reproduce_the_traces_exactly(tmp_path: Path) -> None:
    """A generated case written as YAML + CSV loads back with the very same lead trace
    (full float precision) and start."""
    files, _ = generate_cases(tmp_path, count=2, source='synthetic', seed=3, duration_s=10.0,
                              min_std_mps=0.0)
    scenarios, _ = generated_scenarios(2, source='synthetic', seed=3, duration_s=10.0,
                                       min_std_mps=0.0)
    for path, sc in zip(files, scenarios, strict=True):
        loaded = load_scenario(path)
        np.testing.assert_array_equal(loaded.profile.speeds_mps, sc.profile.speeds_mps)  # type: ignore[attr-defined]
        np.testing.assert_array_equal(loaded.profile.times_s, sc.profile.times_s)  # type: ignore[attr-defined]
        assert (loaded.seed, loaded.set_speed_mps) == (sc.seed, sc.set_speed_mps)
    stats = json.loads((tmp_path / 'lead_traces.json').read_text())
    assert stats['traces'] == 2 and (tmp_path / 'lead_traces.png').stat().st_size > 0


def test_controller_names_and_conditions() -> None:
    """Every controller name is a profile on a perception, _aeb adds the emergency
    layer, an unknown name lists the known ones; the ood condition changes only the
    camera."""
    assert controller_spec('safe') == ('safe', 'ensemble', False)
    assert controller_spec('certainty_equivalent') == ('safe', 'mean', False)
    assert controller_spec('idm') == ('idm', 'ensemble', False)
    assert controller_spec('paper_oracle_aeb') == ('paper', 'truth', True)
    assert len(KNOWN_CONTROLLERS) == 2 * len(BASE_CONTROLLERS)
    with pytest.raises(BatchError, match='known: safe'):
        controller_spec('ensemble')
    sc = generated_scenarios(1, source='synthetic', seed=1, duration_s=10.0,
                             min_std_mps=0.0)[0][0]
    ood = with_condition(sc, 'ood')
    assert (ood.vehicle.value, ood.weather.value) == ('firetruck', 'HardRainSunset')
    assert ood.profile is sc.profile and ood.seed == sc.seed
    assert with_condition(sc, 'in_distribution') is sc
    with pytest.raises(BatchError, match='unknown condition'):
        with_condition(sc, 'snow')


def _public(results: dict[str, Any]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k != 'wall_s'} for r in results['cases']]


EVERY_CONTROLLER = (*BASE_CONTROLLERS, 'safe_aeb')


def test_two_case_batch_end_to_end_with_every_controller(tmp_path: Path) -> None:
    """``acc batch`` on 2 short cases with every controller in both conditions: the
    JSON has one record per run with the documented fields, the table a row per
    controller and condition, a Fig. 8 plot each; a rerun simulates nothing (resumed)
    and gives the same results; a second folder gives the same records for the
    ``safe`` controller, the one that reads the camera through the ensemble and plans
    with the filter and the supervisor (deterministic; the others would only add time)."""
    def batch(out: Path, controllers: tuple[str, ...] = EVERY_CONTROLLER
              ) -> subprocess.CompletedProcess[str]:
        cmd = [sys.executable, '-m', 'acc_bringup.cli', 'batch', '--cases', '2',
               '--source', 'synthetic', '--duration', '4', '--min-std', '0', '--workers', '2',
               '--out', str(out)]
        for c in controllers:
            cmd += ['--controller', c]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=900, check=False)

    out = tmp_path / 'b'
    proc = batch(out)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    results = json.loads((out / 'results.json').read_text())
    assert len(results['cases']) == 2 * 2 * len(EVERY_CONTROLLER)
    fields = {'scenario', 'controller', 'condition', 'collision', 'avoidable',
              'min_headway_m', 'time_to_safety_s', 'ttc_below_2s_share', 'ttc_below_4s_share',
              'jerk_p95_abs_mps3', 'speed_rmse_mps', 'mean_speed_mps'}
    assert all(fields <= set(r) for r in results['cases'])
    assert all('samples' not in r for r in results['cases'])
    assert all('time_to_safety_bound_s' in r for r in results['cases'])
    table = (out / 'results.md').read_text()
    for c in EVERY_CONTROLLER:
        for cond in ('in_distribution', 'ood'):
            assert f'| {c} | {cond} |' in table
            assert (out / f'fig8_{c}_{cond}.png').stat().st_size > 0
            assert f'{c}/{cond}' in results['aggregate']
    # the oracle does not look at the camera: both conditions drive alike
    by = {(r['scenario'], r['controller'], r['condition']): r for r in results['cases']}
    for name in ('batch_00', 'batch_01'):
        a, b = by[(name, 'oracle', 'in_distribution')], by[(name, 'oracle', 'ood')]
        assert a['min_headway_m'] == b['min_headway_m']
    stamps = {p: p.stat().st_mtime_ns for p in (out / 'runs').rglob('case.json')}
    again = batch(out)
    assert again.returncode == 0, again.stderr[-3000:]
    assert {p: p.stat().st_mtime_ns for p in (out / 'runs').rglob('case.json')} == stamps
    assert _public(json.loads((out / 'results.json').read_text())) == _public(results)
    other = batch(tmp_path / 'c', ('safe',))
    assert other.returncode == 0, other.stderr[-3000:]
    safe = [r for r in _public(results) if r['controller'] == 'safe']
    assert len(safe) == 4
    assert _public(json.loads((tmp_path / 'c' / 'results.json').read_text())) == safe


def test_dask_executor_gives_the_local_results(tmp_path: Path) -> None:
    """The same jobs (one case, two controllers: two jobs for the two workers) on a
    Dask LocalCluster of two worker processes give the records of the local path (one
    worker process), value for value."""
    files, label = generate_cases(tmp_path / 'cases', count=1, source='wltc', seed=2,
                                  duration_s=4.0, min_std_mps=0.0)
    spec = BatchSpec(tuple(files), ('safe', 'oracle'), ('in_distribution',), source=label,
                     keep_bags=False)
    local = run_batch(spec, tmp_path / 'local', executor='local', workers=1)
    dask = run_batch(spec, tmp_path / 'dask', executor='dask', workers=2)
    assert dask['batch']['executor'] == 'dask'
    assert _public(dask) == _public(local)


def test_a_case_has_the_metrics_of_acc_run_in_process(tmp_path: Path) -> None:
    """One generated case through ``acc batch`` (safe) and through ``acc run
    --in-process --threads 1 --scenario`` on its scenario file: the same metrics, to the
    last bit. The batch's invocation log stamps the time it started, not the time it
    ended."""
    files, label = generate_cases(tmp_path / 'cases', count=1, source='synthetic', seed=5,
                                  duration_s=6.0, min_std_mps=0.0)
    spec = BatchSpec(tuple(files), ('safe',), ('in_distribution',), source=label)
    before = time.time()
    report = run_batch(spec, tmp_path / 'batch', workers=1)
    after = time.time()
    rec = report['cases'][0]
    (invocation,) = report['batch']['invocations']
    started = calendar.timegm(time.strptime(invocation['started'], '%Y-%m-%dT%H:%M:%SZ'))
    assert invocation['wall_s'] > 2.0  # else the check below could not tell start from end
    # whole seconds: the stamp is truncated, so allow one second below
    assert before - 1 <= started <= after - invocation['wall_s'] + 1, (before, started, after)
    proc = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'run', '--in-process',
                           '--threads', '1', '--scenario', str(files[0]),
                           '--out', str(tmp_path / 'run')],
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())
    pairs = {'min_headway_m': 'min_headway_m', 'time_to_safety_s': 'time_to_safety_s',
             'ttc_below_2s_share': 'ttc_below_2s_share',
             'ttc_below_4s_share': 'ttc_below_4s_share', 'unsafe_share': 'unsafe_share',
             'jerk_p95_abs_mps3': 'jerk_p95_abs_mps3', 'speed_rmse_mps':
             'speed_tracking_rmse_mps', 'collision': 'collision', 'min_ttc_s': 'min_ttc_s'}
    for ours, theirs in pairs.items():
        a, b = rec[ours], summary.get(theirs)
        if isinstance(a, float) and b is not None:
            assert math.isclose(a, b, rel_tol=0, abs_tol=1e-12), (ours, a, b)
        else:
            assert a == b, (ours, a, b)


def test_scenario_dir_and_a_failing_job(tmp_path: Path) -> None:
    """``--scenario-dir`` runs a folder's files as they are (here the cases another batch
    wrote); an empty folder and a job that fails are named errors, the failing job by
    its case, condition and controller."""
    files, label = generate_cases(tmp_path / 'gen', count=2, source='synthetic', seed=4,
                                  duration_s=3.0, min_std_mps=0.0)
    proc = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'batch', '--scenario-dir',
                           str(tmp_path / 'gen' / 'scenarios'), '--controller', 'oracle',
                           '--condition', 'in_distribution', '--workers', '1', '--no-bags',
                           '--out', str(tmp_path / 'dir')], capture_output=True, text=True,
                          timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = json.loads((tmp_path / 'dir' / 'results.json').read_text())
    assert [r['scenario'] for r in results['cases']] == ['batch_00', 'batch_01']
    assert 'scenario files in' in results['batch']['source']
    assert not list((tmp_path / 'dir' / 'runs').rglob('bag'))      # --no-bags
    (tmp_path / 'empty').mkdir()
    proc = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'batch', '--scenario-dir',
                           str(tmp_path / 'empty'), '--out', str(tmp_path / 'x')],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2 and 'no scenario files' in proc.stderr
    spec = BatchSpec(tuple(files[:1]), ('safe',), ('in_distribution',),
                     checkpoint=str(tmp_path / 'missing.pt'), source=label)
    with pytest.raises(BatchError, match='job batch_00 / in_distribution / safe failed'):
        run_batch(spec, tmp_path / 'fail', workers=1)


def test_dask_cluster_started_as_the_readme_says(tmp_path: Path) -> None:
    """``dask scheduler`` and ``dask worker`` as separate processes (the README's cluster
    commands, on this machine), ``--executor dask --scheduler ADDRESS``: the records of
    the local path; both processes are stopped afterwards."""
    import os
    import signal
    import time

    files, label = generate_cases(tmp_path / 'cases', count=1, source='wltc', seed=3,
                                  duration_s=3.0, min_std_mps=0.0)
    spec = BatchSpec(tuple(files), ('oracle', 'idm'), ('in_distribution',), source=label,
                     keep_bags=False)
    local = run_batch(spec, tmp_path / 'local', workers=1)
    dask_bin = Path(sys.executable).parent / 'dask'
    info = tmp_path / 'scheduler.json'
    procs = [subprocess.Popen([str(dask_bin), 'scheduler', '--scheduler-file', str(info),
                               '--port', '0', '--no-dashboard'], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert info.exists(), 'the scheduler did not start'
        procs.append(subprocess.Popen([str(dask_bin), 'worker', '--scheduler-file', str(info),
                                       '--nthreads', '1', '--no-dashboard'],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      start_new_session=True))
        address = json.loads(info.read_text())['address']
        remote = run_batch(spec, tmp_path / 'remote', executor='dask', scheduler=address)
        assert _public(remote) == _public(local)
    finally:
        for p in procs:
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def test_job_key_follows_the_controllers_parameters(monkeypatch: pytest.MonkeyPatch) -> None:
    """A profile whose parameters change gets new job keys, so a rerun of the cases
    recomputes them instead of resuming results of the old parameters; the same
    parameters give the same key, and an unknown controller is a named error."""
    import hashlib

    import acc_controller.profiles as profiles

    digest = hashlib.sha256(b'scenario')
    before = job_key(digest, 'safe', 'in_distribution', 'sha', 0.5)
    assert job_key(digest, 'safe', 'in_distribution', 'sha', 0.5) == before
    assert controller_settings('safe_aeb')['supervisor']['emergency_brake'] is True
    monkeypatch.setattr(profiles, 'SAFE_FIRST_STEP_EPSILON', 0.1)
    assert controller_settings('safe')['mpc']['epsilon'][0] == 0.1
    assert job_key(digest, 'safe', 'in_distribution', 'sha', 0.5) != before
    with pytest.raises(BatchError, match='unknown controller'):
        controller_settings('fast')
