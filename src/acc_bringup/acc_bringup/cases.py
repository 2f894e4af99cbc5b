"""The paper's three case studies on top of ``acc batch``: ``acc cases step|ood|batch|all``.

* ``step``: the step-change example of the paper's Fig. 5 (the shipped ``step``
  scenario), one run per controller, with its Fig. 5-style plot;
* ``ood``: the out-of-distribution example of Fig. 9 (``ood_step``: a firetruck in
  HardRainSunset);
* ``batch``: the car-following batch of Section IV-C, generated from a lead source
  (:func:`acc_bringup.batch.generate_cases`), in distribution and out of distribution.

Each study is an :func:`acc_bringup.batch.run_batch` into ``OUT/STUDY`` (resumable, the
same engine, metrics and layout as ``acc batch``); this module only chooses the
scenarios, collects ``OUT/cases.json`` and writes ``OUT/RESULTS.md``. The controller
names are those of :mod:`acc_bringup.batch`; rows named ``paper*`` are the published
formulation.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from acc_bringup.batch import (
    CONDITIONS,
    DEFAULT_LABEL,
    KNOWN_CONTROLLERS,
    BatchError,
    BatchSpec,
    describe_controller,
    fmt_value,
    generate_cases,
    results_markdown,
    run_batch,
)
from acc_bringup.summary import read_case_results, write_case_results
from acc_sim.scenario import SCENARIO_DIR

CONTROLLERS = ('safe', 'paper', 'certainty_equivalent', 'oracle', 'idm', 'paper_oracle', 'safe_aeb')
"""The default comparison of ``acc cases``."""
SINGLE_STUDIES = {'step': ('step', 'Step-change example (Fig. 5)'),
                  'ood': ('ood_step', 'OOD example: firetruck in HardRainSunset (Fig. 9)')}


def _names(text: str, known: tuple[str, ...], what: str) -> tuple[str, ...]:
    names = tuple(n for n in text.split(',') if n)
    bad = sorted(set(names) - set(known))
    if bad or not names:
        raise BatchError(f'unknown {what}(s) {", ".join(bad) or "(none given)"}; known: '
                         f'{", ".join(known)}')
    return names


def single_table(results: dict[str, Any], title: str) -> list[str]:
    """The table of a one-scenario study: one row per controller."""
    lines = [f'**{title}**', '',
             '| controller | collision | min headway [m] | min TTC [s] | time to safety [s] '
             '| unsafe share | max \\|jerk\\| [m/s^3] | speed RMSE, lead > v_s [m/s] '
             '| estimate RMSE, in range [m] | mean sigma, in range [m] |',
             '|---|---|---|---|---|---|---|---|---|---|']
    by_controller = {r['controller']: r for r in results['cases']}
    for c in results['batch']['controllers']:
        r = by_controller.get(c)
        if r is None:
            continue
        lines.append(
            f'| {c} | {fmt_value(r["collision"])} | {fmt_value(r["min_headway_m"])} | '
            f'{fmt_value(r["min_ttc_s"])} | {fmt_value(r["time_to_safety_s"])} | '
            f'{fmt_value(r["unsafe_share"], "{:.1%}")} | {fmt_value(r["jerk_max_abs_mps3"])} | '
            f'{fmt_value(r["speed_rmse_mps"])} | {fmt_value(r["estimate_rmse_in_range_m"])} | '
            f'{fmt_value(r["estimate_sigma_in_range_m"])} |')
    return lines + ['']


def results_text(report: dict[str, Any]) -> str:
    """``RESULTS.md``: the step and OOD tables and the batch table."""
    controllers = report.get('controllers', list(CONTROLLERS))
    lines = ['Controllers: ' + '; '.join(f'`{c}` = {describe_controller(c)}'
                                         for c in controllers) + '.', '']
    for study, (_, title) in SINGLE_STUDIES.items():
        if study in report:
            lines += single_table(report[study], title)
    if 'batch' in report:
        b = report['batch']['batch']
        lines += [f'**Batch of {b["cases"]} car-following cases** ({b["source"]}, '
                  f'{b.get("duration_s", 30.0):g} s each, start 5 m behind and 5 m/s faster, '
                  f'actuator lag {b["actuator_tau_s"]:g} s)', '',
                  results_markdown(report['batch'])]
    return '\n'.join(lines)


def cases_cli(args: Any) -> int:
    """Entry of ``acc cases``."""
    from tqdm import tqdm

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    controllers = _names(args.controllers, KNOWN_CONTROLLERS, 'controller')
    conditions = _names(args.conditions, tuple(CONDITIONS), 'condition')
    report: dict[str, Any] = {'checkpoint': str(args.checkpoint or DEFAULT_LABEL),
                              'controllers': list(controllers),
                              'actuator_tau_s': args.actuator_tau}
    which = ('step', 'ood', 'batch') if args.case == 'all' else (args.case,)
    for study in which:
        if study in SINGLE_STUDIES:
            spec = BatchSpec((SCENARIO_DIR / f'{SINGLE_STUDIES[study][0]}.yaml',), controllers,
                             ('in_distribution',), args.checkpoint, args.actuator_tau,
                             f'the {SINGLE_STUDIES[study][0]} scenario', plot_runs=True,
                             histograms=False)
            report[study] = run_batch(spec, out / study, workers=args.workers,
                                      threads=args.threads)
            print(f'[acc cases] {study}: ' + ', '.join(
                f'{r["controller"]}: min d {r["min_headway_m"]:.1f} m, collision '
                f'{r["collision"]}' for r in report[study]['cases']))
            continue
        files, label = generate_cases(out / 'batch', count=args.count,
                                      source='highd' if args.highd else args.source,
                                      seed=args.seed, duration_s=args.duration,
                                      highd=Path(args.highd) if args.highd else None,
                                      min_std_mps=args.min_std)
        spec = BatchSpec(tuple(files), controllers, conditions, args.checkpoint,
                         args.actuator_tau, label)
        bar = tqdm(total=len(files) * len(controllers) * len(conditions), desc='batch',
                   unit='run')
        def tick(_record: dict[str, Any], bar: Any = bar) -> None:
            bar.update(1)

        try:
            report['batch'] = run_batch(spec, out / 'batch', workers=args.workers,
                                        threads=args.threads, progress=tick,
                                        extra={'seed': args.seed, 'duration_s': args.duration})
        finally:
            bar.close()
    prior = read_case_results(out / 'cases.json')
    prior.update(report)
    write_case_results(out / 'cases.json', prior)
    (out / 'RESULTS.md').write_text(results_text(prior))
    print((out / 'RESULTS.md').read_text())
    return 0
