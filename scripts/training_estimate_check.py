"""Check ``acc bench``'s training estimate against a real epoch on this machine.

Generates a dataset of ``--pairs`` pairs, trains one full epoch of ``--preset`` on it
with ``acc train`` at the precision that preset's training takes here (``--max-steps``
set to the longest member's own step count for the epoch, which keeps every member's
epoch whole and skips the collapse check: its retrains would time the same epoch
again), reads each member's epoch time from its ``state.json``, and compares it with
:func:`acc_bringup.benchmarks.training.bench_preset`'s estimate for the same number of
pairs at that precision, timed as ``acc bench`` times it, once just before the training
and once just after (these machines change speed within minutes: the two estimates
bracket the real epoch only where the machine held its pace). This process takes the
allocator ``acc train`` takes for the preset (:mod:`acc_perception.allocator`) before
its estimates, so both time the same steps. Writes the comparison to ``--out`` (JSON) and
prints it.

    .venv/bin/python scripts/training_estimate_check.py \
        --out results/bench/training_estimate_check.json
    .venv/bin/python scripts/training_estimate_check.py --preset paper --pairs 1024 \
        --out results/bench/training_estimate_check_paper_avx512bf16.json

With few pairs a member whose batch does not divide its training pairs runs a short last
step, which the estimate counts as a full one (``ceil(pairs / batch)`` steps): the
estimate is then high by up to one step of that member.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from acc_bringup.benchmarks import machine
from acc_bringup.benchmarks.training import Recipe, bench_preset
from acc_perception.train import PRESETS


def main() -> int:
    """Run the check (see the module's doc)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--preset', choices=sorted(PRESETS), default='compact')
    ap.add_argument('--pairs', type=int, default=5120)
    ap.add_argument('--out', type=Path, required=True)
    args = ap.parse_args()
    cfg = PRESETS[args.preset]
    n_val = max(1, int(round(args.pairs * cfg.val_fraction)))
    member_steps = {a: math.ceil((args.pairs - n_val) / cfg.batch_sizes.get(a, 64))
                    for a in cfg.members}
    steps = max(member_steps.values())
    acc = str(Path(sys.executable).with_name('acc'))
    recipe = Recipe(args.pairs, 1, f'{args.pairs} pairs')
    # this process takes the allocator acc train takes for the preset, before both
    estimates = {'before': bench_preset(args.preset, recipe=recipe, only_taken=True)}
    precision = estimates['before']['train_takes']
    with tempfile.TemporaryDirectory() as tmp:
        data, run = Path(tmp) / 'data', Path(tmp) / 'run'
        subprocess.run([acc, 'dataset', '--out', str(data), '--count', str(args.pairs),
                        '--seed', '5', '--quiet'], check=True)
        t0 = time.perf_counter()
        subprocess.run([acc, 'train', '--preset', args.preset, '--data', str(data),
                        '--out', str(run), '--epochs', '1', '--max-steps', str(steps),
                        '--precision', precision, '--seed', '0', '--quiet'], check=True)
        train_wall = time.perf_counter() - t0
        real = {}
        for i, arch in enumerate(cfg.members):
            state = json.loads((run / 'work' / f'member_{i}' / 'state.json').read_text())
            real[arch] = state['epochs'][0]['seconds']
    estimates['after'] = bench_preset(args.preset, recipe=recipe, only_taken=True)
    rows = {arch: {'real_s': real[arch], 'steps': member_steps[arch],
                   **{f'estimate_{k}_s': 60 * e[precision]['members'][arch]['epoch_min']
                      for k, e in estimates.items()}}
            for arch in cfg.members}
    total_real = sum(real.values())
    totals = {k: 60 * e[precision]['epoch_min'] for k, e in estimates.items()}
    result = {'machine': machine(), 'preset': args.preset, 'precision': precision,
              'pairs': args.pairs, 'steps_per_member': member_steps,
              'train_command_wall_s': train_wall, 'members': rows,
              'epoch_real_s': total_real,
              **{f'epoch_estimate_{k}_s': v for k, v in totals.items()},
              **{f'estimate_{k}_over_real': v / total_real for k, v in totals.items()}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    for arch, r in rows.items():
        print(f'{arch:24s} real {r["real_s"]:6.2f} s  estimate before {r["estimate_before_s"]:6.2f}'
              f' s, after {r["estimate_after_s"]:6.2f} s')
    print(f'epoch: real {total_real:.1f} s, estimate before {totals["before"]:.1f} s '
          f'({totals["before"] / total_real:.2f}x), after {totals["after"]:.1f} s '
          f'({totals["after"] / total_real:.2f}x); acc train took {train_wall:.1f} s in all')
    return 0


if __name__ == '__main__':
    sys.exit(main())
