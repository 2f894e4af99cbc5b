"""Measure what the batch jobs' allocator setting buys on this machine.

Training (``--presets``): times every member of a preset as ``acc bench`` does
(:func:`acc_bringup.benchmarks.training.bench_preset`). Inference (``--inference``):
times the shipped models on batches of 1 pair (the perception node's call) and of 64
(``acc evaluate``'s and ``acc calibrate``'s) with
:func:`acc_bringup.benchmarks.inference.bench_batches`. Each measurement runs in a fresh
process, alternately with glibc's allocator as it comes (the baseline) and with the
setting ``acc train``, ``acc evaluate`` and ``acc calibrate`` apply
(:func:`acc_perception.allocator.retain_freed_memory`), for ``--rounds`` rounds, the
side that goes first alternating by round, so that the machine's drift over minutes
falls on both sides. Reports per round the times (or rates) and minor page faults of
each side, their ratio, and the medians over the rounds; writes the JSON to ``--out``
and prints a summary.

    .venv/bin/python scripts/allocator_check.py --out results/bench/allocator_check_zen5.json
    .venv/bin/python scripts/allocator_check.py --presets '' \\
        --inference compact_censored_v2,long_range --rounds 3 \\
        --out results/bench/allocator_check_inference_zen5.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any, cast

from acc_bringup.benchmarks import machine
from acc_bringup.benchmarks.fresh import in_fresh_process
from acc_bringup.benchmarks.inference import bench_batches
from acc_bringup.benchmarks.training import bench_preset

RIGS = {'compact_censored_v2': 'default', 'compact_censored': 'default',
        'compact': 'default', 'long_range': 'long_range'}
"""The rig each shipped model takes its images from."""

INFERENCE_SECONDS = 10.0
"""Timing window of one side of one inference measurement [s]."""


def _sides(baseline_first: bool, fn: Any, *args: Any, **kwargs: Any
           ) -> tuple[dict[str, Any], dict[str, Any]]:
    """(baseline, kept): ``fn(*args, retain_memory=..., **kwargs)``, each side in a fresh
    process, the baseline first or second."""
    def side(retain: bool) -> dict[str, Any]:
        return cast(dict[str, Any], in_fresh_process(fn, *args, retain_memory=retain,
                                                     **kwargs))

    if baseline_first:
        base = side(False)
        return base, side(True)
    kept = side(True)
    return side(False), kept


def _inference(model: str, batches: list[int], rounds: int) -> dict[str, Any]:
    """One shipped model's inference rounds at every batch size."""
    from acc_perception.checkpoint import SHIPPED_CHECKPOINTS

    out: dict[str, Any] = {}
    for batch in batches:
        per_round = []
        for r in range(rounds):
            base, kept = _sides(r % 2 == 0, bench_batches, SHIPPED_CHECKPOINTS[model],
                                RIGS[model], batch, seconds=INFERENCE_SECONDS)
            per_round.append({
                'baseline_first': r % 2 == 0, 'path': base['path'],
                'allocator': [base['allocator'], kept['allocator']],
                'pairs_per_s': [base['pairs_per_s'], kept['pairs_per_s']],
                'minor_faults_per_batch': [base['minor_faults_per_batch'],
                                           kept['minor_faults_per_batch']],
                'peak_rss_mib': [base['peak_rss_mib'], kept['peak_rss_mib']],
                'speedup': kept['pairs_per_s'] / base['pairs_per_s']})
        speedups = [x['speedup'] for x in per_round]
        out[f'batch_{batch}'] = {'rounds': per_round,
                                 'speedup_median': statistics.median(speedups),
                                 'speedup_range': [min(speedups), max(speedups)]}
    return out


def main() -> int:
    """Run the check (see the module's doc)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--presets', default='compact,long_range',
                    help="comma-separated training presets ('' for none; the paper preset "
                         'takes hours per round)')
    ap.add_argument('--inference', default='',
                    help=f'comma-separated shipped models to time inference of '
                         f'({", ".join(RIGS)}; default none)')
    ap.add_argument('--batches', default='1,64', help='inference batch sizes')
    ap.add_argument('--rounds', type=int, default=2)
    ap.add_argument('--out', type=Path, required=True)
    args = ap.parse_args()
    if args.rounds < 1:
        ap.error('--rounds must be at least 1')
    presets = [p for p in args.presets.split(',') if p]
    models = [m for m in args.inference.split(',') if m]
    unknown = sorted(set(models) - set(RIGS))
    if unknown:
        ap.error(f'--inference: unknown model(s) {", ".join(unknown)} '
                 f'(known: {", ".join(RIGS)})')
    try:
        batches = [int(b) for b in args.batches.split(',')]
    except ValueError:
        ap.error(f'--batches: not a comma-separated list of integers: {args.batches!r}')
    if not batches or min(batches) < 1:
        ap.error('--batches: every batch size must be at least 1')
    if not presets and not models:
        ap.error('nothing to measure: --presets is empty and --inference names no model')
    result: dict[str, Any] = {'machine': machine(), 'rounds': args.rounds, 'presets': {},
                              'inference': {}}
    for preset in presets:
        rounds = []
        for r in range(args.rounds):
            # both sides time the precision training takes
            base, kept = _sides(r % 2 == 0, bench_preset, preset, only_taken=True)
            p = base['train_takes']
            members = {}
            for arch, b in base[p]['members'].items():
                k = kept[p]['members'][arch]
                members[arch] = {
                    'step_s': [b['step_s'], k['step_s']],
                    'minor_faults_per_step': [b['minor_faults_per_step'],
                                              k['minor_faults_per_step']],
                    'speedup': b['step_s'] / k['step_s']}
            rounds.append({'baseline_first': r % 2 == 0, 'precision': p,
                           'allocator': [base['allocator'], kept['allocator']],
                           'members': members,
                           'epoch_min': [base[p]['epoch_min'], kept[p]['epoch_min']],
                           'epoch_speedup': base[p]['epoch_min'] / kept[p]['epoch_min'],
                           'peak_rss_mib': [base['peak_rss_mib'], kept['peak_rss_mib']]})
        speedups = [r['epoch_speedup'] for r in rounds]
        result['presets'][preset] = {
            'rounds': rounds, 'epoch_speedup_median': statistics.median(speedups),
            'epoch_speedup_range': [min(speedups), max(speedups)],
            'member_speedup_median': {
                arch: statistics.median(r['members'][arch]['speedup'] for r in rounds)
                for arch in rounds[0]['members']}}
    for model in models:
        result['inference'][model] = _inference(model, batches, args.rounds)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    for model, per_batch in result['inference'].items():
        for batch, r in per_batch.items():
            lo, hi = r['speedup_range']
            faults = ', '.join(f'{a:.0f} -> {b:.0f}' for a, b in
                               (x['minor_faults_per_batch'] for x in r['rounds']))
            print(f'{model} {batch}: {r["speedup_median"]:.2f}x the pairs per second with '
                  f'the setting (rounds {lo:.2f}-{hi:.2f}x), faults per batch {faults}')
    for preset, r in result['presets'].items():
        lo, hi = r['epoch_speedup_range']
        print(f'{preset}: epoch {r["epoch_speedup_median"]:.2f}x as fast with the setting '
              f'(rounds {lo:.2f}-{hi:.2f}x)')
        for arch, s in r['member_speedup_median'].items():
            faults = [x['members'][arch]['minor_faults_per_step'] for x in r['rounds']]
            print(f'  {arch:24s} {s:.2f}x  faults per step '
                  + ', '.join(f'{a:.0f} -> {b:.0f}' for a, b in faults))
    return 0


if __name__ == '__main__':
    sys.exit(main())
