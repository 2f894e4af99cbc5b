"""The paper's case studies with baselines: ``acc cases step|batch|ood|all``.

Controllers compared on identical scenarios (same plant, renderer seed and MPC weights),
each a controller profile (:mod:`acc_controller.profiles`) on a perception:

* ``safe`` (the default profile): the deep ensemble's (p_k, sigma_k^2) into the
  safety-priority MPC with the lead-state filter;
* ``paper``: the ensemble into the published formulation (Prop. 2, L1 slack), the
  paper's own system, labelled as such in every table;
* ``certainty_equivalent``: ``safe`` with the variance set to 0 (trusts the mean);
* ``paper_mean``: ``paper`` with the variance set to 0;
* ``oracle``: the true headway with zero variance into ``safe`` (perfect perception);
* ``paper_oracle``: the true headway into ``paper``;
* any of them with ``_aeb`` (not in the paper, opt-in): the supervisor's
  emergency-braking layer on (``SupervisorParams.emergency_brake``).

The batch follows the paper's Section IV-C: lead-speed traces with a standard deviation
above 4 m/s (real highD traces when ``--highd DIR`` is given, otherwise the SYNTHETIC
generator, labelled as such), the ego starting 5 m behind the lead and 5 m/s faster,
and v_s set to the trace's mean speed. Metrics are pooled over all 10 Hz frames.

Every batch case is also run open loop with the strongest braking the plant allows (the
command a_min from t = 0 on, :func:`full_braking_collision`). No controller can keep its
ego behind that one (the actuator lag is a positive filter, speeds stop at 0), so a case
in which it collides is physically unavoidable for this plant and start; the tables
count collisions in the avoidable cases separately.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from acc_bringup.engine import EnsemblePerception, OraclePerception, Perception, run_in_process
from acc_bringup.report import (
    RunSeries,
    collision,
    frame_metrics,
    plot_run,
    read_series,
    run_params,
    summarize,
)
from acc_bringup.summary import (
    PooledMetrics,
    RunSummary,
    read_case_results,
    read_summary,
    write_case_results,
    write_summary,
)
from acc_controller.profiles import profile_params
from acc_controller.supervisor import SupervisorParams
from acc_sim.plant import Collision, PlantParams
from acc_sim.profiles import Trace, load_highd, synthetic_batch, wltc_batch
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
}
KNOWN_CONTROLLERS = tuple(BASE_CONTROLLERS) + tuple(f'{c}_aeb' for c in BASE_CONTROLLERS)
CONTROLLERS = ('safe', 'paper', 'oracle', 'paper_oracle', 'safe_aeb', 'paper_aeb')
"""The default comparison of ``acc cases``."""
CONDITIONS: dict[str, dict[str, str] | None] = {
    'in_distribution': None,      # the scenario's own camera settings
    'ood': {'vehicle': 'firetruck', 'weather': 'HardRainSunset'},
}


def controller_spec(name: str) -> tuple[str, str, bool]:
    """(profile, perception, emergency layer) of a controller name.

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    base, aeb = (name[:-4], True) if name.endswith('_aeb') else (name, False)
    if base not in BASE_CONTROLLERS:
        raise ValueError(f'unknown controller {name!r}; known: {", ".join(KNOWN_CONTROLLERS)}')
    profile, perception = BASE_CONTROLLERS[base]
    return profile, perception, aeb


def _perception(kind: str, estimator: Any) -> Perception:
    if kind == 'truth':
        return OraclePerception()
    return EnsemblePerception(estimator, variance_scale=0.0 if kind == 'mean' else 1.0)


def with_condition(scenario: Scenario, condition: str) -> Scenario:
    """``scenario`` under a named camera condition (``ood``: firetruck, HardRainSunset)."""
    camera = CONDITIONS[condition]
    if camera is None:
        return scenario
    data = scenario.to_dict()
    data['camera'] = dict(camera)
    return scenario_from_dict(data, profile=scenario.profile)


def batch_scenarios(count: int, *, seed: int, duration_s: float,
                    highd: Path | None = None, source: str = 'synthetic'
                    ) -> tuple[list[Scenario], str]:
    """The batch's scenarios and the source of their lead traces: real highD recordings
    when ``highd`` is given, else ``source``: ``synthetic`` (the generator) or ``wltc``
    (windows of the WLTC class 3b cycle with speed std > 4 m/s)."""
    kind = 'highd' if highd is not None else source
    if highd is not None:
        traces: list[Trace] = load_highd(highd)[:count]
        label = f'highD ({highd})'
    elif source == 'wltc':
        traces = wltc_batch(count, seed, duration_s=duration_s)
        label = 'WLTC class 3b windows (std > 4 m/s)'
    elif source == 'synthetic':
        traces = synthetic_batch(count, seed, duration_s=duration_s)
        label = 'SYNTHETIC traces (no highD data given)'
    else:
        raise ValueError(f'unknown lead source {source!r}; known: synthetic, wltc, highd')
    scenarios = []
    for k, trace in enumerate(traces):
        n = int(np.searchsorted(trace.times_s - trace.times_s[0], duration_s, side='right'))
        cut = Trace(trace.times_s[:n], trace.speeds_mps[:n], trace.label)
        dur = min(duration_s, cut.duration_s)
        scenarios.append(scenario_from_dict({
            'name': f'batch_{k:02d}', 'duration_s': dur,
            'set_speed_mps': float(np.clip(cut.mean_mps, 0.0, 34.0)),
            'initial_headway_m': 5.0, 'initial_relative_speed_mps': -5.0,
            'lead': {'profile': kind, 'trace': cut.label}, 'seed': seed * 1000 + k},
            profile=cut))
    return scenarios, label


def open_loop_collision(scenario: Scenario, accel_mps2: float,
                        sim_params: SimParams | None = None) -> Collision | None:
    """Run ``scenario`` with the command held at ``accel_mps2`` from t = 0 (no
    perception, no controller); return its collision, if any."""
    core = SimCore(scenario, sim_params, render=False)
    core.set_command(accel_mps2)
    while not core.done:
        core.advance()
    return core.collision


def full_braking_collision(scenario: Scenario, sim_params: SimParams | None = None
                           ) -> Collision | None:
    """:func:`open_loop_collision` at the plant's a_min.

    With a first-order actuator lag the ego's acceleration is a monotone function of the
    command history and its speed stops at 0, so this ego is at every instant at or
    behind the ego of any admissible command sequence: if it collides, so does every
    controller."""
    params = sim_params or SimParams()
    return open_loop_collision(scenario, params.plant.accel_min_mps2, params)


def _pooled(series: list[RunSeries],
            unavoidable: list[bool] | None = None) -> PooledMetrics:
    ttc, tts, acc, jerk, unsafe, rmse, collisions, min_d = [], [], [], [], [], [], 0, []
    avoidable_collisions: list[int] = []
    for k, s in enumerate(series):
        rp = run_params(s)   # each run's own d_s and T_s, from its bag
        fm = frame_metrics(s, stop_distance_m=rp.stop_distance_m,
                           time_headway_s=rp.time_headway_s)
        t, d, v, vl, safe = fm.t, fm.d, fm.v, fm.v_lead, fm.safe
        ttc.append(fm.ttc)
        tts.append(float(t[np.argmax(safe)] - t[0]) if safe.any() else math.inf)
        acc.append(np.abs(fm.accel))
        jerk.append(np.abs(fm.jerk))
        unsafe.append(float(np.mean(~safe)))
        collided = collision(s, fm)[0]
        collisions += int(collided)
        if collided and not (unavoidable and unavoidable[k]):
            avoidable_collisions.append(k)
        min_d.append(float(d.min()))
        faster = vl > s.set_speed
        if faster.any():
            rmse.append(float(np.sqrt(np.mean((v[faster] - s.set_speed) ** 2))))
    all_ttc, all_acc, all_jerk = np.concatenate(ttc), np.concatenate(acc), np.concatenate(jerk)
    finite_tts = [x for x in tts if math.isfinite(x)]
    return {
        'cases': len(series), 'collisions': collisions, 'min_headway_m': float(min(min_d)),
        'avoidable_collisions': len(avoidable_collisions),
        'avoidable_collision_cases': avoidable_collisions,
        'frames': int(all_ttc.size),
        'ttc_below_2s_share': float(np.mean(all_ttc < 2)),
        'ttc_below_4s_share': float(np.mean(all_ttc < 4)),
        'min_ttc_s': float(all_ttc.min()),
        'time_to_safety_median_s': float(np.median(finite_tts)) if finite_tts else None,
        'time_to_safety_max_s': float(max(finite_tts)) if finite_tts else None,
        'never_safe_cases': int(sum(not math.isfinite(x) for x in tts)),
        'unsafe_share_mean': float(np.mean(unsafe)),
        'accel_p95_abs_mps2': float(np.percentile(all_acc, 95)),
        'jerk_p95_abs_mps3': float(np.percentile(all_jerk, 95)),
        'jerk_below_2_share': float(np.mean(all_jerk < 2.0)),
        'speed_rmse_mean_mps': float(np.mean(rmse)) if rmse else None,
        '_hist': {'ttc': all_ttc[np.isfinite(all_ttc)].tolist(), 'tts': finite_tts,
                  'acc': all_acc.tolist(), 'jerk': all_jerk.tolist()},
    }


def _plot_batch(pooled: dict[str, PooledMetrics], path: Path) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(9, 6.5))
    keys = (('ttc', 'time to collision [s]', (0, 20)), ('tts', 'time to safety [s]', None),
            ('acc', '|acceleration| [m/s$^2$]', None), ('jerk', '|jerk| [m/s$^3$]', (0, 6)))
    for a, (key, label, rng) in zip(ax.ravel(), keys, strict=True):
        for name, p in pooled.items():
            hist = p.get('_hist')
            data = np.array(hist[key] if hist is not None else [])  # type: ignore[literal-required]
            if data.size:
                a.hist(data, bins=40, range=rng, histtype='step', lw=1.3, label=name,
                       density=key != 'tts')
        a.set_xlabel(label)
        a.legend(fontsize=8)
    ax[0, 0].set_yscale('log')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_case(scenario: Scenario, out: Path, controllers: tuple[str, ...], estimator: Any,
             *, plot: bool, sim_params: SimParams | None = None) -> dict[str, RunSummary]:
    """Run one scenario with each controller; return per-controller summaries."""
    result = {}
    for name in controllers:
        case_dir = out / name
        if (case_dir / 'summary.json').exists() and (case_dir / 'bag' / 'metadata.yaml').exists():
            # finished earlier: recompute the metrics from its bag, do not simulate again
            old = read_summary(case_dir / 'summary.json')
            summary = summarize(read_series(case_dir / 'bag'))
            summary['wall_s'] = old.get('wall_s')
            write_summary(case_dir / 'summary.json', summary)
            result[name] = summary
            continue
        case_dir.mkdir(parents=True, exist_ok=True)
        bag = case_dir / 'bag'
        if bag.exists():
            import shutil
            shutil.rmtree(bag)
        t0 = time.perf_counter()
        profile, perception, aeb = controller_spec(name)
        sup = SupervisorParams(set_speed_mps=scenario.set_speed_mps, emergency_brake=aeb)
        run_in_process(scenario, bag, perception=_perception(perception, estimator),
                       record_images=False, sim_params=sim_params, sup_params=sup,
                       mpc_params=profile_params(profile))
        series = read_series(bag)
        summary = summarize(series)
        summary['wall_s'] = time.perf_counter() - t0
        if plot:
            plot_run(series, case_dir / 'run.png', title=f'{scenario.name}: {name}')
        write_summary(case_dir / 'summary.json', summary)
        result[name] = summary
    return result


def cases_cli(args: Any) -> int:
    """Entry of ``acc cases``."""
    from tqdm import tqdm

    from acc_perception.inference import HeadwayEstimator

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    controllers = tuple(args.controllers.split(','))
    unknown = sorted(set(controllers) - set(KNOWN_CONTROLLERS))
    if unknown:
        raise SystemExit(f'acc cases: unknown controller(s) {", ".join(unknown)}; known: '
                         f'{", ".join(KNOWN_CONTROLLERS)}')
    conditions = tuple(args.conditions.split(','))
    bad = sorted(set(conditions) - set(CONDITIONS))
    if bad:
        raise SystemExit(f'acc cases: unknown condition(s) {", ".join(bad)}; known: '
                         f'{", ".join(CONDITIONS)}')
    estimator = HeadwayEstimator(args.checkpoint)
    sim_params = SimParams(plant=PlantParams(actuator_tau_s=args.actuator_tau))
    report: dict[str, Any] = {'checkpoint': str(args.checkpoint or 'shipped default'),
                              'controllers': list(controllers),
                              'actuator_tau_s': args.actuator_tau}
    which = ('step', 'ood', 'batch') if args.case == 'all' else (args.case,)
    for case in which:
        if case in ('step', 'ood'):
            scenario = load_scenario('step' if case == 'step' else 'ood_step')
            report[case] = run_case(scenario, out / case, controllers, estimator, plot=True,
                                    sim_params=sim_params)
            print(f'[acc cases] {case}: ' + ', '.join(
                f'{c}: min d {report[case][c]["min_headway_m"]:.1f} m, collision '
                f'{report[case][c]["collision"]}' for c in controllers))
        else:
            base, source = batch_scenarios(args.count, seed=args.seed,
                                           duration_s=args.duration,
                                           highd=Path(args.highd) if args.highd else None,
                                           source=args.source)
            # the camera does not change the physics: one full-braking bound per case
            unavoidable = [full_braking_collision(sc, sim_params) is not None for sc in base]
            for condition in conditions:
                key, folder = batch_key(condition), out / batch_key(condition)
                scenarios = [with_condition(sc, condition) for sc in base]
                series: dict[str, list[RunSeries]] = {c: [] for c in controllers}
                for sc in tqdm(scenarios, desc=key, unit='case'):
                    run_case(sc, folder / sc.name, controllers, estimator, plot=False,
                             sim_params=sim_params)
                    for c in controllers:
                        series[c].append(read_series(folder / sc.name / c / 'bag'))
                pooled = {c: _pooled(series[c], unavoidable=unavoidable) for c in controllers}
                _plot_batch(pooled, folder / 'batch.png')
                report[key] = {'source': source, 'count': len(scenarios),
                               'condition': condition, 'duration_s': args.duration,
                               'actuator_tau_s': args.actuator_tau, 'seed': args.seed,
                               'unavoidable_cases': [k for k, u in enumerate(unavoidable) if u],
                               **{c: {k: v for k, v in p.items() if k != '_hist'}
                                  for c, p in pooled.items()}}
    prior = read_case_results(out / 'cases.json')
    prior.update(report)
    write_case_results(out / 'cases.json', prior)
    (out / 'RESULTS.md').write_text(results_markdown(prior))
    print((out / 'RESULTS.md').read_text())
    return 0


def batch_key(condition: str) -> str:
    """The report key and folder of a batch condition: ``batch``, ``batch_ood``."""
    return 'batch' if condition == 'in_distribution' else f'batch_{condition}'


def _fmt(v: Any, spec: str = '{:.2f}') -> str:
    if v is None:
        return 'n/a'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    return spec.format(v)


def _avoidable(s: dict[str, Any], batch: dict[str, Any]) -> str:
    if 'avoidable_collisions' not in s or 'unavoidable_cases' not in batch:
        return 'n/a'
    cases = ', '.join(f'{k:02d}' for k in s['avoidable_collision_cases'])
    total = batch['count'] - len(batch['unavoidable_cases'])
    return f'{s["avoidable_collisions"]} / {total}' + (f' (cases {cases})' if cases else '')


def _describe(name: str) -> str:
    """A short label of a controller name for the tables' legend."""
    try:
        profile, perception, aeb = controller_spec(name)
    except ValueError:
        return 'an earlier run\'s controller'
    what = {'ensemble': 'ensemble', 'mean': 'ensemble mean, variance 0',
            'truth': 'true headway, variance 0'}[perception]
    prof = 'the paper\'s formulation' if profile == 'paper' else 'the safe profile'
    return f'{what} into {prof}' + (' + emergency layer' if aeb else '')


def results_markdown(r: dict[str, Any]) -> str:
    """Markdown tables of the case studies."""
    lines: list[str] = []
    controllers = r.get('controllers', list(CONTROLLERS))
    lines += ['Controllers: ' + '; '.join(
        f'`{c}` = ' + _describe(c) for c in controllers) + '.', '']
    for case, title in (('step', 'Step-change example (Fig. 5)'),
                        ('ood', 'OOD example: firetruck in HardRainSunset (Fig. 9)')):
        if case not in r:
            continue
        lines += [f'**{title}**', '',
                  '| controller | collision | min headway [m] | min TTC [s] | time to safety [s] '
                  '| unsafe share | max \\|jerk\\| [m/s^3] | speed RMSE, lead > v_s [m/s] '
                  '| estimate RMSE, 1-25 m [m] | mean sigma, 1-25 m [m] |',
                  '|---|---|---|---|---|---|---|---|---|---|']
        for c in controllers:
            if c not in r[case]:
                continue
            s = r[case][c]
            est = s.get('estimation', {})
            lines.append(
                f'| {c} | {_fmt(s["collision"])} | {_fmt(s["min_headway_m"])} | '
                f'{_fmt(s.get("min_ttc_s"))} | {_fmt(s.get("time_to_safety_s"))} | '
                f'{_fmt(s.get("unsafe_share"), "{:.1%}")} | {_fmt(s.get("jerk_max_abs_mps3"))} | '
                f'{_fmt(s.get("speed_tracking_rmse_mps"))} | {_fmt(est.get("in_range_rmse_m"))} | '
                f'{_fmt(est.get("in_range_mean_sigma_m"))} |')
        lines.append('')
    for key in sorted(k for k in r if k == 'batch' or k.startswith('batch_')):
        b = r[key]
        cond = b.get('condition', 'in_distribution')
        camera = ('each case\'s own camera (sedan, ClearNoon)' if cond == 'in_distribution'
                  else 'out of distribution: firetruck in HardRainSunset')
        lines += [f'**Batch of {b["count"]} car-following cases, {camera}** ({b["source"]}, '
                  f'{b["duration_s"]:.0f} s each, start 5 m behind and 5 m/s faster, actuator '
                  f'lag {b.get("actuator_tau_s", 0.5):g} s)', '']
        if 'unavoidable_cases' in b:
            n_un = len(b['unavoidable_cases'])
            lines += [f'{n_un} of the {b["count"]} cases collide even when braking at a_min '
                      'from t = 0 (physically unavoidable with this plant and start); '
                      f'"avoidable" counts collisions in the other {b["count"] - n_un}.', '']
        lines += ['| controller | collisions | in avoidable cases | min headway [m] '
                  '| frames TTC < 2 s | frames TTC < 4 s '
                  '| time to safety median / max [s] | unsafe share | p95 \\|accel\\| [m/s^2] '
                  '| p95 \\|jerk\\| [m/s^3] | frames \\|jerk\\| < 2 | speed RMSE [m/s] |',
                  '|---|---|---|---|---|---|---|---|---|---|---|---|']
        for c in controllers:
            if c not in b:
                continue
            s = b[c]
            lines.append(
                f'| {c} | {s["collisions"]} / {s["cases"]} | '
                f'{_avoidable(s, b)} | {_fmt(s["min_headway_m"])} | '
                f'{_fmt(s["ttc_below_2s_share"], "{:.1%}")} | '
                f'{_fmt(s["ttc_below_4s_share"], "{:.1%}")} | '
                f'{_fmt(s["time_to_safety_median_s"])} / {_fmt(s["time_to_safety_max_s"])} | '
                f'{_fmt(s["unsafe_share_mean"], "{:.1%}")} | {_fmt(s["accel_p95_abs_mps2"])} | '
                f'{_fmt(s["jerk_p95_abs_mps3"])} | {_fmt(s["jerk_below_2_share"], "{:.1%}")} | '
                f'{_fmt(s["speed_rmse_mean_mps"])} |')
        lines.append('')
    return '\n'.join(lines)
