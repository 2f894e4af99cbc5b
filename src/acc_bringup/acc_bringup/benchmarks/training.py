"""``acc bench`` training entries: how long an epoch of each preset takes on this machine.

Training a preset from scratch is the longest job this project has (the paper preset's
100 epochs are an accelerator job), so a user needs its time per epoch on their own
hardware before starting one. Each member of a preset is timed on the function training
itself runs (:func:`acc_perception.train.train_step`: forward, Gaussian NLL, backward,
gradient clipping, SGD), at the preset's batch size and input size, on random images and
labels (a step's cost does not depend on the pixels), after one warm-up step at the
same batch; then its validation pass (:func:`acc_perception.train.validation_nll`, in
fp32 as training runs it, after a warm-up call of the same size) on one chunk, a batch
of samples, as training takes them. The warm-ups are full size because the first call
at a shape creates oneDNN's kernels for it and faults the step's buffers in, which a
training run pays once and a single timed step (the paper preset's) would otherwise
carry.

Each preset runs in a fresh process (spawned, with this process's torch thread count),
which reports its peak resident memory (``peak_rss_mib``: the steps' and the model's);
a training run also holds the whole dataset at the model's size
(``dataset_in_memory_mib``), so it needs at least their sum (``training_memory_mib``).
A paper member's figure is a single step (its steps are long on a 2-core CPU), after the
warm-up step at its full batch. The precision is the one ``acc train`` takes here
(:func:`acc_perception.train.training_bf16`); where the hardware has native bf16 (CUDA,
AMX-BF16 or AVX512-BF16) both precisions are timed, fp32 being the baseline of the same
run; elsewhere bf16 would be emulated, which says nothing about speed, and only fp32 is
timed.

The epoch estimate per member is ``ceil(n_train / batch)`` timed steps plus ``n_val``
samples of the timed validation, for the number of pairs in :data:`DATASETS` (the
recipe each preset's model was, or for the paper would be, trained with) and that
member's 80/20 split; the preset's epoch is the members' sum (they train one after the
other), and the recipe's training the epochs of :data:`DATASETS` times it. Not counted:
loading and resizing the dataset (once per run) and writing the per-epoch checkpoints.
``--quick`` times the compact preset only, at a batch of :data:`QUICK_BATCH`, and
scales its step per sample to the real batch (``scaled_from_batch``); its figures are
not the ones to quote.

Each preset's process first takes the allocator ``acc train`` takes for that preset
(``TrainConfig.retain_memory``: :func:`acc_perception.allocator.retain_freed_memory` for
the compact presets, glibc as it comes for the paper preset), so the estimate is of the
steps ``acc train`` runs; the compact preset is timed once more in a process left with glibc's
allocator as it comes (:data:`BASELINE`, the precision training takes), the baseline of
the same run for that setting (``allocator_speedup``; not with ``--quick``). Each timed
step's minor page faults are recorded (``minor_faults_per_step``): what the setting removes.
"""

from __future__ import annotations

import math
import resource
import statistics
import time
from dataclasses import dataclass
from typing import Any

PRESETS = ('compact', 'long_range', 'paper')
"""The presets timed by a full run, in the order they run."""

QUICK_BATCH = 8
"""The batch ``--quick`` times (instead of the preset's)."""


@dataclass(frozen=True)
class Recipe:
    """What an epoch estimate is for: the dataset's pairs and the run's epochs."""

    pairs: int
    epochs: int
    what: str


DATASETS = {
    'compact': Recipe(41_412, 10, 'compact_censored_v2, the shipped default '
                                  '(scripts/make_censored_model.sh, VARIANT=v2)'),
    'long_range': Recipe(16_000, 6, 'long_range (scripts/make_long_range_model.sh)'),
    'paper': Recipe(20_706, 100, "the paper's dataset and 100 epochs (README)"),
}
"""Per preset, the recipe whose training time the epoch estimate gives."""

BASELINE = 'compact_glibc_allocator'
"""The key of the compact preset timed with glibc's allocator as it comes."""

MIN_SECONDS = 6.0
"""A full run times each member's steps for at least this long (at least one step)."""

MAX_STEPS = 40
"""... and at most this many steps."""


def _time_member(arch: str, preset: str, batch: int, bf16: bool, device: Any,
                 min_seconds: float) -> dict[str, Any]:
    """One member's timed steps and validation pass (random weights, images, labels)."""
    import numpy as np
    import torch

    from acc_perception.model import Member, Preprocess
    from acc_perception.train import PRESETS as RECIPES
    from acc_perception.train import train_step, validation_nll

    cfg = RECIPES[preset]
    torch.manual_seed(0)
    member = Member(arch).to(memory_format=torch.channels_last).to(device)
    pre = Preprocess(cfg.image_size).to(device)
    opt = torch.optim.SGD(member.parameters(), lr=cfg.lr, momentum=cfg.momentum)
    gen = torch.Generator().manual_seed(1)
    n = batch
    h, w = pre.hw
    left = torch.randint(0, 256, (n, h, w, 3), dtype=torch.uint8, generator=gen)
    right = torch.randint(0, 256, (n, h, w, 3), dtype=torch.uint8, generator=gen)
    target = (1.0 + 24.0 * torch.rand(n, generator=gen)).to(device)
    censor = torch.full((n,), float('nan'), device=device)

    def step(size: int) -> float:
        member.train()
        t0 = time.perf_counter()
        train_step(member, pre, opt, left[:size], right[:size], target[:size], censor[:size],
                   bf16=bf16, clip_norm=cfg.grad_clip_norm)
        if device.type == 'cuda':
            torch.cuda.synchronize()
        return time.perf_counter() - t0

    step(batch)                 # warm-up at the timed shape: its kernels, its buffers
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    steps = [step(batch)]
    while sum(steps) < min_seconds and len(steps) < MAX_STEPS:
        steps.append(step(batch))
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults
    # as training validates: in fp32 whatever the steps' precision; a warm-up call first
    # (the first pass in eval mode sets up its own kernels)
    validation_nll(member, pre, left, right, target, censor, np.arange(batch), batch)
    t0 = time.perf_counter()
    validation_nll(member, pre, left, right, target, censor, np.arange(batch), batch)
    val_s = time.perf_counter() - t0
    step_s = statistics.median(steps)
    return {'batch': batch, 'steps_timed': len(steps), 'step_s': step_s,
            'samples_per_s': batch / step_s, 'val_ms_per_sample': 1e3 * val_s / batch,
            'minor_faults_per_step': faults / len(steps)}


def bench_preset(preset: str, *, quick: bool = False, recipe: Recipe | None = None,
                 only_taken: bool = False, retain_memory: bool | None = None
                 ) -> dict[str, Any]:
    """Every member of ``preset`` at each precision timed here (``only_taken``: only the
    precision training takes here), and the epoch estimate for ``recipe`` (default: the
    preset's in :data:`DATASETS`), in this process (:func:`run` calls it in a fresh
    one). ``retain_memory``: True gives this process the batch jobs' allocator setting
    first, which cannot be undone (for a fresh process, or a script's own); None does
    what ``acc train`` does for this preset (its ``retain_memory``); False keeps the
    allocator the process has (``allocator`` says which)."""
    import torch

    from acc_perception.allocator import release_freed_memory, retain_if
    from acc_perception.inference import native_bf16
    from acc_perception.model import image_hw
    from acc_perception.train import PRESETS as RECIPES
    from acc_perception.train import training_bf16

    cfg = RECIPES[preset]
    if retain_memory is None:
        retain_memory = cfg.retain_memory
    allocator = retain_if(retain_memory)
    device = torch.device(cfg.device or ('cuda' if torch.cuda.is_available() else 'cpu'))
    takes_bf16 = training_bf16(cfg.precision, device)
    precisions: tuple[str, ...] = ('fp32', 'bf16') if native_bf16(device) else ('fp32',)
    if only_taken:
        precisions = ('bf16',) if takes_bf16 else ('fp32',)
    recipe = recipe or DATASETS[preset]
    n_val = max(1, int(round(recipe.pairs * cfg.val_fraction)))
    n_train = recipe.pairs - n_val
    out: dict[str, Any] = {
        'device': str(device), 'image_hw': list(image_hw(cfg.image_size)),
        'recipe': {'pairs': recipe.pairs, 'epochs': recipe.epochs, 'what': recipe.what,
                   'train_pairs_per_member': n_train, 'val_pairs_per_member': n_val},
        'train_takes': 'bf16' if takes_bf16 else 'fp32', 'allocator': allocator,
        'bf16_status': ('timed: native here' if 'bf16' in precisions
                        else 'not timed: training takes fp32 here' if only_taken
                        else 'not timed: no native bf16 here (training takes fp32)')}
    for precision in precisions:
        members: dict[str, Any] = {}
        for arch in cfg.members:
            batch = cfg.batch_sizes.get(arch, 64)
            timed = _time_member(arch, preset, min(batch, QUICK_BATCH) if quick else batch,
                                 precision == 'bf16', device, 0.0 if quick else MIN_SECONDS)
            release_freed_memory()      # as acc train does between two members
            if timed['batch'] != batch:
                # a quick run's smaller batch, scaled per sample to the preset's
                timed['scaled_from_batch'] = timed['batch']
                timed['step_s'] *= batch / timed['batch']
                timed['batch'] = batch
            steps = math.ceil(n_train / batch)
            timed['epoch_min'] = (steps * timed['step_s']
                                  + n_val * timed['val_ms_per_sample'] / 1e3) / 60
            members[arch] = timed
        epoch = sum(m['epoch_min'] for m in members.values())
        out[precision] = {'members': members, 'epoch_min': epoch,
                          'training_h': epoch * recipe.epochs / 60}
    if 'bf16' in out and 'fp32' in out:
        out['bf16_speedup'] = out['fp32']['epoch_min'] / out['bf16']['epoch_min']
    out['peak_rss_mib'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    # training also holds every pair at the model's size (uint8, both images), which
    # this process does not: what a run needs is at least the sum
    h, w = image_hw(cfg.image_size)
    out['dataset_in_memory_mib'] = recipe.pairs * 2 * h * w * 3 / 2**20
    out['training_memory_mib'] = out['peak_rss_mib'] + out['dataset_in_memory_mib']
    return out


def run(quick: bool = False) -> dict[str, Any]:
    """Every preset of :data:`PRESETS`, each in a fresh process with the allocator
    ``acc train`` takes for it (``quick``: compact only, the others recorded as skipped), then
    the compact preset's baseline with glibc's allocator as it comes (:data:`BASELINE`;
    not with ``quick``, whose small batches allocate small blocks).

    A preset whose process dies (the paper preset's training needs most of 24 GiB) is
    recorded as failed and the others still run; the section then carries ``error``
    (the command exits non-zero) and ``partial`` (the page shows what was measured)."""
    import torch

    from acc_bringup.benchmarks.fresh import in_fresh_process
    from acc_bringup.errors import BenchError

    out: dict[str, Any] = {'threads': torch.get_num_threads()}
    failed = []
    for preset in PRESETS:
        if quick and preset != 'compact':
            out[preset] = 'skipped with --quick'
            continue
        try:
            # the allocator acc train takes for the preset
            out[preset] = in_fresh_process(bench_preset, preset, quick=quick)
        except BenchError as exc:
            out[preset] = f'failed: {exc}'
            failed.append(f'{preset}: {exc}')
    if quick:
        # at the quick batch the blocks are small: the comparison would say nothing
        out[BASELINE] = 'skipped with --quick'
        return _failed(out, failed)
    try:
        base = in_fresh_process(bench_preset, 'compact', only_taken=True,
                                retain_memory=False)
        out[BASELINE] = base
        compact = out['compact']
        if isinstance(compact, dict):
            taken = base['train_takes']
            out['allocator_speedup'] = base[taken]['epoch_min'] / compact[taken]['epoch_min']
    except BenchError as exc:
        out[BASELINE] = f'failed: {exc}'
        failed.append(f'{BASELINE}: {exc}')
    return _failed(out, failed)


def _failed(out: dict[str, Any], failed: list[str]) -> dict[str, Any]:
    """``out`` with ``error`` and ``partial`` where a preset's process died."""
    if failed:
        out.update(error='; '.join(failed), partial=True)
    return out
