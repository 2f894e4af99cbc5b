"""Train the ensemble members (the paper's Section IV-A recipe), resumably.

Per member, as the paper: SGD with momentum 0.9, an independent random 80/20
train/validation split and an independent random initialisation (both from
``seed`` and the member index), ImageNet normalisation, the Gaussian NLL of Prop. 1,
and the weights with the best validation NLL kept. A dataset with far-lead and
no-lead frames (``acc dataset --beyond-range-fraction/--no-lead-fraction``) adds their
censored labels to the same likelihood (:func:`~acc_perception.model.headway_nll`).

Work state lives in ``<out>/work/member_<i>/``: the best and the last weights, the
optimizer's momentum buffers (safetensors) and ``state.json`` with the epoch reached
and the per-epoch log. Rerunning the same command resumes after the last finished
epoch and skips finished members; each epoch's shuffle is drawn from
(seed, member, epoch), so an interrupted run ends with the same weights as an
uninterrupted one.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from acc_msgs_py.dataset import LABEL_BEYOND_RANGE, LABEL_NO_LEAD, Dataset, load_dataset
from acc_msgs_py.version import code_version
from acc_perception.allocator import release_freed_memory
from acc_perception.backbones import PAPER_BATCH_SIZES, Preset, architectures
from acc_perception.checkpoint import save_checkpoint
from acc_perception.errors import MemberCollapsedError, TrainingError
from acc_perception.model import Ensemble, ImageSize, Member, Preprocess, headway_nll

TRAIN_PRECISIONS = ('fp32', 'bf16', 'auto')


def training_bf16(precision: str, device: torch.device) -> bool:
    """Whether the forward passes run under bf16 autocast: ``bf16``, or ``auto`` where
    the hardware has native bf16 (CUDA, or a CPU with AMX-BF16 or AVX512-BF16). The loss,
    the heads and the optimizer state stay fp32."""
    from acc_perception.inference import native_bf16

    if precision == 'bf16':
        return True
    return precision == 'auto' and native_bf16(device)


@dataclass(frozen=True)
class TrainConfig:
    """Training recipe of one preset."""

    preset: str
    image_size: ImageSize
    epochs: int
    lr: float
    batch_sizes: dict[str, int]
    momentum: float = 0.9
    val_fraction: float = 0.2
    lr_schedule: str = 'constant'        # constant | cosine
    grad_clip_norm: float = 10.0
    weight_storage: str = 'float32'
    max_steps_per_epoch: int = 0         # 0 = full epochs (tests use a few steps)
    seed: int = 0
    device: str = ''                     # '' = CUDA when present, else the CPU
    archs: tuple[str, ...] = ()          # () = every member of Preset(preset)
    precision: str = 'fp32'              # fp32 | bf16 | auto (training_bf16); the compact
    #   presets stay fp32: their step is bound by preprocessing, bf16 gained nothing
    retain_memory: bool = True           # the batch jobs' allocator choice for this
    #   preset (acc_perception.allocator, --allocator auto): kept where it was measured
    #   to pay; the paper preset's buffers outgrow it (README, "Keeping freed memory")

    def __post_init__(self) -> None:
        """Validate the recipe."""
        if self.epochs < 1 or self.lr <= 0 or not 0 < self.val_fraction < 1:
            raise TrainingError('need epochs >= 1, lr > 0, 0 < val_fraction < 1')
        if self.lr_schedule not in ('constant', 'cosine'):
            raise TrainingError(f'unknown lr_schedule {self.lr_schedule!r}')
        if self.precision not in TRAIN_PRECISIONS:
            raise TrainingError(f'precision must be one of {", ".join(TRAIN_PRECISIONS)}, got '
                                f'{self.precision!r}')
        if not self.archs:
            Preset(self.preset)

    @property
    def members(self) -> tuple[str, ...]:
        """The member architectures, in order."""
        return self.archs or architectures(Preset(self.preset))


PRESETS: dict[str, TrainConfig] = {
    # The paper: 100 epochs, lr 1e-3, its batch sizes, full 224 x 224 input.
    # bf16 where native: 3x faster on an AMX-BF16 CPU (docs/benchmarks.md: the README's
    # paper-preset training), and what an accelerator takes anyway
    # glibc's allocator as it comes: with its buffers retained the paper preset held
    # a third more memory for no faster bf16 step
    'paper': TrainConfig(preset='paper', image_size=224, epochs=100, lr=1e-3,
                         batch_sizes=dict(PAPER_BATCH_SIZES), precision='auto',
                         retain_memory=False),
    # CPU-sized: 128 x 128 input, 6 epochs, the paper's rate decayed to zero (cosine).
    'compact': TrainConfig(preset='compact', image_size=128, epochs=6, lr=1e-3,
                           batch_sizes={a: 64 for a in architectures(Preset.COMPACT)},
                           lr_schedule='cosine', weight_storage='float16'),
    # The long-range rig's 448 x 224 images at 256 x 128 (h, w = 128, 256), the compact
    # recipe, four of its members (the four best in validation NLL on the default rig,
    # which keeps the ensemble above 20 pairs/s on two cores and its training within
    # the CPU budget of docs/long_range_rig.md).
    'long_range': TrainConfig(preset='long_range', image_size=(128, 256), epochs=6, lr=1e-3,
                              batch_sizes={a: 64 for a in architectures(Preset.COMPACT)},
                              lr_schedule='cosine', weight_storage='float16',
                              archs=('resnet_compact', 'efficientnet_compact', 'vgg_compact',
                                     'mobilenet_v2_compact')),
}


@dataclass
class MemberLog:
    """Per-epoch record of one member's training."""

    arch: str
    epochs: list[dict[str, float]] = field(default_factory=list)
    best_val_nll: float = math.inf
    best_epoch: int = -1
    done: bool = False
    attempt: int = 0


def resize_dataset(ds: Dataset, size: ImageSize, *,
                   chunk: int = 512) -> tuple[torch.Tensor, torch.Tensor]:
    """Load both image stacks into memory at the model's input size (uint8)."""
    pre = Preprocess(size)
    n = len(ds)
    left = torch.empty((n, *pre.hw, 3), dtype=torch.uint8)
    right = torch.empty_like(left)
    for s in range(0, n, chunk):
        e = min(s + chunk, n)
        left[s:e] = pre.resize_u8(torch.from_numpy(np.array(ds.left[s:e])))
        right[s:e] = pre.resize_u8(torch.from_numpy(np.array(ds.right[s:e])))
    return left, right


def censoring(ds: Dataset) -> torch.Tensor:
    """Per-sample censoring distance [m]: NaN for an exact label, R for a far lead
    ("d > R"), the dataset's farthest lead distance for an empty frame."""
    kind = ds.label_kind
    out = np.full(len(ds), np.nan, np.float32)
    out[kind == LABEL_BEYOND_RANGE] = ds.range_m
    out[kind == LABEL_NO_LEAD] = ds.no_lead_threshold_m
    return torch.from_numpy(out)


def member_split(n: int, seed: int, index: int,
                 val_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """The member's own random train/validation split (indices)."""
    perm = np.random.default_rng([seed, index, 17]).permutation(n)
    n_val = max(1, int(round(n * val_fraction)))
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def validation_nll(member: Member, pre: Preprocess, left: torch.Tensor, right: torch.Tensor,
                   target: torch.Tensor, censor: torch.Tensor, idx: np.ndarray,
                   batch: int) -> float:
    """Mean NLL of ``member`` over the samples ``idx`` (uint8 images, on the CPU; labels
    on the member's device), in chunks of one training batch, without gradients.

    Until 2026-12-24 the chunks were four batches: on the CPU that took 1.4-1.9x as long
    per pair for the compact members (their activations no longer fit the caches), and
    for the paper preset's VGG16 it would have been the run's memory peak (600 images of
    224 x 224 through its first convolutions at once). The weights trained are the same;
    the logged validation NLLs move in their last digits (another order of summation)."""
    member.eval()
    total, count = 0.0, 0
    with torch.inference_mode():
        for s in range(0, len(idx), batch):
            b = torch.from_numpy(idx[s:s + batch])
            dev = target.device
            mean, var = member(pre(left[b].to(dev)), pre(right[b].to(dev)))
            bd = b.to(dev)
            total += float(headway_nll(mean, var, target[bd], censor[bd])) * len(b)
            count += len(b)
    return total / max(count, 1)


def train_step(member: Member, pre: Preprocess, opt: torch.optim.Optimizer,
               left: torch.Tensor, right: torch.Tensor, target: torch.Tensor,
               censor: torch.Tensor, *, bf16: bool, clip_norm: float) -> float:
    """One optimisation step on one batch, as training takes it: the forward pass (under
    bf16 autocast if ``bf16``), the Gaussian NLL, the backward pass, the gradient clipped
    to ``clip_norm`` and the optimizer's step. ``left``/``right`` are uint8 (B, h, w, 3)
    images at the model's size (on the CPU; moved to the member's device here), ``target``
    and ``censor`` on that device. Returns the batch's NLL. ``acc bench`` times this same
    function (:mod:`acc_bringup.benchmarks.training`).

    Raises:
        TrainingError: when the loss is not finite (before any weight is touched).
    """
    device = target.device
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
        mean, var = member(pre(left.to(device)), pre(right.to(device)))
    loss = headway_nll(mean, var, target, censor)
    if not torch.isfinite(loss):
        raise TrainingError(f'loss became {float(loss.detach())}')
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(member.parameters(), clip_norm)
    opt.step()
    return float(loss.detach())


MAX_ATTEMPTS = 3
"""Initialisations a member gets before training gives up on it (:func:`train_member`)."""


def train_member(index: int, arch: str, cfg: TrainConfig, left: torch.Tensor,
                 right: torch.Tensor, target: torch.Tensor, work: Path, *,
                 censor: torch.Tensor | None = None,
                 progress: Callable[[str], None] | None = None) -> Member:
    """Train (or resume) member ``index`` and return it with its best weights.

    ``censor`` (:func:`censoring`; None: every label exact) marks censored labels.

    A member that has collapsed, its validation NLL after the first epoch less than
    :data:`COLLAPSE_MARGIN` better than that of the best constant Gaussian for the
    training labels (:func:`constant_nll`: a network that answers every pair alike),
    is trained again from a new initialisation and shuffle, with the
    learning rate warmed up linearly over that first epoch, up to :data:`MAX_ATTEMPTS`
    times. Seen on the censored default-rig sets: the compact AlexNet (no batch norm),
    in every attempt, and once the compact VGG (``compact_censored_v2``), where the first
    steps' gradient comes mostly from the empty frames' labels, far above the initial
    prediction. The first attempt is the recipe as it always was, so
    members that train normally are unchanged; the attempts are logged in
    ``state.json`` and the manifest. Runs with ``max_steps_per_epoch`` (smoke tests)
    are not checked.

    Raises:
        MemberCollapsedError: when every attempt collapsed.
    """
    if censor is None:
        censor = torch.full_like(target, float('nan'))
    work.mkdir(parents=True, exist_ok=True)
    state_path = work / 'state.json'
    attempt = 0
    if state_path.exists():
        attempt = int(json.loads(state_path.read_text()).get('attempt', 0))
    while True:
        member = _train_attempt(index, arch, cfg, left, right, target, censor, work, attempt,
                                progress)
        if member is not None:
            return member
        if attempt + 1 >= MAX_ATTEMPTS:
            raise MemberCollapsedError(f'member {index} ({arch}) collapsed in all '
                                       f'{MAX_ATTEMPTS} initialisations')
        if progress:
            progress(f'member {index} {arch}: collapsed (attempt {attempt + 1}); '
                     'new initialisation with a warm-up')
        attempt += 1
        for name in ('best.safetensors', 'last.safetensors'):
            (work / name).unlink(missing_ok=True)
        state_path.write_text(json.dumps({'arch': arch, 'attempt': attempt, 'epochs': [],
                                          'best_val_nll': math.inf, 'best_epoch': -1,
                                          'done': False}))


COLLAPSE_MARGIN = 0.5
"""How much better than the best constant predictor a member's first-epoch validation
NLL must be not to count as collapsed (Prop. 1's scale)."""


def constant_nll(target: torch.Tensor, censor: torch.Tensor, train_idx: np.ndarray,
                 val_idx: np.ndarray) -> float:
    """Validation NLL of the best constant Gaussian N(m, s^2) for the training labels,
    censored ones included (m and s on a grid): what a member that answers every pair
    alike reaches at best."""
    tr, vi = torch.from_numpy(train_idx), torch.from_numpy(val_idx)
    exact = target[tr][torch.isnan(censor[tr])]
    lo, hi = float(exact.min()), float(exact.max())
    means = torch.linspace(lo, 4.0 * hi, 121)
    sigmas = torch.exp(torch.linspace(math.log(0.1 * (hi - lo) + 1e-3),
                                      math.log(4.0 * hi + 1e-3), 61))
    sub = tr[torch.randperm(len(tr), generator=torch.Generator().manual_seed(0))[:4000]]
    t, c = target[sub].cpu(), censor[sub].cpu()
    best, arg = math.inf, (lo, hi)
    for m in means:
        for sd in sigmas:
            val = float(headway_nll(m.expand(len(t)), (sd * sd).expand(len(t)), t, c))
            if val < best:
                best, arg = val, (float(m), float(sd))
    m, sd = arg
    n = len(vi)
    return float(headway_nll(torch.full((n,), m), torch.full((n,), sd * sd),
                             target[vi].cpu(), censor[vi].cpu()))


def _train_attempt(index: int, arch: str, cfg: TrainConfig, left: torch.Tensor,
                   right: torch.Tensor, target: torch.Tensor, censor: torch.Tensor,
                   work: Path, attempt: int,
                   progress: Callable[[str], None] | None) -> Member | None:
    """One initialisation of :func:`train_member`; None when it collapsed."""
    state_path = work / 'state.json'
    torch.manual_seed(cfg.seed * 1000 + index + 7919 * attempt)
    device = torch.device(cfg.device or ('cuda' if torch.cuda.is_available() else 'cpu'))
    member = Member(arch).to(memory_format=torch.channels_last)
    train_idx, val_idx = member_split(len(target), cfg.seed, index, cfg.val_fraction)
    # output scale from the exact labels only (a censored label's value is no headway)
    tr_idx = torch.from_numpy(train_idx)
    tr = target[tr_idx][torch.isnan(censor[tr_idx])]
    if len(tr) < 2:
        raise TrainingError(f'member {index}: fewer than two exact headway labels to train on')
    member.set_target_scale(float(tr.mean()), float(tr.std()))
    member.to(device)
    pre = Preprocess(cfg.image_size).to(device)
    # a capped epoch (a smoke run) is too short to judge: no collapse check then
    collapse_nll = (math.inf if cfg.max_steps_per_epoch
                    else constant_nll(target, censor, train_idx, val_idx))
    target, censor = target.to(device), censor.to(device)
    batch = cfg.batch_sizes.get(arch, 64)
    bf16 = training_bf16(cfg.precision, device)
    opt = torch.optim.SGD(member.parameters(), lr=cfg.lr, momentum=cfg.momentum)
    log = MemberLog(arch, attempt=attempt)
    if state_path.exists() and json.loads(state_path.read_text()).get('epochs'):
        saved = json.loads(state_path.read_text())
        if saved.get('arch') != arch:
            raise TrainingError(f'{work}: holds member {saved.get("arch")!r}, not {arch!r}')
        log = MemberLog(arch, saved['epochs'], saved['best_val_nll'], saved['best_epoch'],
                        saved['done'], int(saved.get('attempt', 0)))
        if log.epochs and log.epochs[0]['val_nll'] > collapse_nll - COLLAPSE_MARGIN:
            return None
        if log.done:
            member.load_state_dict(load_file(str(work / 'best.safetensors')))
            return member.cpu()
        last = load_file(str(work / 'last.safetensors'))
        member.load_state_dict({k[6:]: v for k, v in last.items() if k.startswith('model.')})
        for i, p in enumerate(member.parameters()):
            key = f'momentum.{i}'
            if key in last:
                opt.state[p]['momentum_buffer'] = last[key].clone().to(device)
    steps_per_epoch = math.ceil(len(train_idx) / batch)
    if cfg.max_steps_per_epoch:
        steps_per_epoch = min(steps_per_epoch, cfg.max_steps_per_epoch)
    total_steps = steps_per_epoch * cfg.epochs
    for epoch in range(len(log.epochs), cfg.epochs):
        member.train()
        order = np.random.default_rng(
            [cfg.seed, index, epoch, *([attempt] if attempt else [])]).permutation(train_idx)
        t0, loss_sum = time.perf_counter(), 0.0
        for step in range(steps_per_epoch):
            k = epoch * steps_per_epoch + step
            lr = (0.5 * cfg.lr * (1 + math.cos(math.pi * k / total_steps))
                  if cfg.lr_schedule == 'cosine' else cfg.lr)
            if attempt and epoch == 0:
                lr *= (step + 1) / steps_per_epoch        # a retry warms up
            for g in opt.param_groups:
                g['lr'] = lr
            b = torch.from_numpy(order[step * batch:(step + 1) * batch])
            bd = b.to(device)
            try:
                loss = train_step(member, pre, opt, left[b], right[b], target[bd], censor[bd],
                                  bf16=bf16, clip_norm=cfg.grad_clip_norm)
            except TrainingError as exc:
                raise TrainingError(f'member {index} ({arch}): {exc} at epoch {epoch} '
                                    f'step {step}') from None
            loss_sum += loss
            if progress and step % 20 == 0:
                progress(f'member {index} {arch} epoch {epoch + 1}/{cfg.epochs} '
                         f'step {step + 1}/{steps_per_epoch} loss {loss:.3f}')
        val_nll = validation_nll(member, pre, left, right, target, censor, val_idx, batch)
        log.epochs.append({'epoch': epoch + 1, 'train_nll': loss_sum / steps_per_epoch,
                           'val_nll': val_nll, 'seconds': time.perf_counter() - t0})
        if val_nll < log.best_val_nll:
            log.best_val_nll, log.best_epoch = val_nll, epoch + 1
            save_file({k: v.detach().cpu().contiguous() for k, v in member.state_dict().items()},
                      str(work / 'best.safetensors'))
        last = {f'model.{k}': v.detach().cpu().contiguous()
                for k, v in member.state_dict().items()}
        for i, p in enumerate(member.parameters()):
            buf = opt.state.get(p, {}).get('momentum_buffer')
            if buf is not None:
                last[f'momentum.{i}'] = buf.detach().cpu().contiguous()
        save_file(last, str(work / 'last.safetensors'))
        log.done = epoch + 1 == cfg.epochs
        state_path.write_text(json.dumps({**asdict(log)}, indent=2))
        if progress:
            progress(f'member {index} {arch} epoch {epoch + 1}: train NLL '
                     f'{log.epochs[-1]["train_nll"]:.3f} val NLL {val_nll:.3f} '
                     f'({log.epochs[-1]["seconds"]:.0f}s)')
        if epoch == 0 and val_nll > collapse_nll - COLLAPSE_MARGIN:
            return None
    member.load_state_dict(load_file(str(work / 'best.safetensors')))
    return member.cpu()


def train_ensemble(data_dir: Path | str, out: Path | str, cfg: TrainConfig, *,
                   members: tuple[str, ...] | None = None,
                   progress: Callable[[str], None] | None = None) -> Path:
    """Train every member of ``cfg.preset`` on ``data_dir`` and write the checkpoint.

    A member that collapses in every initialisation (:func:`train_member`) is left out
    of the ensemble and named in the manifest (``excluded_members``) and the progress;
    the others keep their index, so their seeds and splits are those of the full
    ensemble.

    Raises:
        TrainingError: for bad data, a mismatched resume state, or when no member
            trained.
    """
    out = Path(out)
    ds = load_dataset(data_dir)
    archs = members or cfg.members
    left, right = resize_dataset(ds, cfg.image_size)
    target = torch.from_numpy(np.ascontiguousarray(ds.headway_m)).float()
    censor = censoring(ds)
    trained: list[tuple[str, Member]] = []
    logs, excluded = [], []
    for i, arch in enumerate(archs):
        work = out / 'work' / f'member_{i}'
        try:
            member = train_member(i, arch, cfg, left, right, target, work, censor=censor,
                                  progress=progress)
        except MemberCollapsedError as exc:
            excluded.append({'index': i, 'arch': arch, 'reason': str(exc)})
            if progress:
                progress(f'{exc}: left out of the ensemble')
            continue
        finally:
            # the next member's buffers have other sizes: give this one's back first
            release_freed_memory()
        trained.append((arch, member))
        logs.append(json.loads((work / 'state.json').read_text()))
    if not trained:
        raise TrainingError('no member trained: every one collapsed')
    ensemble = Ensemble([a for a, _m in trained], cfg.image_size)
    for slot, (_arch, member) in zip(ensemble.members, trained, strict=True):
        slot.load_state_dict(member.state_dict())
    info: dict[str, Any] = {
        'preset': cfg.preset, 'seed': cfg.seed, 'code_version': code_version(),
        'train_config': asdict(cfg), 'dataset': ds.manifest, 'dataset_path': str(data_dir),
        'training_logs': logs, 'excluded_members': excluded,
    }
    save_checkpoint(ensemble.eval(), out, info=info,
                    dtype=getattr(torch, cfg.weight_storage))
    return out


def config_for(preset: str, **overrides: Any) -> TrainConfig:
    """The preset's recipe with ``overrides`` (only keys that are not None)."""
    if preset not in PRESETS:
        raise TrainingError(f'unknown preset {preset!r}; known: {", ".join(PRESETS)}')
    return replace(PRESETS[preset], **{k: v for k, v in overrides.items() if v is not None})
