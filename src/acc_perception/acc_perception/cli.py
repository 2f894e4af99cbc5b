"""``acc train``, ``acc evaluate`` and ``acc calibrate``: the batch jobs of the perception
package (each takes ``--allocator``, :func:`add_allocator_argument`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from acc_perception.shipped import checkpoint_help


def _threads(n: int | None) -> None:
    import torch

    if n:
        torch.set_num_threads(n)


def add_allocator_argument(p: argparse.ArgumentParser, batch: str) -> None:
    """``--allocator``, for a job that runs the ensemble on batches (``batch`` names one
    in the help: a training step, a batch of 64 pairs)."""
    p.add_argument('--allocator', choices=['auto', 'retain', 'default'], default='auto',
                   help=f'retain: glibc keeps freed tensor memory for the next {batch} '
                        f'instead of unmapping it (acc_perception.allocator; the results '
                        f'are the same bytes, the batches faster, the process larger); '
                        f'default: glibc as it comes; auto (default): the preset\'s choice '
                        f'(retain for compact and long_range, glibc as it comes for paper, '
                        f'whose buffers outgrow it)')


def apply_allocator(args: argparse.Namespace, preset: str | None) -> str:
    """Apply ``--allocator`` to this process for a job of ``preset`` (a training preset,
    or the one a checkpoint was trained with; None where its manifest does not say);
    returns the line the job logs."""
    from acc_perception.allocator import retain_freed_memory
    from acc_perception.train import PRESETS

    if args.allocator == 'auto':
        if preset not in PRESETS:
            return (f'allocator: glibc default (--allocator auto: no preset\'s choice for '
                    f'{preset!r})')
        retain = PRESETS[preset].retain_memory
        why = f' (the {preset} preset\'s choice, --allocator auto)'
    else:
        retain = args.allocator == 'retain'
        why = f' (--allocator {args.allocator})'
    return f'allocator: {retain_freed_memory() if retain else "glibc default"}{why}'


def _checkpoint_preset(checkpoint: str | None) -> str | None:
    """The preset a checkpoint's manifest names (None where it names none)."""
    from acc_perception.checkpoint import read_manifest, resolve_checkpoint

    preset = read_manifest(resolve_checkpoint(checkpoint)).get('preset')
    return preset if isinstance(preset, str) else None


def _train(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from acc_perception.train import config_for, train_ensemble

    _threads(args.threads)
    cfg = config_for(args.preset, epochs=args.epochs, lr=args.lr, seed=args.seed,
                     max_steps_per_epoch=args.max_steps, device=args.device,
                     precision=args.precision)
    allocator = apply_allocator(args, cfg.preset)
    members = tuple(args.members.split(',')) if args.members else None
    bar = tqdm(bar_format='{desc}', disable=args.quiet)
    if not args.quiet:
        tqdm.write(allocator)

    def progress(msg: str) -> None:
        bar.set_description_str(msg)
        if 'val NLL' in msg:
            tqdm.write(msg)

    out = train_ensemble(args.data, args.out, cfg, members=members, progress=progress)
    bar.close()
    print(json.dumps({'checkpoint': str(out)}))
    return 0


def register_train(sub: Any) -> None:
    """Add ``acc train``."""
    p = sub.add_parser('train', help='train the deep ensemble',
                       description='Train every member of a preset on a dataset written by '
                                   '`acc dataset`, then write a checkpoint directory. Rerun '
                                   'the same command to resume after an interruption.')
    p.add_argument('--data', type=Path, required=True, help='dataset directory')
    p.add_argument('--out', type=Path, required=True, help='checkpoint directory')
    p.add_argument('--preset', choices=['compact', 'paper', 'long_range'], default='compact',
                   help='training recipe (long_range: for the long-range rig\'s datasets)')
    p.add_argument('--epochs', type=int, help='override the preset\'s epochs')
    p.add_argument('--lr', type=float, help='override the preset\'s learning rate')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--members', help='comma-separated subset of architectures')
    p.add_argument('--max-steps', type=int, help='cap optimizer steps per epoch (smoke tests)')
    p.add_argument('--threads', type=int, help='torch CPU threads')
    p.add_argument('--device', help='torch device (default: cuda when present, else cpu)')
    p.add_argument('--precision', choices=['fp32', 'bf16', 'auto'],
                   help='forward passes in fp32, bf16 autocast, or auto: bf16 where native '
                        '(CUDA, AMX-BF16, AVX512-BF16); default: the preset\'s (paper auto, '
                        'the compact presets fp32, as the shipped models were trained)')
    add_allocator_argument(p, 'step')
    p.add_argument('--quiet', action='store_true')
    p.set_defaults(func=_train)


def _evaluate(args: argparse.Namespace) -> int:
    from acc_perception.evaluate import evaluate_cli

    _threads(args.threads)
    print(apply_allocator(args, _checkpoint_preset(args.checkpoint)), file=sys.stderr)
    return evaluate_cli(args)


def register_evaluate(sub: Any) -> None:
    """Add ``acc evaluate``."""
    p = sub.add_parser('evaluate', help='evaluate an ensemble on a dataset',
                       description='RMSE, MAE, NLL and 1/2/3-sigma coverage of the ensemble and '
                                   'each member, overall and per distance bin.')
    p.add_argument('--checkpoint', help=checkpoint_help())
    p.add_argument('--data', type=Path, required=True)
    p.add_argument('--json', type=Path, required=True, help='metrics output')
    p.add_argument('--predictions', type=Path, help='per-sample CSV output')
    p.add_argument('--plot', type=Path, help='Fig. 3-style plot output (PNG)')
    p.add_argument('--ood-data', type=Path, help='second dataset for the OOD comparison plot')
    p.add_argument('--trajectory-data', type=Path,
                   help='dataset holding a 20 s test trajectory for the plot')
    p.add_argument('--threads', type=int)
    add_allocator_argument(p, 'batch of 64 pairs')
    p.set_defaults(func=_evaluate)


def _calibrate(args: argparse.Namespace) -> int:
    from acc_perception.calibrate import calibrate_cli

    _threads(args.threads)
    print(apply_allocator(args, _checkpoint_preset(args.checkpoint)), file=sys.stderr)
    return calibrate_cli(args)


def register_calibrate(sub: Any) -> None:
    """Add ``acc calibrate``."""
    p = sub.add_parser('calibrate', help='fit the variance scale on a calibration set',
                       description='Fit one scale of the members\' variances by maximum '
                                   'likelihood on a calibration dataset (not the test set) and '
                                   'store it in the checkpoint manifest.')
    p.add_argument('--checkpoint', help=checkpoint_help())
    p.add_argument('--data', type=Path, required=True, help='calibration dataset')
    p.add_argument('--threads', type=int)
    add_allocator_argument(p, 'batch of 64 pairs')
    p.set_defaults(func=_calibrate)
