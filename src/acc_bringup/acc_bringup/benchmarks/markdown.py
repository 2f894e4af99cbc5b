"""``docs/benchmarks.md`` from ``acc bench``'s results: the machine, one table per
section, and the issue's targets read off the figures (met or missed)."""

from __future__ import annotations

from typing import Any

from acc_bringup.benchmarks.training import BASELINE

MODELS = ('paper', 'compact_censored', 'compact', 'long_range')
MPC_ROWS = ('osqp_update_solve', 'osqp_full_step', 'tick_safe', 'tick_safe_pure_python',
            'tick_safe_public_osqp', 'tick_safe_private_osqp', 'tick_safe_with_update',
            'tick_safe_with_update_steady', 'tick_safe_with_update_first',
            'tick_safe_with_update_pure_python', 'filter_update_safe',
            'filter_update_safe_pure_python', 'tick_safe_single_model',
            'tick_safe_with_update_single_model', 'filter_update_safe_single_model',
            'tick_paper', 'tick_paper_pure_python', 'tick_paper_public_osqp',
            'tick_paper_private_osqp', 'cvxpy_rebuild', 'cvxpy_dpp', 'pydrake')
# releases before 2026-12-17 drove OSQP through its public wrapper and timed the
# compiled workspace as ``*_private_osqp``; since then the package drives it directly
# and ``*_public_osqp`` is the baseline
# ``fp32_frozen_unfolded`` since 2026-12-22 (before, ``fp32_frozen`` was that graph)
PATHS = ('fp32_eager', 'fp32_frozen_unfolded', 'fp32_frozen', 'bf16_frozen', 'bf16_eager',
         'fp32_ensemble_eager', 'int8_eager')
AGAINST = {'bf16': 'bf16 against fp32', 'int8': 'int8 against fp32',
           'int8_emulated': 'int8 emulated (fp32 arithmetic on int8-rounded tensors) '
                            'against fp32',
           'folded': 'the folded ensemble against the unfolded one (fp32)'}
"""The accuracy notes of a model: the prefix of its ``*_diff`` figures -> what they
compare."""


def _pct(fraction: float) -> str:
    """A relative difference as a percentage: two decimals, or two significant digits
    below 0.01 % (float rounding)."""
    pct = 100 * fraction
    return f'{pct:.2f} %' if pct == 0 or pct >= 0.01 else f'{pct:.1e} %'


def _num(v: Any, fmt: str = '{:.2f}') -> str:
    return fmt.format(v) if isinstance(v, int | float) else str(v)


def _machine(m: dict[str, Any]) -> list[str]:
    isa = ', '.join(f'{k}: {"yes" if v else "no"}' for k, v in m['isa'].items())
    libs = ', '.join(f'{k} {v}' for k, v in m['libraries'].items())
    return ['| machine | |', '|---|---|', f'| CPU | {m["cpu"]} |', f'| ISA flags | {isa} |',
            f'| cores | {m["cores"]} |', f'| torch threads | {m["torch_threads"]} |',
            f'| CUDA | {m["cuda"] or "none"} |', f'| Python | {m["python"]} |',
            f'| libraries | {libs} |', '']


def _first_tick_note(r: dict[str, Any]) -> str:
    """How the safe ticks split into each case's first and the steady ones, where the
    result has the split (releases before 2026-12-20 did not)."""
    first, steady = r.get('tick_safe_with_update_first'), r.get('tick_safe_with_update_steady')
    if not (isinstance(first, dict) and isinstance(steady, dict)):
        return ''
    share = first['n'] / max(first['n'] + steady['n'], 1)
    return (', `tick_safe_with_update_steady` the same without each case\'s first tick, '
            'which `tick_safe_with_update_first` times alone (a new controller\'s first '
            f'tick, on a cold OSQP workspace: {share * 100:.1f} % of the bench\'s ticks, '
            'where a drive has one per controller start)')


def _mpc(r: dict[str, Any]) -> list[str]:
    base = r['osqp_update_solve']['median_us']
    out = [f'{r["states"]} random states, the slow baselines on the first '
           f'{r["baseline_states"]}; `tick_*`: whole control ticks of each profile on '
           f'{r["tick_cases"]} closed-loop cases' + (
               ', the estimates fused as they arrive, as in the node (`filter_update_safe`: '
               'the fusion of one in-range estimate; `tick_safe_with_update`: a '
               'tick plus the fusion before it' + _first_tick_note(r) + '; `*_single_model`: '
               'the previous release\'s '
               'one-model filter, the baseline of the interacting multiple model'
               if 'tick_safe_with_update' in r else
               ', each `safe` tick also fusing the estimates since the previous one (results '
               'of a release before the interacting multiple model') + (
               '; `*_public_osqp`: OSQP driven through its public wrapper only, the '
               'baseline of the package\'s direct calls).' if 'tick_safe_public_osqp' in r else
               '; `*_private_osqp`: osqp\'s private compiled object, a baseline the package '
               'did not use then).') + (
               f' Controller core: {r["controller_core"]}' + (
                   '; `*_pure_python`: the same ticks interpreted, its baseline.'
                   if 'tick_safe_pure_python' in r else f'. {r.get("pure_python", "")}')
               if 'controller_core' in r else ''), '',
           '| MPC | median [us] | p99 [us] | median vs OSQP update+solve |', '|---|---|---|---|']
    for k in MPC_ROWS:
        v = r.get(k)
        if isinstance(v, dict) and 'median_us' in v:
            out.append(f'| {k} | {v["median_us"]:.1f} | {v["p99_us"]:.1f} | '
                       f'{v["median_us"] / base:.1f}x |')
        elif k in ('cvxpy_rebuild', 'cvxpy_dpp', 'pydrake') and isinstance(v, str):
            out.append(f'| {k} | {v} | | |')
    err = r.get('max_first_action_error_vs_tight_clarabel_mps2', {})
    out += ['', 'Largest first-action error against Clarabel at tight tolerances [m/s^2]: '
            + ', '.join(f'{k} {v:.1e}' for k, v in err.items()) + '.', '']
    return out


def _inference(r: dict[str, Any]) -> list[str]:
    rounds = int(r.get('rounds', 1))
    how = (f' in each of {rounds} rounds (every model in a fresh process per round, the '
           'models in a rotating order); each figure is the median of the rounds, their '
           'lowest and highest after it' if rounds > 1 else '')
    out = [f'{r["threads"]} torch threads, at least {r["seconds_per_path"]:g} s per path'
           f'{how}. Pairs per second (and the ratio to `fp32_eager`, the baseline of the '
           'same run).',
           '', '| model | ' + ' | '.join(PATHS) + ' | `precision: auto` takes |',
           '|---|' + '---|' * (len(PATHS) + 1)]
    notes = []
    for name in MODELS:
        v = r.get(name)
        if v is None:
            continue
        if not isinstance(v, dict):
            out.append(f'| {name} | {v} |' + ' |' * len(PATHS))
            continue
        rates = v['pairs_per_s']
        base = rates['fp32_eager']
        gpu = {k: x for k, x in rates.items() if k.startswith('cuda_')}
        if gpu:
            notes.append(f'{name} on {results_gpu(r)}: ' + ', '.join(
                f'{k} {x:.1f} pairs/s' for k, x in gpu.items()))
        cells = []
        for p in PATHS:
            x = rates.get(p)
            if isinstance(x, int | float):
                each = v.get('pairs_per_s_rounds', {}).get(p, [])
                span = f' {min(each):.1f}-{max(each):.1f}' if len(each) > 1 else ''
                cells.append(f'{x:.2f} ({x / base:.2f}x){span}')
            else:
                cells.append('n/a')
                if x:
                    notes.append(f'{name} {p}: {x}')
        out.append(f'| {name} ({v["image_hw"][1]}x{v["image_hw"][0]}, {v["members"]} members) '
                   f'| ' + ' | '.join(cells) + f' | {v["auto_path"]} |')
        for prec, against in AGAINST.items():
            if f'{prec}_max_rel_mean_diff' in v:
                notes.append(f'{name}: {against}, relative difference of the '
                             f'members\' means {_pct(v[f"{prec}_mean_rel_mean_diff"])} '
                             f'on average ({_pct(v[f"{prec}_max_rel_mean_diff"])} at '
                             f'most), of their sigmas '
                             f'{_pct(v[f"{prec}_mean_rel_sigma_diff"])} '
                             f'({_pct(v[f"{prec}_max_rel_sigma_diff"])})')
    # runs before 2026-12-23 measured no emulated int8: their pages do not claim it
    emulated = any(isinstance(r.get(m), dict) and 'int8_emulated_mean_rel_mean_diff' in r[m]
                   for m in MODELS)
    notes.append('int8_eager: the encoders in int8 (oneDNN, post-training quantization on 32 '
                 'rendered pairs, heads fp32), against fp32_ensemble_eager, the same call in '
                 'fp32, where the CPU has AMX-INT8 or AVX512-VNNI'
                 + ('; its accuracy is also emulated on every CPU for the trained models'
                    if emulated else '')
                 + '. Measured, not a runtime path: on the shipped ensembles its error is '
                 'above the 1 % that bf16 keeps (acc_perception.quantize). The paper '
                 'preset\'s weights are random, so its int8 error says nothing')
    return out + [''] + [f'- {n}' for n in dict.fromkeys(notes)] + ['']


def results_gpu(r: dict[str, Any]) -> str:
    """The GPU's name where the inference section recorded one."""
    return str(r.get('cuda') or 'the GPU')


def _render(r: dict[str, Any]) -> list[str]:
    out = [f'One core, {r["pairs_per_combination"]} pairs per combination, noise and lens '
           'effects on.', '', '| vehicle/weather | default rig [pairs/s] | long-range rig '
           '[pairs/s] |', '|---|---|---|']
    for k, v in r['default'].items():
        out.append(f'| {k} | {v:.0f} | {r["long_range"].get(k, float("nan")):.0f} |')
    return out + ['']


def _dataset(r: dict[str, Any]) -> list[str]:
    return [f'`acc dataset`, default rig: {r["samples"]} samples in {r["wall_s"]:.1f} s with '
            f'{r["workers"]} workers = **{r["samples_per_s"]:.0f} samples/s**.', '']


def _training(r: dict[str, Any]) -> list[str]:
    """The time per epoch of each preset (:mod:`acc_bringup.benchmarks.training`)."""
    out = [f'{r["threads"]} torch threads. Each member is timed on the step training runs '
           '(`train_step`: forward, Gaussian NLL, backward, clipping, SGD) at its preset\'s '
           'batch and input size, random images and labels, after a warm-up step, then '
           'on its validation pass (fp32, as in training). An epoch is ceil(train pairs / '
           'batch) steps plus the validation pairs, per member, for the recipe named; the '
           'members train one after the other. Not counted: loading the dataset, writing '
           'checkpoints. Each preset ran in a fresh process: its peak memory, and with it '
           'the dataset that training holds at the model\'s size (at least what a run '
           'needs).', '',
           '| preset | recipe (pairs, epochs) | precision | epoch [min] | the recipe\'s '
           'training [h] | peak memory [MiB] | with the dataset [MiB] |',
           '|---|---|---|---|---|---|---|']
    notes: list[str] = []
    # page faults per step: recorded since the allocator baseline (older results lack it)
    faults = any('minor_faults_per_step' in m for v in r.values() if isinstance(v, dict)
                 for t in v.values() if isinstance(t, dict) and 'members' in t
                 for m in t['members'].values())
    members = ['| preset | member | precision | batch | pairs/s | s per step (steps timed) | '
               + ('minor page faults per step | ' if faults else '')
               + 'validation [ms/pair] | epoch [min] |',
               '|---|---|---|---|---|---|---|---|' + ('---|' if faults else '')]
    for key, v in r.items():
        if key in ('threads', 'section_wall_s', 'error', 'partial', 'traceback',
                   'allocator_speedup'):
            continue
        preset = ('compact, glibc\'s allocator as it comes (baseline)' if key == BASELINE
                  else key)
        if not isinstance(v, dict):
            out.append(f'| {preset} | {v} | | | | | |')
            continue
        recipe = v['recipe']
        for precision in ('fp32', 'bf16'):
            t = v.get(precision)
            if not isinstance(t, dict):
                continue
            taken = ' (training takes it)' if v['train_takes'] == precision else ''
            out.append(f'| {preset} | {recipe["what"]}: {recipe["pairs"]}, {recipe["epochs"]} | '
                       f'{precision}{taken} | {t["epoch_min"]:.1f} | {t["training_h"]:.1f} | '
                       f'{v["peak_rss_mib"]:.0f} | '
                       f'{_num(v.get("training_memory_mib"), "{:.0f}")} |')
            for arch, m in t['members'].items():
                scaled = (f', scaled from a batch of {m["scaled_from_batch"]}'
                          if 'scaled_from_batch' in m else '')
                members.append(f'| {preset} | {arch} | {precision} | {m["batch"]} | '
                               f'{m["samples_per_s"]:.1f} | {m["step_s"]:.2f} '
                               f'({m["steps_timed"]}{scaled}) | '
                               + (f'{_num(m.get("minor_faults_per_step", "-"), "{:.0f}")} | '
                                  if faults else '')
                               + f'{m["val_ms_per_sample"]:.1f} | {m["epoch_min"]:.2f} |')
        notes.append(f'{preset} on {v["device"]}: bf16 {v["bf16_status"]}' + (
            f'; bf16 makes an epoch {v["bf16_speedup"]:.2f}x as fast as fp32'
            if 'bf16_speedup' in v else '') + '.')
    if 'allocator_speedup' in r:
        kept = [p for p, v in r.items() if isinstance(v, dict) and v.get('allocator') == 'retained']
        left = [p for p, v in r.items() if isinstance(v, dict) and p != BASELINE
                and 'allocator' in v and v['allocator'] != 'retained']
        notes.append('Each preset ran with the allocator `acc train` takes for it: freed '
                     'memory kept for the next step (`acc_perception.allocator`) for '
                     + (', '.join(kept) or 'none') + '; glibc\'s allocator as it comes for '
                     + (', '.join(left) or 'none') + '. Keeping it makes the compact epoch '
                     f'{r["allocator_speedup"]:.2f}x as fast as glibc\'s allocator as it '
                     'comes (the baseline row, same run).')
    return out + [''] + notes + [''] + members + ['']


def _bag(r: dict[str, Any]) -> list[str]:
    return ['| bag writing | frames/s | MB/s |', '|---|---|---|',
            f'| BagWriter (rosbag2 MCAP, {r["bytes_per_frame"] / 1e3:.0f} kB per frame) | '
            f'{r["bag_frames_per_s"]:.0f} | {r["bag_mb_per_s"]:.0f} |',
            f'| plain file write of the same bytes (baseline) | | {r["raw_file_mb_per_s"]:.0f} |',
            '', f'BagWriter runs at {r["bag_vs_raw"]:.2f}x the plain write.', '']


def _dds_rows(r: dict[str, Any], executor: str) -> list[str]:
    est, cmd = r.get('estimate_above_inference_ms', {}), r.get('command_above_inference_ms', {})
    inf = r.get('inference_ms', {})
    if not est.get('count'):
        return [f'| {executor} | no frames joined: see the JSON | | |']
    nan = float('nan')

    def row(label: str, d: dict[str, Any]) -> str:
        return (f'| {executor} | {label} | {d.get("median", nan):.2f} | '
                f'{d.get("p99", nan):.2f} | {d.get("max", nan):.2f} |')

    published = [row(f'image -> {what} published, above inference', r[key])
                 for what, key in (('estimate', 'estimate_published_above_inference_ms'),
                                   ('command', 'command_published_above_inference_ms'))
                 if r.get(key, {}).get('count')]
    return [*published,
            row('image -> estimate back at the simulator, above inference', est),
            row('image -> command back at the simulator, above inference', cmd),
            row('inference (perception\'s own figure)', inf)]


def _dds_runs(r: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """(name, run) of the DDS section's graph runs: the default executor's, the
    ``events`` run where there is one, then the real-time runs where there are (named
    ``<executor>, SCHED_FIFO <priority>``)."""
    default = str(r.get('executor', 'single_threaded'))
    runs = [(default, r)]
    if isinstance(r.get('events'), dict):
        runs.append(('events', r['events']))
    realtime = r.get('realtime', {})
    if isinstance(realtime, dict):
        # the default executor's first, as above (the JSON may hold them sorted)
        ordered = sorted(realtime.get('runs', {}).items(), key=lambda kv: kv[0] != default)
        runs += [(f'{executor}, SCHED_FIFO {realtime.get("priority")}', run)
                 for executor, run in ordered if isinstance(run, dict)]
    return runs


def _dds(r: dict[str, Any]) -> list[str]:
    if 'scenario' not in r:
        return ['No run: see the JSON.', '']
    runs = _dds_runs(r)
    return [f'Lockstep runs of `{r["scenario"]}` over DDS, {", ".join(r["processes"])} as '
            f'separate processes, one run per executor measured (the nodes\' `executor` '
            'parameter; `acc run --executor`; `--quick` runs the default only), '
            'one after the other. Wall time from the simulator starting to publish a '
            'frame to perception publishing its estimate and, on control ticks, the '
            'controller publishing its command (the nodes\' `publish_log`, one clock for '
            'the host), and to each arriving back at the simulator; each minus that '
            'frame\'s inference time. The controller solves a lockstep tick as soon as '
            'its estimate and odometry are in, before the simulated clock reaches it '
            '(`acc_controller.lockstep`); the recorder is a process beyond the three the '
            'target names, as in every run. The target is checked on the publication '
            'times.', '', *_dds_realtime(r.get('realtime')),
            '| executor | | median [ms] | p99 [ms] | max [ms] |', '|---|---|---|---|---|',
            *[row for i, (name, run) in enumerate(runs)
              for row in _dds_rows(run, name + (' (default)' if i == 0 else ''))], '',
            *_dds_budget(runs), *_dds_floor(r.get('floor', {}), dict(runs)), '']


def _dds_realtime(realtime: Any) -> list[str]:
    """What the section says of its real-time runs (none in results from before them)."""
    if not isinstance(realtime, dict):
        return []
    what = (f'The runs named `SCHED_FIFO {realtime.get("priority")}` start every node, '
            'the recorder included, under Linux\'s real-time policy: the simulator and the '
            'recorder at that priority, perception one and the controller two above it '
            '(`acc run --realtime-priority`)')
    if 'skipped' in realtime:
        return [f'{what}: not run in this call ({realtime["skipped"]}).', '']
    return [f'{what}.', '']


def _dds_budget(runs: list[tuple[str, dict[str, Any]]]) -> list[str]:
    """The latency budget (:func:`acc_bringup.latency.latency_budget`) of each run that
    has one: the stages' medians and p99s side by side."""
    budgets = [(name, run['budget']) for name, run in runs
               if isinstance(run.get('budget'), dict) and run['budget'].get('stages')]
    if not budgets:
        return []
    nan = float('nan')
    head = ''.join(f' {name} median [ms] | p99 |' for name, _ in budgets)
    rows = ['Latency budget: where each frame\'s time goes, between the marks the '
            'simulator and the nodes\' publication logs set (one host clock). The first '
            'seven stages make up image -> estimate publication; the last four start at the '
            'estimate\'s `publish()` call and end at the command\'s publication (control '
            'ticks only). Medians and p99s of separate stages do not add up to the total\'s.',
            '', f'| stage |{head}', '|---|' + '---|---|' * len(budgets)]
    # by name: results of different releases may hold different stages
    by_name = [{str(d.get('stage')): d for d in budget['stages']} for _, budget in budgets]
    labels = list(dict.fromkeys(name for stages in by_name for name in stages))
    for label in labels:
        cells = ''
        for stages in by_name:
            d = stages.get(label, {})
            cells += (f' {d.get("median", nan):.2f} | {d.get("p99", nan):.2f} |'
                      if d.get('count') else ' - | - |')
        rows.append(f'| {label} |{cells}')
    checks = [f'{name}: {c["median"]:+.3f} ms median' for name, b in budgets
              if (c := b.get('inference_mark_minus_reported_ms', {})).get('count')]
    if checks:
        rows += ['', 'Check: the inference stage between the marks minus perception\'s own '
                 f'inference figure for the same frame, {"; ".join(checks)}.']
    return [*rows, '']


def _dds_floor(floor: dict[str, Any], runs: dict[str, dict[str, Any]]) -> list[str]:
    """The bare-process baseline's rows, and what the graph adds above it."""
    if not floor:
        return []
    rows = ['Baseline in the same call (`acc_bringup.benchmarks.dds_floor`): the same '
            'stereo pair over the contract\'s image topics between bare rclpy processes, '
            'one converting both images and replying with an estimate, a third only '
            'reading them (as the recorder does), each in the executor named; the round '
            'trip from publishing the pair (built beforehand) to the reply: what rclpy and '
            'DDS cost on this machine around the same conversions, with none of the '
            'nodes\' other work.', '',
            '| executor | round trip [ms] median | p99 | replies lost | the graph\'s image '
            '-> estimate above inference, minus the median round trip [ms] |',
            '|---|---|---|---|---|']
    for name, f in floor.items():
        trip = f.get('round_trip_ms', {})
        if not trip.get('count'):
            rows.append(f'| {name} | failed: `{f.get("error", "no round trip")}` | | | |'
                        .replace('\n', ' '))
            continue
        est = runs.get(name, {}).get('estimate_above_inference_ms', {})
        above = f'{est["median"] - trip["median"]:.2f}' if est.get('count') else '-'
        warmup = f' (+{f["warmup_lost"]} in the warm-up)' if f.get('warmup_lost') else ''
        rows.append(f'| {name} | {trip["median"]:.2f} | {trip["p99"]:.2f} | '
                    f'{f.get("lost", 0)}{warmup} | {above} |')
    return rows


def _batch(r: dict[str, Any]) -> list[str]:
    return [f'`acc batch`: {r["cases"]} cases of {r["case_duration_s"]:g} s ({r["source"]}), '
            f'`{r["controller"]}`, {r["condition"]}, {r["workers"]} workers of '
            f'{r["threads_per_worker"]} thread: **{r["wall_s"]:.0f} s** wall, '
            f'{r["simulated_per_wall"]:.1f} simulated seconds per wall second.', '']


def targets(results: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(target, measured, verdict) of issue #16's targets that this run measured."""
    s, m = results['sections'], results['machine']
    amx = bool(m['isa'].get('amx_bf16'))
    rows: list[tuple[str, str, str]] = []
    inf = s.get('inference', {})

    def best(name: str) -> tuple[float, list[str]] | None:
        """The fastest offered path's rate (the median of its rounds) and, where the
        run had several rounds, a note of the range they spanned."""
        v = inf.get(name)
        if not isinstance(v, dict):
            return None
        # int8 is measured, not offered (its accuracy does not hold): not a candidate
        rate, path = max((x, k) for k, x in v['pairs_per_s'].items()
                         if isinstance(x, int | float) and not k.startswith(('cuda_', 'int8')))
        each = v.get('pairs_per_s_rounds', {}).get(path, [])
        return rate, ([f'median of {len(each)} rounds, {min(each):.2f}-{max(each):.2f}']
                      if len(each) > 1 else [])

    paper = best('paper')
    if paper is not None:
        goal = 8.0 if amx else None
        rows.append(('paper preset, 2 threads: >= 8 pairs/s on AMX-BF16 CPUs, reported '
                     'elsewhere',
                     f'{paper[0]:.2f} pairs/s ({"; ".join(["fastest path", *paper[1]])})',
                     ('met' if paper[0] >= 8.0 else '**missed**') if goal else 'reported'))
    for name, goal in (('compact_censored', 100.0 if amx else 64.0),
                       ('compact', 100.0 if amx else 64.0), ('long_range', 20.0)):
        got = best(name)
        if got is not None:
            rate, span = got
            measured = f'{rate:.1f} pairs/s' + ''.join(f' ({note})' for note in span)
            rows.append((f'{name}: >= {goal:g} pairs/s', measured,
                         'met' if rate >= goal else '**missed**'))
    graph = s.get('dds', {})
    for i, (name, run) in enumerate(_dds_runs(graph)):
        executor, _, scheduled = name.partition(', ')
        label = '' if i == 0 else f', {executor} executor' + (f', {scheduled}'
                                                               if scheduled else '')
        back = run.get('command_above_inference_ms', {})
        published = run.get('command_published_above_inference_ms', {})
        dds = published if published.get('count') else back
        if dds.get('count'):
            ok = dds['median'] <= 2.0 and dds['p99'] <= 5.0
            # the baseline runs on the normal scheduler: it goes with the plain runs only
            trip = ({} if scheduled else
                    graph.get('floor', {}).get(executor, {}).get('round_trip_ms', {}))
            floor = (f'; bare rclpy processes, image -> reply: {trip["median"]:.2f} ms '
                     'median round trip' if trip.get('count') else '')
            where = 'back at the simulator'
            if dds is published:
                where = 'to its publication' + (
                    f'; back at the simulator {back["median"]:.2f} / {back["p99"]:.2f} ms'
                    if back.get('count') else '')
            rows.append((f'DDS + nodes above inference: <= 2 ms median, <= 5 ms p99 '
                         f'(image -> command{label})',
                         f'{dds["median"]:.2f} / {dds["p99"]:.2f} ms ({where}{floor})',
                         'met' if ok else '**missed**'))
    mpc = s.get('mpc', {})
    tick = mpc.get('tick_safe_with_update', mpc.get('tick_safe', {}))
    if 'median_us' in tick:
        rows.append(('`safe` MPC tick (filter update + both solves): <= 100 us median, '
                     '<= 300 us p99', f'{tick["median_us"]:.1f} / {tick["p99_us"]:.1f} us',
                     'met' if tick['median_us'] <= 100 and tick['p99_us'] <= 300
                     else '**missed**'))
    return rows


WRITERS = {'mpc': ('MPC', _mpc), 'inference': ('Inference', _inference),
           'render': ('Renderer', _render), 'dataset': ('Dataset generation', _dataset),
           'training': ('Training', _training),
           'bag': ('Bag writing', _bag), 'dds': ('DDS latency', _dds),
           'batch': ('Batch', _batch)}


def section(name: str, r: dict[str, Any]) -> list[str]:
    """The Markdown lines of one section's results (a failed one says so, followed by
    what it measured where it is ``partial``)."""
    if 'error' in r:
        failed = [f'Failed: `{r["error"]}`', '']
        return failed + WRITERS[name][1](r) if r.get('partial') else failed
    return WRITERS[name][1](r)


def targets_table(results: dict[str, Any]) -> list[str]:
    """The :func:`targets` rows as a Markdown table (nothing when none was measured)."""
    rows = targets(results)
    if not rows:
        return []
    return (['| target | measured | |', '|---|---|---|']
            + [f'| {a} | {b} | {c} |' for a, b, c in rows] + [''])


def rerun_note(results: dict[str, Any]) -> str:
    """When sections of ``results`` were rerun with ``--only`` into an older run, when
    that run started; '' for a single run (the page and the README's blocks say it)."""
    if not results.get('merged_from'):
        return ''
    return f'some sections rerun with `--only`; the first run started {results["merged_from"]}'


def page(results: dict[str, Any]) -> str:
    """The whole Markdown page."""
    rerun = rerun_note(results)
    lines = ['# Benchmarks', '',
             f'Generated by `acc bench{" --quick" if results["quick"] else ""}` on '
             f'{results["started"]}' + (f' ({rerun})' if rerun else '')
             + ' (regenerate with `make bench`). '
             + ('**Quick run: smaller sections, figures not to be quoted.** '
                if results['quick'] else '')
             + 'Every figure below is from this machine:', '']
    lines += _machine(results['machine'])
    table = targets_table(results)
    if table:
        lines += ['## Targets', ''] + table
    for name in WRITERS:          # the sections' order (JSON may hold them sorted)
        r = results['sections'].get(name)
        if r is None:
            continue
        lines += [f'## {WRITERS[name][0]}', ''] + section(name, r)
        lines += [f'(section took {r["section_wall_s"]:.0f} s)', '']
    return '\n'.join(lines).rstrip() + '\n'
