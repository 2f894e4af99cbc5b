"""Check ``acc bench``'s training estimate against a real epoch on this machine.

Generates a dataset of ``--pairs`` pairs, trains one full epoch of the compact preset on
it with ``acc train`` (``--max-steps`` set to the epoch's own step count, which keeps
the epoch whole and skips the collapse check: its retrains would time the same epoch
again), reads each member's epoch time from its ``state.json``, and compares it with
:func:`acc_bringup.benchmarks.training.bench_preset`'s estimate for the same number of
pairs, timed as ``acc bench`` times it, once just before the training and once just
after (these machines change speed within minutes: the two estimates bracket the real
epoch only where the machine held its pace). Writes the comparison to ``--out`` (JSON)
and prints it.

    .venv/bin/python scripts/training_estimate_check.py \
        --out results/bench/training_estimate_check.json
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
    ap.add_argument('--pairs', type=int, default=5120)
    ap.add_argument('--out', type=Path, required=True)
    args = ap.parse_args()
    cfg = PRESETS['compact']
    n_val = max(1, int(round(args.pairs * cfg.val_fraction)))
    batches = {cfg.batch_sizes.get(a, 64) for a in cfg.members}
    if len(batches) != 1:
        raise SystemExit('the check assumes one batch size for every member')
    steps = math.ceil((args.pairs - n_val) / batches.pop())
    acc = str(Path(sys.executable).with_name('acc'))
    recipe = Recipe(args.pairs, 1, f'{args.pairs} pairs')
    estimates = {'before': bench_preset('compact', recipe=recipe)}
    with tempfile.TemporaryDirectory() as tmp:
        data, run = Path(tmp) / 'data', Path(tmp) / 'run'
        subprocess.run([acc, 'dataset', '--out', str(data), '--count', str(args.pairs),
                        '--seed', '5', '--quiet'], check=True)
        t0 = time.perf_counter()
        subprocess.run([acc, 'train', '--preset', 'compact', '--data', str(data), '--out',
                        str(run), '--epochs', '1', '--max-steps', str(steps), '--seed', '0',
                        '--quiet'], check=True)
        train_wall = time.perf_counter() - t0
        real = {}
        for i, arch in enumerate(cfg.members):
            state = json.loads((run / 'work' / f'member_{i}' / 'state.json').read_text())
            real[arch] = state['epochs'][0]['seconds']
    estimates['after'] = bench_preset('compact', recipe=recipe)
    rows = {arch: {'real_s': real[arch],
                   **{f'estimate_{k}_s': 60 * e['fp32']['members'][arch]['epoch_min']
                      for k, e in estimates.items()}}
            for arch in cfg.members}
    total_real = sum(real.values())
    totals = {k: 60 * e['fp32']['epoch_min'] for k, e in estimates.items()}
    result = {'machine': machine(), 'pairs': args.pairs, 'steps_per_member': steps,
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
