"""``acc batch``: closed-loop evaluation of many scenarios, every controller side by side.

A batch is a list of scenario files (generated from a lead source, or a user's folder),
a list of controllers and a list of camera conditions. Every (scenario, condition,
controller) is one *job*: the in-process closed loop of :mod:`acc_bringup.engine` on the
scenario file, exactly what ``acc run --in-process --scenario FILE`` runs, with the
controller's profile and perception. Jobs are independent and deterministic (the
renderer is seeded by the scenario, the models run in eval mode), so they run in any
order, on local worker processes or on a Dask cluster, with the same results.

Layout of OUT:

* ``scenarios/NAME.yaml`` (+ ``NAME.lead.csv``): the generated cases as self-contained
  scenario files (the lead trace at full precision), reusable with ``--scenario-dir``
  and ``acc run --scenario``;
* ``runs/CONDITION/NAME/CONTROLLER/``: each job's ``bag/`` (no images) and
  ``case.json`` (its record, with the frames behind the histograms); a job whose
  ``case.json`` carries the same key is not run again (resumable);
* ``results.json``: every case record (without the frames) and the aggregate per
  controller and condition; ``results.md``: the table; ``fig8_CONTROLLER_CONDITION.png``:
  the paper's Fig. 8 histograms; ``lead_traces.json/.png``: statistics of the lead traces.

Per-case metrics are :func:`acc_bringup.report.summarize`'s (those of ``acc run``) plus
what the paper's Fig. 8 claims are judged by: the share of frames with a finite time to
collision (ToC) where it exceeds 4 s, and the share of frames after the time to safety
with |jerk| <= 2 m/s^3. ``avoidable`` is the full-braking bound
(:func:`full_braking_collision`): the case is avoidable unless braking at a_min from
t = 0, with the plant's actuator lag, collides as well.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from acc_bringup.errors import BringupError
from acc_perception.shipped import DEFAULT_CHECKPOINT_NAME
from acc_sim.plant import Collision, PlantParams
from acc_sim.profiles import (
    HIGHD_MIN_STD_MPS,
    Trace,
    load_highd,
    synthetic_batch,
    trace_statistics,
    wltc_batch,
)
from acc_sim.scenario import Scenario, load_scenario, scenario_from_dict
from acc_sim.simcore import SimCore, SimParams

BASE_CONTROLLERS: dict[str, tuple[str, str]] = {
    # name: (controller profile, perception: ensemble | mean | truth)
    'safe': ('safe', 'ensemble'),
    'paper': ('paper', 'ensemble'),
    'certainty_equivalent': ('safe', 'mean'),
    'paper_mean': ('paper', 'mean'),
    'oracle': ('safe', 'truth'),
    'paper_oracle': ('paper', 'truth'),
    'idm': ('idm', 'ensemble'),
}
KNOWN_CONTROLLERS = tuple(BASE_CONTROLLERS) + tuple(f'{c}_aeb' for c in BASE_CONTROLLERS)
DEFAULT_CONTROLLERS = ('safe', 'paper', 'certainty_equivalent', 'oracle', 'idm')
"""The comparison ``acc batch`` runs unless told otherwise."""
CONDITIONS: dict[str, dict[str, str] | None] = {
    'in_distribution': None,      # the scenario's own camera settings
    'ood': {'vehicle': 'firetruck', 'weather': 'HardRainSunset'},
}
SOURCES = ('synthetic', 'wltc', 'highd')
EXECUTORS = ('local', 'dask')
INITIAL_HEADWAY_M = 5.0
INITIAL_CLOSING_MPS = 5.0
"""The paper's start of every generated case: 5 m behind the lead, 5 m/s faster."""


class BatchError(BringupError):
    """A batch that cannot be set up: unknown controller, condition or source, an empty
    scenario folder, a failed job."""


DEFAULT_LABEL = f'shipped default ({DEFAULT_CHECKPOINT_NAME})'
"""How the tables name the model when no ``--checkpoint`` was given."""


def controller_spec(name: str) -> tuple[str, str, bool]:
    """(profile, perception, emergency layer) of a controller name.

    Raises:
        BatchError: for an unknown name, listing the known ones.
    """
    base, aeb = (name[:-4], True) if name.endswith('_aeb') else (name, False)
    if base not in BASE_CONTROLLERS:
        raise BatchError(f'unknown controller {name!r}; known: {", ".join(KNOWN_CONTROLLERS)}')
    profile, perception = BASE_CONTROLLERS[base]
    return profile, perception, aeb


def describe_controller(name: str) -> str:
    """A short label of a controller name for the tables' legend."""
    try:
        profile, perception, aeb = controller_spec(name)
    except BatchError:
        return 'an earlier run\'s controller'
    what = {'ensemble': 'ensemble', 'mean': 'ensemble mean, variance 0',
            'truth': 'true headway, variance 0'}[perception]
    prof = {'paper': 'the paper\'s formulation', 'safe': 'the safe profile',
            'idm': 'the Intelligent Driver Model'}[profile]
    return f'{what} into {prof}' + (' + emergency layer' if aeb else '')


def with_condition(scenario: Scenario, condition: str) -> Scenario:
    """``scenario`` under a named camera condition (``ood``: firetruck, HardRainSunset).

    Raises:
        BatchError: for an unknown condition.
    """
    if condition not in CONDITIONS:
        raise BatchError(f'unknown condition {condition!r}; known: {", ".join(CONDITIONS)}')
    camera = CONDITIONS[condition]
    if camera is None:
        return scenario
    data = scenario.to_dict()
    data['camera'] = dict(camera)
    return scenario_from_dict(data, profile=scenario.profile)


# ------------------------------------------------------------------------ the cases


def lead_traces(count: int, *, source: str, seed: int, duration_s: float,
                highd: Path | None = None, min_std_mps: float = HIGHD_MIN_STD_MPS
                ) -> tuple[list[Trace], str]:
    """``count`` lead traces of a source, cut to ``duration_s``, and the source's label.

    ``synthetic``: the seeded generator; ``wltc``: windows of the WLTC class 3b cycle;
    ``highd``: real highD recordings from ``highd``; each with a speed std above
    ``min_std_mps`` (the paper's selection: 4 m/s).

    Raises:
        BatchError: for an unknown source, or ``highd`` without a folder.
    """
    if source == 'highd':
        if highd is None:
            raise BatchError('--source highd needs --highd DIR (the highD recordings)')
        traces: list[Trace] = load_highd(highd, min_std_mps=min_std_mps)[:count]
        label = f'highD ({highd}, std > {min_std_mps:g} m/s)'
    elif source == 'wltc':
        traces = wltc_batch(count, seed, duration_s=duration_s, min_std_mps=min_std_mps)
        label = f'WLTC class 3b windows (std > {min_std_mps:g} m/s)'
    elif source == 'synthetic':
        traces = synthetic_batch(count, seed, duration_s=duration_s, min_std_mps=min_std_mps)
        label = f'SYNTHETIC traces (the generator, std > {min_std_mps:g} m/s)'
    else:
        raise BatchError(f'unknown lead source {source!r}; known: {", ".join(SOURCES)}')
    cut = []
    for trace in traces:
        n = int(np.searchsorted(trace.times_s - trace.times_s[0], duration_s, side='right'))
        cut.append(Trace(trace.times_s[:n] - trace.times_s[0], trace.speeds_mps[:n],
                         trace.label))
    return cut, label


def trace_scenarios(traces: Sequence[Trace], *, seed: int, duration_s: float
                    ) -> list[Scenario]:
    """One scenario per trace with the paper's start: 5 m behind and 5 m/s faster than
    the lead, v_s = the trace's mean speed (within [0, 34] m/s)."""
    out = []
    for k, trace in enumerate(traces):
        out.append(scenario_from_dict({
            'name': f'batch_{k:02d}', 'duration_s': min(duration_s, max(trace.duration_s, 0.1)),
            'set_speed_mps': float(np.clip(trace.mean_mps, 0.0, 34.0)),
            'initial_headway_m': INITIAL_HEADWAY_M,
            'initial_relative_speed_mps': -INITIAL_CLOSING_MPS,
            'lead': {'profile': 'csv', 'csv': f'batch_{k:02d}.lead.csv'},
            'seed': seed * 1000 + k}, profile=trace))
    return out


def generated_scenarios(count: int, *, source: str, seed: int, duration_s: float,
                        highd: Path | None = None, min_std_mps: float = HIGHD_MIN_STD_MPS
                        ) -> tuple[list[Scenario], str]:
    """The generated cases of a lead source as scenarios (in memory), and its label."""
    traces, label = lead_traces(count, source=source, seed=seed, duration_s=duration_s,
                                highd=highd, min_std_mps=min_std_mps)
    return trace_scenarios(traces, seed=seed, duration_s=duration_s), label


def write_scenarios(scenarios: Sequence[Scenario], folder: Path) -> list[Path]:
    """Write each scenario as ``folder/NAME.yaml`` with its lead trace as
    ``NAME.lead.csv`` (full float precision), so the file alone reproduces the case."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for sc in scenarios:
        trace = sc.profile
        if not isinstance(trace, Trace):
            raise BatchError(f'{sc.name}: only trace leads can be written as a case')
        csv_path = folder / f'{sc.name}.lead.csv'
        with csv_path.open('w', newline='') as f:
            w = csv.writer(f)
            w.writerow(['time_s', 'speed_mps'])
            for t, v in zip(trace.times_s.tolist(), trace.speeds_mps.tolist(), strict=True):
                w.writerow([repr(t), repr(v)])
        data = sc.to_dict()
        data['lead'] = {'profile': 'csv', 'csv': csv_path.name}
        path = folder / f'{sc.name}.yaml'
        path.write_text(f'# lead trace: {trace.label}\n'
                        + yaml.safe_dump(data, sort_keys=False))
        paths.append(path)
    return paths


def scenario_files(folder: Path) -> list[Path]:
    """The scenario files of a folder (``*.yaml``, sorted by name).

    Raises:
        BatchError: when there is none.
    """
    paths = sorted(p for p in Path(folder).glob('*.yaml') if p.is_file())
    if not paths:
        raise BatchError(f'no scenario files (*.yaml) in {folder}')
    return paths


class OpenLoop(NamedTuple):
    """What a run with a constant command gives: its collision, if any, and its first
    frame with d >= d_s + T_s v after t = 0 [s] (None if never)."""

    collision: Collision | None
    safe_after_s: float | None


def open_loop(scenario: Scenario, accel_mps2: float,
              sim_params: SimParams | None = None) -> OpenLoop:
    """Run ``scenario`` with the command held at ``accel_mps2`` from t = 0 (no
    perception, no controller). d_s and T_s are the scenario's, else the controller's
    defaults; the safe frame is read at the 10 Hz frames, as the time to safety is."""
    from acc_controller.params import MpcParams

    base = MpcParams()
    ds = scenario.stop_distance_m if scenario.stop_distance_m is not None \
        else base.stop_distance_m
    ts = scenario.time_headway_s if scenario.time_headway_s is not None \
        else base.time_headway_s
    core = SimCore(scenario, sim_params, render=False)
    core.set_command(accel_mps2)
    t0 = core.stamp_ns
    safe_after: float | None = None
    while True:
        if safe_after is None and core.plant.headway_m >= ds + ts * core.plant.ego.speed_mps:
            safe_after = (core.stamp_ns - t0) / 1e9
        if core.done:
            return OpenLoop(core.collision, safe_after)
        core.advance()


def open_loop_collision(scenario: Scenario, accel_mps2: float,
                        sim_params: SimParams | None = None) -> Collision | None:
    """The collision of :func:`open_loop`, if any."""
    return open_loop(scenario, accel_mps2, sim_params).collision


def full_braking(scenario: Scenario, sim_params: SimParams | None = None) -> OpenLoop:
    """:func:`open_loop` at the plant's a_min: the bounds every controller is judged by.

    With a first-order actuator lag the ego's acceleration is a monotone function of the
    command history and its speed stops at 0, so this ego is at every instant at or
    behind the ego of any admissible command sequence: if it collides, so does every
    controller, and no controller gets the headway to d_s + T_s v sooner (braking harder
    never shortens a later headway and never raises a later speed)."""
    params = sim_params or SimParams()
    return open_loop(scenario, params.plant.accel_min_mps2, params)


def full_braking_collision(scenario: Scenario, sim_params: SimParams | None = None
                           ) -> Collision | None:
    """The collision of :func:`full_braking`: a case where it is not None is
    physically unavoidable."""
    return full_braking(scenario, sim_params).collision


def safety_time_bound(scenario: Scenario, sim_params: SimParams | None = None
                      ) -> float | None:
    """The earliest time any controller can be safe [s] (:func:`full_braking`), or None
    if it never can."""
    return full_braking(scenario, sim_params).safe_after_s


# ------------------------------------------------------------------------- the jobs


class Job(NamedTuple):
    """One closed-loop run of a batch. It travels to worker processes by pickle and
    carries the loaded scenario (lead trace included), so a worker on another host
    needs no access to the scenario files."""

    scenario: Scenario
    scenario_file: str
    name: str
    controller: str
    condition: str
    run_dir: str
    checkpoint: str | None
    actuator_tau_s: float
    avoidable: bool
    time_to_safety_bound_s: float | None
    threads: int
    keep_bag: bool
    key: str
    plot: bool = False


def scenario_digest(scenario_file: Path, scenario: Scenario) -> Any:
    """The hash of a scenario file and its lead CSV, the part of a job's key its
    scenario gives (a ``hashlib`` object to copy per job)."""
    h = hashlib.sha256()
    h.update(scenario_file.read_bytes())
    lead_csv = scenario.lead.get('csv')
    if lead_csv is not None:
        path = Path(str(lead_csv))
        h.update((path if path.is_absolute() else scenario_file.parent / path).read_bytes())
    return h


def controller_settings(controller: str) -> dict[str, Any]:
    """Every parameter a controller name runs with (its profile's MPC parameters, the
    supervisor's and the lead filter's defaults; the set speed is the scenario's), so
    that a job key changes when a profile does and a rerun never reuses a stale case.

    Raises:
        BatchError: for an unknown controller name.
    """
    from acc_controller.lead_filter import LeadFilterParams
    from acc_controller.profiles import profile_params
    from acc_controller.supervisor import SupervisorParams

    profile, _, aeb = controller_spec(controller)
    return {'mpc': asdict(profile_params(profile)),
            'supervisor': asdict(SupervisorParams(emergency_brake=aeb)),
            'lead_filter': asdict(LeadFilterParams())}


def job_key(scenario_hash: Any, controller: str, condition: str, checkpoint: str | None,
            actuator_tau_s: float) -> str:
    """What a job's result depends on, hashed: the scenario file and its lead CSV
    (:func:`scenario_digest`), the controller and all its parameters
    (:func:`controller_settings`), the condition, the checkpoint and the plant lag."""
    h = scenario_hash.copy()
    h.update(json.dumps([controller, controller_settings(controller), condition, checkpoint,
                         actuator_tau_s], sort_keys=True, default=str).encode())
    return str(h.hexdigest()[:16])


_ESTIMATORS: dict[tuple[str | None, int], Any] = {}


def _estimator(checkpoint: str | None, threads: int) -> Any:
    """The process's estimator for a checkpoint, loaded once per worker."""
    key = (checkpoint, threads)
    if key not in _ESTIMATORS:
        from acc_perception.inference import HeadwayEstimator, InferenceOptions
        _ESTIMATORS[key] = HeadwayEstimator(checkpoint, InferenceOptions(threads=threads))
    return _ESTIMATORS[key]


def run_job(job: Job) -> dict[str, Any]:
    """Run one job and return its record (:func:`case_record`), with ``frames``.

    A module-level function of a picklable job, so local worker processes and Dask
    workers can both run it; it writes only below ``job.run_dir`` (the bag and, with
    ``plot``, ``run.png``), or into a temporary folder when ``keep_bag`` is off."""
    from acc_bringup.engine import EnsemblePerception, OraclePerception, run_in_process
    from acc_bringup.report import plot_run, read_series
    from acc_controller.profiles import profile_params
    from acc_controller.supervisor import SupervisorParams

    t0 = time.perf_counter()
    scenario = with_condition(job.scenario, job.condition)
    profile, kind, aeb = controller_spec(job.controller)
    perception: EnsemblePerception | OraclePerception
    if kind == 'truth':
        perception = OraclePerception()
    else:
        perception = EnsemblePerception(_estimator(job.checkpoint, job.threads),
                                        variance_scale=0.0 if kind == 'mean' else 1.0)
    run_dir = Path(job.run_dir)
    if job.keep_bag or job.plot:          # else the worker writes nothing outside /tmp
        run_dir.mkdir(parents=True, exist_ok=True)
    scratch = None if job.keep_bag else Path(tempfile.mkdtemp(prefix='acc-batch-'))
    bag = (run_dir if scratch is None else scratch) / 'bag'
    if bag.exists():
        shutil.rmtree(bag)
    try:
        sim_params = SimParams(plant=PlantParams(actuator_tau_s=job.actuator_tau_s))
        run_in_process(scenario, bag, perception=perception, record_images=False,
                       sim_params=sim_params, mpc_params=profile_params(profile),
                       sup_params=SupervisorParams(set_speed_mps=scenario.set_speed_mps,
                                                   emergency_brake=aeb))
        series = read_series(bag)
        if job.plot:
            plot_run(series, run_dir / 'run.png', title=f'{job.name}: {job.controller} '
                                                        f'({job.condition})')
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
    record = case_record(series, scenario=job.name, controller=job.controller,
                         condition=job.condition, avoidable=job.avoidable)
    record['key'] = job.key
    record['wall_s'] = time.perf_counter() - t0
    return record


# ---------------------------------------------------------------------- the metrics


METRICS_VERSION = 1
"""Bumped when :func:`case_record` changes: stored records of an older version are
recomputed from their bags on the next run, not simulated again."""


def case_record(series: Any, *, scenario: str, controller: str, condition: str,
                avoidable: bool) -> dict[str, Any]:
    """One case's metrics: :func:`~acc_bringup.report.summarize` (the same numbers as
    ``acc run``) and the Fig. 8 measures, with the per-frame samples behind the
    histograms under ``frames``."""
    from acc_bringup.report import frame_metrics, run_params, summarize

    summary = summarize(series)
    rp = run_params(series)
    fm = frame_metrics(series, stop_distance_m=rp.stop_distance_m,
                       time_headway_s=rp.time_headway_s)
    t, ttc = fm.t, fm.ttc
    finite = np.isfinite(ttc)
    tts = summary.get('time_to_safety_s')
    # frames after the time to safety (jerk sample k belongs to frame k + 1)
    after = (t[1:-1] - t[0] >= tts) if tts is not None and t.size >= 3 else np.zeros(0, bool)
    jerk = np.abs(fm.jerk)
    est = summary.get('estimation', {})
    record: dict[str, Any] = {
        'scenario': scenario, 'controller': controller, 'condition': condition,
        'collision': bool(summary['collision']),
        'collision_time_s': summary.get('collision_time_s'),
        'avoidable': bool(avoidable),
        'min_headway_m': summary.get('min_headway_m'),
        'min_ttc_s': summary.get('min_ttc_s'),
        'time_to_safety_s': tts,
        'ttc_below_2s_share': summary.get('ttc_below_2s_share'),
        'ttc_below_4s_share': summary.get('ttc_below_4s_share'),
        'ttc_finite_frames': int(finite.sum()),
        'ttc_above_4s_finite_frames': int(np.sum(ttc[finite] > 4.0)),
        'unsafe_share': summary.get('unsafe_share'),
        'jerk_p95_abs_mps3': summary.get('jerk_p95_abs_mps3'),
        'jerk_max_abs_mps3': summary.get('jerk_max_abs_mps3'),
        'frames_after_safety': int(after.sum()),
        'jerk_ok_frames_after_safety': int(np.sum(jerk[after] <= 2.0)) if after.size else 0,
        'accel_max_abs_mps2': summary.get('accel_max_abs_mps2'),
        'speed_rmse_mps': summary.get('speed_tracking_rmse_mps'),
        'mean_speed_mps': float(fm.v.mean()) if fm.v.size else None,
        'set_speed_mps': summary.get('set_speed_mps'),
        'frames': int(t.size),
        'estimate_rmse_in_range_m': est.get('in_range_rmse_m'),
        'estimate_sigma_in_range_m': est.get('in_range_mean_sigma_m'),
        'controller_fallback_ticks': summary['controller_fallback_ticks'],
        'metrics_version': METRICS_VERSION,
        'samples': {'ttc_s': ttc[finite].tolist(),
                    'accel_abs_mps2': np.abs(fm.accel).tolist(), 'jerk_abs_mps3': jerk.tolist()},
    }
    return record


def _share(num: float, den: float) -> float | None:
    return float(num / den) if den else None


def aggregate(records: Iterable[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Pool the case records per ``CONTROLLER/CONDITION``: collisions (all, and in
    avoidable cases with their names), the Fig. 8 shares (frames pooled), time to
    safety over cases, speed."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault(f'{r["controller"]}/{r["condition"]}', []).append(r)
    out: dict[str, dict[str, Any]] = {}
    for key, rs in sorted(groups.items()):
        tts = [r['time_to_safety_s'] for r in rs]
        reached = [x for x in tts if x is not None]
        frames = sum(r['frames'] for r in rs)
        avoidable = [r for r in rs if r['avoidable']]
        possible = [r for r in rs if r.get('time_to_safety_bound_s') is not None
                    and r['time_to_safety_bound_s'] <= 4.0]

        def pooled(name: str, rows: list[dict[str, Any]] = rs) -> float | None:
            vals = [(r[name], r['frames']) for r in rows if r[name] is not None]
            den = sum(w for _, w in vals)
            return float(sum(v * w for v, w in vals) / den) if den else None

        speeds = [r['speed_rmse_mps'] for r in rs if r['speed_rmse_mps'] is not None]
        out[key] = {
            'controller': rs[0]['controller'], 'condition': rs[0]['condition'],
            'cases': len(rs), 'collisions': sum(r['collision'] for r in rs),
            'collision_cases': [r['scenario'] for r in rs if r['collision']],
            'avoidable_cases': len(avoidable),
            'avoidable_collisions': sum(r['collision'] for r in avoidable),
            'avoidable_collision_cases': [r['scenario'] for r in avoidable if r['collision']],
            'min_headway_m': min((r['min_headway_m'] for r in rs
                                  if r['min_headway_m'] is not None), default=None),
            'frames': frames,
            'ttc_below_2s_share': pooled('ttc_below_2s_share'),
            'ttc_below_4s_share': pooled('ttc_below_4s_share'),
            'ttc_above_4s_share_of_finite': _share(
                sum(r['ttc_above_4s_finite_frames'] for r in rs),
                sum(r['ttc_finite_frames'] for r in rs)),
            'time_to_safety_within_4s_share': _share(
                sum(x <= 4.0 for x in reached), len(rs)),
            # the cases where any controller can be safe within 4 s (the bound)
            'time_to_safety_4s_possible_cases': len(possible),
            'time_to_safety_within_4s_of_possible_share': _share(
                sum(1 for r in possible if r['time_to_safety_s'] is not None
                    and r['time_to_safety_s'] <= 4.0), len(possible)),
            'time_to_safety_median_s': float(np.median(reached)) if reached else None,
            'time_to_safety_max_s': float(max(reached)) if reached else None,
            'never_safe_cases': sum(x is None for x in tts),
            'unsafe_share': pooled('unsafe_share'),
            'jerk_ok_after_safety_share': _share(
                sum(r['jerk_ok_frames_after_safety'] for r in rs),
                sum(r['frames_after_safety'] for r in rs)),
            'jerk_p95_abs_mps3_median': float(np.median(
                [r['jerk_p95_abs_mps3'] for r in rs if r['jerk_p95_abs_mps3'] is not None]
                or [math.nan])),
            'speed_rmse_mean_mps': float(np.mean(speeds)) if speeds else None,
            'mean_speed_mps': pooled('mean_speed_mps'),
            'fallback_ticks': sum(r['controller_fallback_ticks'] for r in rs),
            'wall_s_total': float(sum(r.get('wall_s') or 0.0 for r in rs)),
        }
    return out


# ---------------------------------------------------------------------- the outputs


def fmt_value(v: Any, spec: str = '{:.2f}') -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return 'n/a'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    return spec.format(v)


def results_markdown(results: dict[str, Any]) -> str:
    """``results.md``: one row per controller and condition."""
    meta = results['batch']
    agg = results['aggregate']
    lines = [f'Lead traces: {meta["source"]}; {meta["cases"]} cases; controllers: '
             + '; '.join(f'`{c}` = {describe_controller(c)}' for c in meta['controllers'])
             + '.', '',
             f'{meta["unavoidable_cases"]} of the {meta["cases"]} cases collide even when '
             'braking at a_min from t = 0 (the full-braking bound: unavoidable with this '
             'plant and start); "in avoidable" counts collisions in the others. Time to '
             'safety within 4 s is physically possible (braking at a_min from t = 0 gets '
             'there in time) in the number of cases in brackets.', '',
             '| controller | condition | collisions | in avoidable cases | min headway [m] '
             '| ToC > 4 s (finite ToC frames) | frames ToC < 2 s | time to safety <= 4 s '
             '(cases) | of the cases where 4 s is possible | time to safety median / max '
             '[s] | \\|jerk\\| <= 2 after safety | mean speed [m/s] '
             '| speed RMSE, lead > v_s [m/s] |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for c in meta['controllers']:
        for cond in meta['conditions']:
            a = agg.get(f'{c}/{cond}')
            if a is None:
                continue
            named = ', '.join(a['avoidable_collision_cases'])
            lines.append(
                f'| {c} | {cond} | {a["collisions"]} / {a["cases"]} | '
                f'{a["avoidable_collisions"]} / {a["avoidable_cases"]}'
                + (f' ({named})' if named else '') + ' | '
                f'{fmt_value(a["min_headway_m"])} | '
                f'{fmt_value(a["ttc_above_4s_share_of_finite"], "{:.1%}")} | '
                f'{fmt_value(a["ttc_below_2s_share"], "{:.1%}")} | '
                f'{fmt_value(a["time_to_safety_within_4s_share"], "{:.1%}")} | '
                f'{fmt_value(a["time_to_safety_within_4s_of_possible_share"], "{:.1%}")} '
                f'({a["time_to_safety_4s_possible_cases"]}) | '
                f'{fmt_value(a["time_to_safety_median_s"])} / '
                f'{fmt_value(a["time_to_safety_max_s"])} | '
                f'{fmt_value(a["jerk_ok_after_safety_share"], "{:.1%}")} | '
                f'{fmt_value(a["mean_speed_mps"])} | {fmt_value(a["speed_rmse_mean_mps"])} |')
    lines.append('')
    return '\n'.join(lines)


def plot_fig8(records: Sequence[dict[str, Any]], path: Path, title: str) -> None:
    """The paper's Fig. 8 for one controller and condition: histograms of the time to
    collision (finite values), the time to safety (per case), |acceleration| and |jerk|
    (per frame)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    samples = {
        'ttc': np.concatenate([r['samples']['ttc_s'] for r in records] or [np.zeros(0)]),
        'tts': np.array([r['time_to_safety_s'] for r in records
                         if r['time_to_safety_s'] is not None]),
        'acc': np.concatenate([r['samples']['accel_abs_mps2'] for r in records]
                              or [np.zeros(0)]),
        'jerk': np.concatenate([r['samples']['jerk_abs_mps3'] for r in records]
                               or [np.zeros(0)]),
    }
    fig, ax = plt.subplots(2, 2, figsize=(9, 6.5))
    panels = (('ttc', 'time to collision [s]', (0, 20), 4.0),
              ('tts', 'time to safety [s]', (0, 10), 4.0),
              ('acc', '|acceleration| [m/s$^2$]', (0, 6), None),
              ('jerk', '|jerk| [m/s$^3$]', (0, 6), 2.0))
    for a, (key, label, rng, mark) in zip(ax.ravel(), panels, strict=True):
        data = samples[key]
        if data.size:
            a.hist(np.clip(data, *rng), bins=40, range=rng, color='tab:blue', alpha=0.8)
        if mark is not None:
            a.axvline(mark, color='tab:red', ls='--', lw=1)
        a.set_xlabel(f'{label} (last bin: {rng[1]:g} and more)')
        a.set_ylabel('cases' if key == 'tts' else 'frames')
    ax[0, 0].set_yscale('log')
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_lead_traces(groups: dict[str, list[Trace]], path: Path) -> None:
    """Histogram (log scale) of the lead accelerations of each trace set, with the
    +-2 m/s^2 band that the paper's Fig. 6a shows naturalistic highway traffic
    concentrated in, and the speed traces."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from acc_sim.profiles import trace_accels

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    for name, traces in groups.items():
        acc = np.concatenate([trace_accels(t) for t in traces])
        ax[0].hist(acc, bins=60, range=(-6, 6), histtype='step', lw=1.4, density=True,
                   label=name)
    ax[0].axvspan(-2, 2, color='0.9', zorder=0, label='+-2 m/s$^2$')
    ax[0].set_yscale('log')
    ax[0].set_xlabel('lead acceleration [m/s$^2$]')
    ax[0].set_ylabel('density')
    ax[0].legend(fontsize=8)
    for name, traces in groups.items():
        for k, t in enumerate(traces[:8]):
            ax[1].plot(t.times_s, t.speeds_mps, lw=0.8,
                       color='tab:blue' if name == list(groups)[0] else 'tab:orange',
                       label=name if k == 0 else None)
    ax[1].set_xlabel('time [s]')
    ax[1].set_ylabel('lead speed [m/s]')
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---------------------------------------------------------------------- the engine


@dataclass(frozen=True)
class BatchSpec:
    """What to run: scenario files, controllers, conditions and the shared settings."""

    scenario_files: tuple[Path, ...]
    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    conditions: tuple[str, ...] = tuple(CONDITIONS)
    checkpoint: str | None = None
    actuator_tau_s: float = 0.5
    source: str = 'scenario files'
    keep_bags: bool = True
    plot_runs: bool = False        # a Fig. 5-style run.png per run (one-case studies)
    histograms: bool = True        # the Fig. 8 plots per controller and condition

    def __post_init__(self) -> None:
        """Check the names (raises :class:`BatchError`)."""
        for c in self.controllers:
            controller_spec(c)
        for cond in self.conditions:
            if cond not in CONDITIONS:
                raise BatchError(f'unknown condition {cond!r}; known: {", ".join(CONDITIONS)}')
        if not self.controllers or not self.conditions or not self.scenario_files:
            raise BatchError('a batch needs at least one scenario, controller and condition')


def plan_jobs(spec: BatchSpec, out: Path, *, threads: int) -> list[Job]:
    """The batch's jobs (scenario-major), each with its case's full-braking bounds and
    its key."""
    sim_params = SimParams(plant=PlantParams(actuator_tau_s=spec.actuator_tau_s))
    jobs = []
    for path in spec.scenario_files:
        scenario = load_scenario(path)
        # the camera does not change the physics: one full-braking run per scenario
        bound = full_braking(scenario, sim_params)
        digest = scenario_digest(path, scenario)
        checkpoint = spec.checkpoint or scenario.resolved_checkpoint
        # keyed by the weights' hash, not the name: a retrained shipped model is another
        model = checkpoint_identity(checkpoint)
        for condition in spec.conditions:
            for controller in spec.controllers:
                # named by the file: two files of a folder may carry the same name
                run_dir = out / 'runs' / condition / path.stem / controller
                jobs.append(Job(scenario, str(path), path.stem, controller, condition,
                                str(run_dir), checkpoint, spec.actuator_tau_s,
                                bound.collision is None, bound.safe_after_s, threads,
                                spec.keep_bags,
                                job_key(digest, controller, condition, model,
                                        spec.actuator_tau_s), spec.plot_runs))
    return jobs


def checkpoint_identity(checkpoint: str | None) -> str:
    """What names a checkpoint's model in a job key: its weights' SHA-256 (from the
    manifest, which loading checks against the file). A checkpoint that cannot be read
    is named by its path: its jobs then fail, each a named error."""
    from acc_perception.checkpoint import read_manifest, resolve_checkpoint
    from acc_perception.errors import CheckpointError

    try:
        return str(read_manifest(resolve_checkpoint(checkpoint))['sha256'])
    except CheckpointError:
        return f'unreadable:{checkpoint}'



def _done(job: Job) -> dict[str, Any] | None:
    """The stored record of a job finished earlier with the same key; recomputed from
    its bag when the metrics changed since (:data:`METRICS_VERSION`)."""
    path = Path(job.run_dir) / 'case.json'
    if not path.exists():
        return None
    try:
        rec = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(rec, dict) or rec.get('key') != job.key:
        return None
    if rec.get('metrics_version') == METRICS_VERSION:
        return rec
    bag = Path(job.run_dir) / 'bag'
    if not (bag / 'metadata.yaml').exists():
        return None
    from acc_bringup.report import read_series

    new = case_record(read_series(bag), scenario=job.name, controller=job.controller,
                      condition=job.condition, avoidable=job.avoidable)
    new.update(key=job.key, wall_s=rec.get('wall_s'))
    _store(job, new)
    return new


def _store(job: Job, record: dict[str, Any]) -> None:
    """Write a job's record atomically (a killed batch leaves no half-written record)."""
    path = Path(job.run_dir) / 'case.json'
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix('.json.tmp')
    tmp.write_text(json.dumps(record))
    os.replace(tmp, path)


def execute(jobs: Sequence[Job], *, executor: str = 'local', workers: int = 1,
            scheduler: str | None = None,
            progress: Callable[[dict[str, Any]], None] | None = None
            ) -> tuple[list[dict[str, Any]], int]:
    """Run the jobs not finished yet; return every job's record, in job order, and how
    many of them were finished before (resumed).

    ``local`` runs them in ``workers`` worker processes (one at least: a job never runs
    in the calling process, whose torch may already be set up otherwise, so every job
    runs alike); ``dask`` submits them to the Dask scheduler at ``scheduler``, or to a
    LocalCluster of ``workers`` processes when none is given.

    Raises:
        BatchError: for an unknown executor, or when a job fails (naming it).
    """
    if executor not in EXECUTORS:
        raise BatchError(f'unknown executor {executor!r}; known: {", ".join(EXECUTORS)}')
    records: list[dict[str, Any] | None] = [_done(j) for j in jobs]
    todo = [k for k, r in enumerate(records) if r is None]
    resumed = len(jobs) - len(todo)
    for r in records:
        if r is not None and progress:
            progress(r)

    def finish(k: int, record: dict[str, Any]) -> None:
        _store(jobs[k], record)
        records[k] = record
        if progress:
            progress(record)

    def failed(k: int, exc: BaseException) -> BatchError:
        j = jobs[k]
        return BatchError(f'job {j.name} / {j.condition} / {j.controller} failed: '
                          f'{type(exc).__name__}: {exc}')

    if todo and executor == 'local':
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = multiprocessing.get_context('spawn')   # no fork of a process with torch threads
        pool = ProcessPoolExecutor(max_workers=max(1, workers), mp_context=ctx)
        try:
            futures = {pool.submit(run_job, jobs[k]): k for k in todo}
            for fut in as_completed(futures):
                k = futures[fut]
                try:
                    rec = fut.result()
                except Exception as exc:
                    raise failed(k, exc) from exc
                finish(k, rec)
        except BaseException:
            # a failed job or Ctrl-C: drop the queued jobs instead of running them all
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    elif todo:
        _execute_dask([jobs[k] for k in todo], todo, workers, scheduler, finish, failed)
    return [r for r in records if r is not None], resumed


def _execute_dask(jobs: list[Job], index: list[int], workers: int, scheduler: str | None,
                  finish: Callable[[int, dict[str, Any]], None],
                  failed: Callable[[int, BaseException], BatchError]) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:     # pragma: no cover - requirements.txt installs it
        raise BatchError('--executor dask needs the distributed package '
                         '(pip install distributed)') from exc
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = client.map(run_job, jobs, pure=False)
        position = {f.key: k for f, k in zip(futures, index, strict=True)}
        for fut in as_completed(futures):
            k = position[fut.key]
            try:
                rec = fut.result()
            except Exception as exc:
                client.cancel(futures)
                raise failed(k, exc) from exc
            finish(k, rec)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def public(record: dict[str, Any]) -> dict[str, Any]:
    """A record as ``results.json`` has it: without the per-frame samples."""
    return {k: v for k, v in record.items() if k != 'samples'}


def write_outputs(out: Path, spec: BatchSpec, records: Sequence[dict[str, Any]],
                  bounds: dict[str, float | None], extra: dict[str, Any] | None = None
                  ) -> dict[str, Any]:
    """Write ``results.json``, ``results.md`` and the Fig. 8 plots; return the results.

    Each record gets its case's ``time_to_safety_bound_s`` from ``bounds`` (case name to
    :func:`safety_time_bound`), the physical limit its time to safety is judged
    against."""
    records = [{**r, 'time_to_safety_bound_s': bounds.get(r['scenario'])} for r in records]
    unavoidable = sorted({r['scenario'] for r in records if not r['avoidable']})
    results: dict[str, Any] = {
        'batch': {'source': spec.source, 'cases': len(spec.scenario_files),
                  'controllers': list(spec.controllers), 'conditions': list(spec.conditions),
                  'checkpoint': spec.checkpoint or DEFAULT_LABEL,
                  'actuator_tau_s': spec.actuator_tau_s,
                  'unavoidable_cases': len(unavoidable), 'unavoidable_case_names': unavoidable,
                  **(extra or {})},
        'cases': [public(r) for r in records],
        'aggregate': aggregate(records),
    }
    (out / 'results.json').write_text(json.dumps(results, indent=1, sort_keys=True))
    (out / 'results.md').write_text(results_markdown(results))
    for c in spec.controllers if spec.histograms else ():
        for cond in spec.conditions:
            rows = [r for r in records if r['controller'] == c and r['condition'] == cond]
            if rows:
                plot_fig8(rows, out / f'fig8_{c}_{cond}.png',
                          f'{c}, {cond}: {len(rows)} cases ({spec.source})')
    return results


def run_batch(spec: BatchSpec, out: Path, *, executor: str = 'local', workers: int = 1,
              scheduler: str | None = None, threads: int = 1,
              progress: Callable[[dict[str, Any]], None] | None = None,
              extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Plan, execute (resuming) and write a batch; return ``results.json``'s content.

    ``threads`` is torch's intra-op thread count in each worker. The float32 estimates
    round differently with another count (in the 7th digit), so a batch is reproducible
    bit for bit at a fixed ``threads``, for any ``workers`` and executor."""
    if threads < 1:
        raise BatchError(f'threads must be >= 1, got {threads}')
    out.mkdir(parents=True, exist_ok=True)
    jobs = plan_jobs(spec, out, threads=threads)
    started = time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())
    t0 = time.perf_counter()
    records, resumed = execute(jobs, executor=executor, workers=workers, scheduler=scheduler,
                               progress=progress)
    from acc_perception.inference import cpu_description

    # every invocation into OUT, so a resumed batch still reports its whole wall time
    log = out / 'runs' / 'invocations.json'
    invocations = json.loads(log.read_text()) if log.exists() else []
    invocations.append({'started': started,
                        'wall_s': time.perf_counter() - t0, 'jobs_run': len(jobs) - resumed,
                        'jobs_resumed': resumed, 'executor': executor, 'workers': workers,
                        'cpu': cpu_description()})
    log.parent.mkdir(parents=True, exist_ok=True)
    log.write_text(json.dumps(invocations, indent=1))
    info = {'executor': executor, 'workers': workers, 'threads_per_worker': threads,
            'cpu': cpu_description(), 'cores': os.cpu_count(),
            'wall_s_this_invocation': invocations[-1]['wall_s'],
            'wall_s_all_invocations': sum(i['wall_s'] for i in invocations),
            'invocations': invocations, **(extra or {})}
    bounds = {j.name: j.time_to_safety_bound_s for j in jobs}
    return write_outputs(out, spec, records, bounds, info)


def generate_cases(out: Path, *, count: int, source: str, seed: int, duration_s: float,
                   highd: Path | None = None, min_std_mps: float = HIGHD_MIN_STD_MPS
                   ) -> tuple[list[Path], str]:
    """Write the cases of a lead source into ``out/scenarios`` and describe its traces in
    ``out/lead_traces.json`` and ``.png``; return the scenario files and the label."""
    scenarios, label = generated_scenarios(count, source=source, seed=seed,
                                           duration_s=duration_s, highd=highd,
                                           min_std_mps=min_std_mps)
    traces = [sc.profile for sc in scenarios if isinstance(sc.profile, Trace)]
    paths = write_scenarios(scenarios, out / 'scenarios')
    stats = trace_statistics(traces)._asdict()
    (out / 'lead_traces.json').write_text(json.dumps({'source': label, **stats}, indent=1))
    plot_lead_traces({label: traces}, out / 'lead_traces.png')
    return paths, label


def batch_cli(args: Any) -> int:
    """Entry of ``acc batch``."""
    from tqdm import tqdm

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.scenario_dir:
        files = scenario_files(Path(args.scenario_dir))
        source = f'scenario files in {args.scenario_dir}'
    else:
        files, source = generate_cases(out, count=args.cases, source=args.source,
                                       seed=args.seed, duration_s=args.duration,
                                       highd=Path(args.highd) if args.highd else None,
                                       min_std_mps=args.min_std)
    spec = BatchSpec(tuple(files), tuple(args.controller or DEFAULT_CONTROLLERS),
                     tuple(args.condition or CONDITIONS), args.checkpoint, args.actuator_tau,
                     source, keep_bags=not args.no_bags)
    total = len(files) * len(spec.controllers) * len(spec.conditions)
    bar = tqdm(total=total, desc='acc batch', unit='run')

    def progress(rec: dict[str, Any]) -> None:
        bar.update(1)
        bar.set_postfix_str(f'{rec["scenario"]} {rec["condition"]} {rec["controller"]}')

    try:
        results = run_batch(spec, out, executor=args.executor, workers=args.workers,
                            scheduler=args.scheduler, threads=args.threads, progress=progress,
                            extra={'seed': args.seed, 'duration_s': args.duration})
    finally:
        bar.close()
    print(results_markdown(results))
    print(f'[acc batch] wrote {out}/results.json, {out}/results.md and the Fig. 8 plots '
          f'({results["batch"]["wall_s_this_invocation"]:.0f} s)')
    return 0
