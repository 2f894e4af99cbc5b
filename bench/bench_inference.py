"""Ensemble inference throughput: stereo pairs per second, all members, every preset.

    .venv/bin/python bench/bench_inference.py [--seconds 10] [--json out.json]

For each model (the paper preset on 224 x 224 images, the shipped compact ensemble on
the same, the shipped long-range ensemble on its rig's 448 x 224), in the same run: a
plain fp32 eager loop (each member called on the
left and on the right image separately, under ``torch.no_grad``, default memory format);
the batched eager path (both images in one batch per member, ``torch.inference_mode``,
channels_last; ``InferenceOptions(jit=False)``); and the default path the nodes use (the
same, traced and frozen with the members forked in parallel; bf16 autocast only where the
CPU has native bf16). The paper preset is randomly initialised: speed does not depend on
the weights.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from acc_perception.backbones import Preset, architectures
from acc_perception.checkpoint import SHIPPED_CHECKPOINTS, save_checkpoint
from acc_perception.inference import (
    HeadwayEstimator,
    InferenceOptions,
    cpu_description,
    cpu_has_bf16,
)
from acc_perception.model import Ensemble


def _rate(fn, seconds: float) -> float:
    fn()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - t0)


def main() -> int:
    """Benchmark every model."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=10.0)
    ap.add_argument('--json')
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    out: dict[str, object] = {'threads': torch.get_num_threads(), 'cpu_bf16': cpu_has_bf16(),
                              'cpu': cpu_description(flags=False)}
    with tempfile.TemporaryDirectory() as tmp:
        paper = save_checkpoint(Ensemble(architectures(Preset.PAPER), 224).eval(),
                                Path(tmp) / 'paper', info={'preset': 'paper'})
        models = (('paper', paper, (224, 224)),
                  ('compact', SHIPPED_CHECKPOINTS['compact'], (224, 224)),
                  ('long_range', SHIPPED_CHECKPOINTS['long_range'], (224, 448)))
        for name, ckpt, (h, w) in models:
            if not (ckpt / 'manifest.json').exists():
                print(f'{name}: no checkpoint at {ckpt}, skipped')
                continue
            left = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
            right = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
            est = HeadwayEstimator(ckpt, InferenceOptions())
            est.warm_up(h, w)
            batched = HeadwayEstimator(ckpt, InferenceOptions(jit=False))
            ens = est.ensemble

            def eager() -> None:
                with torch.no_grad():
                    for img in (left, right):
                        x = ens.preprocess(torch.from_numpy(img[None].copy())).contiguous()
                        for m in ens.members:
                            m.encoder(x)
                    # the heads run on both embeddings; negligible next to the encoders
            rates = {'fp32_eager_pairs_per_s': _rate(eager, args.seconds),
                     'batched_eager_pairs_per_s': _rate(
                         lambda: batched.estimate(left, right), args.seconds),
                     'optimised_pairs_per_s': _rate(lambda: est.estimate(left, right),
                                                    args.seconds)}
            rates['speedup'] = rates['optimised_pairs_per_s'] / rates['fp32_eager_pairs_per_s']
            if cpu_has_bf16():
                # bf16 autocast (eager): the path a CPU with AMX / AVX512-BF16 can take
                bf16 = HeadwayEstimator(ckpt, InferenceOptions(bf16=True, jit=False))
                rates['bf16_eager_pairs_per_s'] = _rate(lambda: bf16.estimate(left, right),
                                                        args.seconds)
                ref, got = est.estimate(left, right), bf16.estimate(left, right)
                rates['bf16_mean_rel_diff'] = abs(got.mean_m - ref.mean_m) / abs(ref.mean_m)
                rates['bf16_sigma_rel_diff'] = (abs(got.var_m2 ** 0.5 - ref.var_m2 ** 0.5)
                                                / ref.var_m2 ** 0.5)
            out[name] = rates
            print(f'{name:10s} eager {rates["fp32_eager_pairs_per_s"]:7.2f} pairs/s  '
                  f'batched {rates["batched_eager_pairs_per_s"]:7.2f} pairs/s  '
                  f'optimised {rates["optimised_pairs_per_s"]:7.2f} pairs/s  '
                  f'({rates["speedup"]:.2f}x)'
                  + (f'  bf16 {rates["bf16_eager_pairs_per_s"]:7.2f} pairs/s'
                     if 'bf16_eager_pairs_per_s' in rates else ''))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
