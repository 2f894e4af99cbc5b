"""Interleaved A/B of the `safe` control tick: an older revision against this checkout.

    .venv/bin/python scripts/tick_ab.py --base 2ad1707 [--rounds 8] [--cases 6]
        [--interpreted] [--trace 30] [--out results/bench/tick_ab.json]

The machines of this project change speed by up to 2x within minutes, so two `acc bench`
calls cannot compare two revisions. This script checks ``--base`` out into a temporary
git worktree, builds its compiled controller core there (unless ``--interpreted``), and
then alternates: base, this checkout, base, ... each round a fresh interpreter timing
``acc_bringup.benchmarks.mpc.closed_loop_ticks('safe', cases)`` of its own tree (the
same cases and seeds in both). It prints and writes the per-round medians of the tick,
the in-range fusion and the tick with its fusion, and their medians over the rounds.
With ``--trace N`` it first runs N synthetic cases through both profiles in both trees
(estimates with the same seeded error) and compares every tick's status and command and
every fused lead state, as hex floats: a change meant to keep the plans must give the
same lines. The worktree is removed at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('acc_msgs_py', 'acc_controller', 'acc_perception', 'acc_sim', 'acc_bringup')
KEYS = ('tick', 'update', 'tick_with_update')

def timed_worker(cases: int) -> None:
    """Print the medians of ``closed_loop_ticks('safe', cases)`` of the packages on the
    path (the tree this worker runs for) as one JSON line, with the core that ran."""
    from acc_bringup.benchmarks.mpc import closed_loop_ticks
    from acc_controller import NATIVE

    r = closed_loop_ticks('safe', cases)
    print(json.dumps({'core': NATIVE.reason, **{k: r[k]['median_us'] for k in KEYS}}))


def trace_worker(cases: int) -> None:
    """Print every tick's status and command and every fused lead state (hex floats) of
    ``cases`` synthetic cases x both profiles, estimates the truth plus a seeded AR(1)
    error, run through the packages on the path."""
    import math

    import numpy as np

    from acc_bringup.batch import generated_scenarios
    from acc_controller.profiles import profile_params
    from acc_controller.supervisor import Supervisor, SupervisorParams
    from acc_sim.simcore import SimCore

    rng = np.random.default_rng(3)
    scenarios, _ = generated_scenarios(cases, source='synthetic', seed=2, duration_s=30.0)
    out = []
    for sc in scenarios:
        for profile in ('safe', 'paper'):
            core = SimCore(sc, None, render=False)
            sup = Supervisor(profile_params(profile),
                             SupervisorParams(set_speed_mps=sc.set_speed_mps))
            err = 0.0
            while not core.done:
                f = core.frame()
                err = 0.9 * err + rng.normal(0.0, 0.3 * math.sqrt(1 - 0.81))
                sup.add_estimate(f.stamp_ns, max(f.headway_m + err, 0.05), 0.09)
                sup.set_speed(f.stamp_ns, f.ego.speed_mps)
                out += [' '.join(float(v).hex() for v in rep.state[1:])
                        for rep in sup.fuse_ready()]
                if f.is_control_tick:
                    r = sup.tick(f.stamp_ns)
                    out.append(f'{r.status.name} {r.accel_mps2.hex()}')
                    core.set_command(r.accel_mps2)
                core.advance()
    sys.stdout.write('\n'.join(out) + '\n')


def build_worker(_cases: int) -> None:
    """Build the compiled controller core of the tree on the path."""
    from acc_bringup.cli import main as acc

    acc(['mpc', 'native', 'build'])


WORKERS = {'build': build_worker, 'timed': timed_worker, 'trace': trace_worker}
"""One tree's part of the comparison, run by :func:`_run` as ``--worker NAME N`` in a
fresh interpreter whose path starts with that tree's packages."""


def compare(base: list[str], this: list[str]) -> dict[str, Any]:
    """Whether two traces are the same, and where they first differ (or where the
    shorter one ends)."""
    same = base == this
    first = next((i for i, (x, y) in enumerate(zip(base, this, strict=False)) if x != y),
                 min(len(base), len(this)))
    return {'lines': len(this), 'identical': same, 'first_difference': None if same else {
        'line': first, 'base': base[first:first + 1], 'this': this[first:first + 1]}}


def _trace(cases: int, base: Path, interpreted: bool) -> dict[str, Any]:
    """Every tick and fused state of ``cases`` cases x both profiles in both trees."""
    lines = {name: _run(['--worker', 'trace', str(cases)], tree, interpreted,
                        last=False).splitlines()
             for name, tree in (('base', base), ('this', ROOT))}
    return {'cases': cases, **compare(lines['base'], lines['this'])}


def _env(tree: Path, interpreted: bool) -> dict[str, str]:
    """The environment that imports the packages of ``tree`` before the venv's."""
    path = os.pathsep.join(str(tree / 'src' / p) for p in PACKAGES)
    env = {**os.environ, 'PYTHONPATH': path}
    if interpreted:
        env['ACC_CONTROLLER_NATIVE'] = '0'
    return env


def _run(args: list[str], tree: Path, interpreted: bool, *, last: bool = True) -> str:
    """Run this script with ``args`` and the packages of ``tree`` first on the path; its
    last line of output (or all of it)."""
    proc = subprocess.run([sys.executable, __file__, *args], cwd=tempfile.gettempdir(),
                          env=_env(tree, interpreted), capture_output=True, text=True,
                          check=False, timeout=1800)
    if proc.returncode != 0:
        raise SystemExit(f'tick_ab: {tree} failed:\n{proc.stderr[-2000:]}')
    return proc.stdout.strip().splitlines()[-1] if last else proc.stdout


def _cpu() -> str:
    for line in Path('/proc/cpuinfo').read_text().splitlines():
        if line.startswith('model name'):
            return line.split(':', 1)[1].strip()
    return 'unknown'


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args[:1] == ['--worker']:         # one tree's part, run by _run
        WORKERS[args[1]](int(args[2]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--base', required=True, help='git revision to compare against')
    ap.add_argument('--rounds', type=int, default=8)
    ap.add_argument('--cases', type=int, default=6)
    ap.add_argument('--interpreted', action='store_true',
                    help='both trees with ACC_CONTROLLER_NATIVE=0')
    ap.add_argument('--trace', type=int, default=0, metavar='N',
                    help='first compare every tick of N cases x both profiles, bit for bit')
    ap.add_argument('--out', type=Path, default=None, help='JSON output')
    a = ap.parse_args(args)
    if a.rounds < 1 or a.cases < 1:
        ap.error('--rounds and --cases must be >= 1')
    base_rev = subprocess.run(['git', '-C', str(ROOT), 'rev-parse', a.base], check=True,
                              capture_output=True, text=True).stdout.strip()
    head_rev = subprocess.run(['git', '-C', str(ROOT), 'rev-parse', 'HEAD'], check=True,
                              capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix='tick_ab_') as tmp:
        base = Path(tmp) / 'base'
        subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', str(base),
                        base_rev], check=True, capture_output=True)
        try:
            if not a.interpreted:
                _run(['--worker', 'build', '0'], base, False)
            trace = _trace(a.trace, base, a.interpreted) if a.trace else None
            if trace is not None:
                print(f'trace of {a.trace} cases x 2 profiles: {trace["lines"]} lines, '
                      + ('identical' if trace['identical'] else
                         f'DIFFERENT from line {trace["first_difference"]["line"]}'),
                      flush=True)
            rounds: list[dict[str, Any]] = []
            for i in range(a.rounds):
                row = {name: json.loads(_run(['--worker', 'timed', str(a.cases)], tree,
                                             a.interpreted))
                       for name, tree in (('base', base), ('this', ROOT))}
                rounds.append(row)
                print(f'round {i + 1}: ' + '; '.join(
                    f'{name} ' + ' '.join(f'{k} {row[name][k]:.1f}' for k in KEYS)
                    for name in ('base', 'this')), flush=True)
        finally:
            subprocess.run(['git', '-C', str(ROOT), 'worktree', 'remove', '--force',
                            str(base)], check=False, capture_output=True)
    medians = {name: {k: statistics.median(r[name][k] for r in rounds) for k in KEYS}
               for name in ('base', 'this')}
    out = {'cpu': _cpu(), 'base': base_rev, 'this': head_rev, 'rounds': a.rounds,
           'cases': a.cases, 'cores': {n: rounds[0][n]['core'] for n in ('base', 'this')},
           'median_of_round_medians_us': medians, 'per_round': rounds, 'trace': trace,
           'note': 'this checkout may hold uncommitted changes beyond its HEAD'}
    print(f'cores: base {out["cores"]["base"]}; this {out["cores"]["this"]}')
    for k in KEYS:
        b, t = medians['base'][k], medians['this'][k]
        print(f'{k:18s} base {b:7.1f} us  this {t:7.1f} us  ({b / t:.2f}x)')
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(out, indent=1) + '\n')
    return 0 if trace is None or trace['identical'] else 1


if __name__ == '__main__':
    sys.exit(main())
