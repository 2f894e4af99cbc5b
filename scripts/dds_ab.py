"""Interleaved A/B of the DDS path: lockstep `acc run`s of an older revision against this
checkout.

    .venv/bin/python scripts/dds_ab.py --base 2a563f2 [--pairs 3]
        [--executors single_threaded,events] [--scenario step] [--realtime-priority N]
        [--out results/bench/x.json]

Two `acc bench` calls minutes apart differ by 10-60 % on these machines, more than most
changes to the nodes move the figure. This script checks ``--base`` out into a temporary
git worktree (its compiled controller core built there, as ``scripts/tick_ab.py`` does)
and then runs, per pair and executor, one lockstep ``acc run --scenario SCENARIO
--executor E`` of each tree, the tree that goes first alternating by pair. Each run's
figures are its summary's ``dds_overhead``: image -> estimate and image -> command
publication above that frame's inference (median, p99), and the medians of the latency
budget's stages. The commands in the two bags of a pair are compared bit for bit (a
change to the nodes' timing must not change what they command). With
``--realtime-priority N`` this checkout's runs take ``acc run --realtime-priority N``
(every node under SCHED_FIFO) and the base's do not: ``--base HEAD`` then compares the
two schedulers on the same code. The worktree is removed at the end.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))   # scripts/ is not a package
import tick_ab  # noqa: E402

ROOT = tick_ab.ROOT
FIGURES = ('estimate_published_above_inference_ms', 'command_published_above_inference_ms')


def _run(tree: Path, executor: str, scenario: str, out: Path,
         realtime_priority: int = 0) -> dict[str, Any]:
    """One lockstep run of ``tree``'s packages: its figures and its commands (hex)."""
    from acc_msgs_py import contract
    from acc_msgs_py.bag import read_messages

    fifo = ['--realtime-priority', str(realtime_priority)] if realtime_priority else []
    proc = subprocess.run([str(Path(sys.executable).parent / 'acc'), 'run', '--scenario',
                           scenario, '--executor', executor, *fifo, '--out', str(out)],
                          cwd=tempfile.gettempdir(), env=tick_ab._env(tree, False),
                          capture_output=True, text=True, check=False, timeout=900)
    if proc.returncode != 0:
        raise SystemExit(f'dds_ab: acc run of {tree} failed:\n{proc.stdout[-2000:]}'
                         f'{proc.stderr[-2000:]}')
    summary = json.loads((out / 'summary.json').read_text())
    dds = summary['dds_overhead']
    row: dict[str, Any] = {f: {'median': dds[f]['median'], 'p99': dds[f]['p99']}
                           for f in FIGURES}
    row['inference_median_ms'] = dds['inference_ms']['median']
    row['stages_median_ms'] = {s['short']: s['median'] for s in dds['budget']['stages']}
    row['commands'] = [f'{s} {float(m.accel.linear.x).hex()}' for _t, s, m in
                       read_messages(out / 'bag', [contract.ACCEL_CMD.name])]
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--base', required=True, help='git revision to compare against')
    ap.add_argument('--pairs', type=int, default=3)
    ap.add_argument('--executors', default='single_threaded,events')
    ap.add_argument('--scenario', default='step')
    ap.add_argument('--realtime-priority', type=int, default=0, metavar='N',
                    help='run this checkout\'s side under SCHED_FIFO at N (acc run '
                         '--realtime-priority; the base on the normal scheduler)')
    ap.add_argument('--out', type=Path, default=None, help='JSON output')
    a = ap.parse_args(argv)
    executors = [e for e in a.executors.split(',') if e]
    from acc_msgs_py.node_util import EXECUTORS
    if a.pairs < 1 or not executors or any(e not in EXECUTORS for e in executors):
        ap.error(f'--pairs must be >= 1 and --executors a comma list of {EXECUTORS}')
    base_rev = subprocess.run(['git', '-C', str(ROOT), 'rev-parse', a.base], check=True,
                              capture_output=True, text=True).stdout.strip()
    head_rev = subprocess.run(['git', '-C', str(ROOT), 'rev-parse', 'HEAD'], check=True,
                              capture_output=True, text=True).stdout.strip()
    runs: dict[str, list[dict[str, Any]]] = {e: [] for e in executors}
    with tempfile.TemporaryDirectory(prefix='dds_ab_') as tmp:
        base = Path(tmp) / 'base'
        subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', str(base),
                        base_rev], check=True, capture_output=True)
        try:
            tick_ab._run(['--worker', 'build', '0'], base, False)
            for i in range(a.pairs):
                for executor in executors:
                    order = ('base', 'this') if i % 2 == 0 else ('this', 'base')
                    trees = {'base': base, 'this': ROOT}
                    pair = {name: _run(trees[name], executor, a.scenario,
                                       Path(tmp) / f'{executor}_{i}_{name}',
                                       a.realtime_priority if name == 'this' else 0)
                            for name in order}
                    same = pair['base'].pop('commands') == pair['this'].pop('commands')
                    pair = {'first': order[0], 'commands_identical': same, **pair}
                    runs[executor].append(pair)
                    print(f'pair {i + 1} {executor} ({order[0]} first): ' + '; '.join(
                        f'{n} ' + ' '.join(f'{f.split("_")[0]} {pair[n][f]["median"]:.2f}/'
                                           f'{pair[n][f]["p99"]:.2f}' for f in FIGURES)
                        for n in ('base', 'this')) + f'; commands identical: {same}',
                        flush=True)
        finally:
            subprocess.run(['git', '-C', str(ROOT), 'worktree', 'remove', '--force',
                            str(base)], check=False, capture_output=True)
    summary: dict[str, Any] = {}
    for executor, pairs in runs.items():
        means = {n: {f: {q: statistics.fmean(p[n][f][q] for p in pairs)
                         for q in ('median', 'p99')} for f in FIGURES}
                 for n in ('base', 'this')}
        stages = {n: {s: statistics.fmean(p[n]['stages_median_ms'][s] for p in pairs)
                      for s in pairs[0][n]['stages_median_ms']} for n in ('base', 'this')}
        ratios = {f: statistics.median(p['this'][f]['median'] / p['base'][f]['median']
                                       for p in pairs) for f in FIGURES}
        summary[executor] = {'means_of_pairs_ms': means, 'stage_medians_mean_ms': stages,
                             'median_ratio_this_over_base': ratios,
                             'commands_identical': all(p['commands_identical'] for p in pairs)}
        print(f'{executor}: ' + '; '.join(
            f'{f.split("_")[0]} median base {means["base"][f]["median"]:.2f} this '
            f'{means["this"][f]["median"]:.2f} ms (pairs\' median ratio {ratios[f]:.2f}x), '
            f'p99 {means["base"][f]["p99"]:.2f} -> {means["this"][f]["p99"]:.2f}'
            for f in FIGURES))
    out = {'cpu': tick_ab._cpu(), 'base': base_rev, 'this': head_rev, 'scenario': a.scenario,
           'pairs': a.pairs, 'this_realtime_priority': a.realtime_priority,
           'summary': summary, 'runs': runs,
           'note': 'this checkout may hold uncommitted changes beyond its HEAD'}
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(out, indent=1) + '\n')
    return 0 if all(s['commands_identical'] for s in summary.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
