"""Training end to end: the paper preset runs, resume is exact, checkpoints are checked."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
import torch
from safetensors.torch import load_file

from acc_perception.checkpoint import load_checkpoint, read_manifest
from acc_perception.errors import CheckpointError, TrainingError
from acc_perception.train import config_for, member_split, train_ensemble, training_bf16


def test_paper_preset_runs_one_step(tiny_dataset: Path, tmp_path: Path) -> None:
    """The paper's six torchvision members train one step and give a loadable checkpoint
    (validated on 2 of the 48 samples: the validation pass at 224 px is most of the time)."""
    cfg = config_for('paper', epochs=1, max_steps_per_epoch=1, val_fraction=0.05,
                     batch_sizes={a: 2 for a in ('resnet50', 'googlenet', 'alexnet',
                                                 'mobilenet_v2', 'efficientnet_b0', 'vgg16')})
    out = train_ensemble(tiny_dataset, tmp_path / 'paper', cfg)
    ens, manifest = load_checkpoint(out)
    assert manifest['archs'] == ['resnet50', 'googlenet', 'alexnet', 'mobilenet_v2',
                                 'efficientnet_b0', 'vgg16']
    assert manifest['image_size'] == 224 and manifest['preset'] == 'paper'
    assert len(ens.members) == 6


def test_resume_is_exact(tiny_dataset: Path, tmp_path: Path) -> None:
    """Interrupting after epoch 1 and resuming gives the same weights as one run."""
    cfg = config_for('compact', epochs=2, max_steps_per_epoch=2)
    members = ('alexnet_compact',)
    full = train_ensemble(tiny_dataset, tmp_path / 'full', cfg, members=members)
    part = tmp_path / 'part'
    train_ensemble(tiny_dataset, part, config_for('compact', epochs=1, max_steps_per_epoch=2),
                   members=members)
    state = json.loads((part / 'work' / 'member_0' / 'state.json').read_text())
    state['done'] = False
    (part / 'work' / 'member_0' / 'state.json').write_text(json.dumps(state))
    train_ensemble(tiny_dataset, part, cfg, members=members)
    a = load_file(str(full / 'weights.safetensors'))
    b = load_file(str(part / 'weights.safetensors'))
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k])


def test_member_splits_are_independent() -> None:
    """Each member has its own 80/20 split."""
    tr0, va0 = member_split(1000, 0, 0, 0.2)
    tr1, va1 = member_split(1000, 0, 1, 0.2)
    assert len(va0) == 200 and len(tr0) == 800
    assert set(va0) != set(va1) and not set(tr0) & set(va0)


def test_checkpoint_round_trip_and_refusals(tiny_checkpoint: Path, tmp_path: Path) -> None:
    """Loading checks the hash, the manifest (an edited image_size included) and the
    architectures."""
    ens, manifest = load_checkpoint(tiny_checkpoint)
    assert manifest['dataset']['count'] == 48 and 'code_version' in manifest
    bad = tmp_path / 'bad'
    shutil.copytree(tiny_checkpoint, bad, ignore=shutil.ignore_patterns('work'))
    with (bad / 'weights.safetensors').open('r+b') as f:
        f.seek(-10, 2)
        f.write(b'xxxxxxxxxx')
    with pytest.raises(CheckpointError, match='SHA-256'):
        load_checkpoint(bad)
    swapped = tmp_path / 'swapped'
    shutil.copytree(tiny_checkpoint, swapped, ignore=shutil.ignore_patterns('work'))
    m = read_manifest(swapped)
    m['archs'] = list(reversed(m['archs']))
    (swapped / 'manifest.json').write_text(json.dumps(m))
    with pytest.raises(CheckpointError, match='do not fit'):
        load_checkpoint(swapped)
    resized = tmp_path / 'resized'
    shutil.copytree(tiny_checkpoint, resized, ignore=shutil.ignore_patterns('work'))
    m = read_manifest(resized)
    assert m['train_config']['image_size'] == m['image_size']
    for size, match in ((m['image_size'] * 2, 'trained at'), (0, 'integer in'),
                        ('128', 'integer in')):
        (resized / 'manifest.json').write_text(json.dumps({**m, 'image_size': size}))
        with pytest.raises(CheckpointError, match=match):
            load_checkpoint(resized)
    (swapped / 'manifest.json').write_text('[]')
    with pytest.raises(CheckpointError):
        load_checkpoint(swapped)
    with pytest.raises(CheckpointError, match='not a checkpoint'):
        load_checkpoint(tmp_path / 'nothing')
    assert len(ens.members) == 6


def test_censored_dataset_trains_and_scales_from_exact_labels(tmp_path: Path) -> None:
    """A dataset with far and empty frames trains (finite loss, no inf/NaN from the
    +inf no-lead headways), the censoring distances are R and 3 R, and each member's
    output scale comes from the exact labels only."""
    import numpy as np

    from acc_msgs_py.dataset import load_dataset
    from acc_perception.train import censoring
    from acc_sim.datagen import DatasetSpec, generate

    generate(tmp_path / 'd', DatasetSpec(count=40, seed=8, beyond_range_fraction=0.3,
                                         no_lead_fraction=0.2), workers=1)
    ds = load_dataset(tmp_path / 'd')
    cens = censoring(ds).numpy()
    kind = ds.label_kind
    assert np.all(np.isnan(cens[kind == 0])) and np.all(cens[kind == 1] == 25.0)
    assert np.all(cens[kind == 2] == 75.0)
    out = train_ensemble(tmp_path / 'd', tmp_path / 'ck',
                         config_for('compact', epochs=1, max_steps_per_epoch=2),
                         members=('alexnet_compact',))
    ens, manifest = load_checkpoint(out)
    log = manifest['training_logs'][0]['epochs'][0]
    assert np.isfinite(log['train_nll']) and np.isfinite(log['val_nll'])
    assert 1.0 <= float(ens.members[0].target_mean_m) <= 25.0


def test_long_range_preset_is_non_square_with_four_members(tiny_dataset: Path,
                                                           tmp_path: Path) -> None:
    """The long_range recipe trains at (h, w) = (128, 256) with its four members, and
    the manifest's [h, w] loads back."""
    out = train_ensemble(tiny_dataset, tmp_path / 'lr',
                         config_for('long_range', epochs=1, max_steps_per_epoch=1))
    ens, manifest = load_checkpoint(out)
    assert manifest['image_size'] == [128, 256] and ens.image_size == (128, 256)
    assert manifest['archs'] == ['resnet_compact', 'efficientnet_compact', 'vgg_compact',
                                 'mobilenet_v2_compact']


def test_named_checkpoints_resolve(tmp_path: Path) -> None:
    """compact and long_range name the shipped models, a path stays a path, a bare
    unknown name is an error listing the names."""
    from acc_perception.checkpoint import (
        DEFAULT_CHECKPOINT,
        SHIPPED_CHECKPOINTS,
        resolve_checkpoint,
    )

    assert resolve_checkpoint('compact') == SHIPPED_CHECKPOINTS['compact']
    assert SHIPPED_CHECKPOINTS['compact_censored_v2'] == DEFAULT_CHECKPOINT
    assert resolve_checkpoint('long_range').name == 'long_range'
    assert resolve_checkpoint(None) == resolve_checkpoint('') == DEFAULT_CHECKPOINT
    assert resolve_checkpoint(str(tmp_path)) == tmp_path
    assert resolve_checkpoint('./nowhere') == Path('./nowhere')
    assert resolve_checkpoint('compact_censored').name == 'compact_censored'
    with pytest.raises(CheckpointError,
                       match='compact_censored, compact_censored_v2, compact, long_range'):
        resolve_checkpoint('huge')


def test_constant_nll_is_the_best_constant_gaussian() -> None:
    """For exact labels uniform on [1, 25] the best constant Gaussian is their mean and
    spread: its NLL is log var + 1 (Prop. 1's scale), which a member must beat."""
    import math

    import numpy as np

    from acc_perception.train import constant_nll

    rng = np.random.default_rng(0)
    target = torch.from_numpy(rng.uniform(1, 25, 5000)).float()
    censor = torch.full_like(target, float('nan'))
    idx = np.arange(5000)
    got = constant_nll(target, censor, idx[:4000], idx[4000:])
    assert got == pytest.approx(math.log(24 ** 2 / 12) + 1, abs=0.1)   # 1,000 val samples


def test_a_collapsed_member_is_retrained(tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """train_member starts a new initialisation (attempt 1, recorded in state.json)
    when an attempt collapses, and gives up with a TrainingError after MAX_ATTEMPTS."""
    from acc_perception import train as train_mod
    from acc_perception.errors import MemberCollapsedError
    from acc_perception.model import Member

    calls: list[int] = []

    def fake(index: int, arch: str, cfg: object, left: object, right: object,
             target: object, censor: object, work: Path, attempt: int,
             progress: object) -> Member | None:
        calls.append(attempt)
        return Member(arch) if attempt == 1 else None

    monkeypatch.setattr(train_mod, '_train_attempt', fake)
    t = torch.zeros(4)
    cfg = config_for('compact')
    train_mod.train_member(0, 'alexnet_compact', cfg, t, t, t, tmp_path / 'm')
    assert calls == [0, 1]
    assert json.loads((tmp_path / 'm' / 'state.json').read_text())['attempt'] == 1
    monkeypatch.setattr(train_mod, '_train_attempt', lambda *a, **k: None)
    with pytest.raises(MemberCollapsedError, match='collapsed in all 3'):
        train_mod.train_member(0, 'alexnet_compact', cfg, t, t, t, tmp_path / 'n')


def test_a_member_that_never_trains_is_left_out(tiny_dataset: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """A member collapsing in every initialisation is named in the manifest and left
    out; the others keep their indices (seeds, splits); none left is an error."""
    from acc_perception import train as train_mod
    from acc_perception.errors import MemberCollapsedError, TrainingError

    real = train_mod.train_member

    def flaky(index: int, arch: str, *args: object, **kwargs: object) -> object:
        if arch == 'alexnet_compact':
            raise MemberCollapsedError(f'member {index} ({arch}) collapsed in all 3 '
                                       'initialisations')
        return real(index, arch, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(train_mod, 'train_member', flaky)
    cfg = config_for('compact', epochs=1, max_steps_per_epoch=1)
    out = train_ensemble(tiny_dataset, tmp_path / 'c', cfg,
                         members=('resnet_compact', 'alexnet_compact', 'vgg_compact'))
    _ens, manifest = load_checkpoint(out)
    assert manifest['archs'] == ['resnet_compact', 'vgg_compact']
    assert manifest['excluded_members'][0]['arch'] == 'alexnet_compact'
    assert (tmp_path / 'c' / 'work' / 'member_2').exists()        # vgg kept index 2
    with pytest.raises(TrainingError, match='no member trained'):
        train_ensemble(tiny_dataset, tmp_path / 'd', cfg, members=('alexnet_compact',))


def test_training_precision(tiny_dataset: Path, tmp_path: Path,
                            monkeypatch: pytest.MonkeyPatch) -> None:
    """fp32 for the compact presets (the shipped recipes), auto for the paper's; bf16
    when asked; auto takes bf16 only where it is native; the choice is recorded and a
    bf16 run trains to finite weights; an unknown precision is a named error."""
    import acc_perception.inference as inference

    cpu, cuda = torch.device('cpu'), torch.device('cuda')
    assert config_for('compact').precision == config_for('long_range').precision == 'fp32'
    assert config_for('paper').precision == 'auto'
    assert training_bf16('bf16', cpu) and not training_bf16('fp32', cuda)
    assert training_bf16('auto', cuda)
    monkeypatch.setattr(inference, 'cpu_has_bf16', lambda: False)
    assert not training_bf16('auto', cpu)
    monkeypatch.setattr(inference, 'cpu_has_bf16', lambda: True)
    assert training_bf16('auto', cpu)
    with pytest.raises(TrainingError, match='precision must be one of fp32, bf16, auto'):
        config_for('compact', precision='fp16')
    cfg = config_for('compact', epochs=1, max_steps_per_epoch=2, precision='bf16',
                     archs=('resnet_compact',))
    out = train_ensemble(tiny_dataset, tmp_path / 'bf16', cfg)
    ens, manifest = load_checkpoint(out)
    assert manifest['train_config']['precision'] == 'bf16'
    assert all(torch.isfinite(p).all() for p in ens.parameters())


def _step_setup() -> tuple[Any, Any, Any, torch.Tensor, torch.Tensor, torch.Tensor]:
    from acc_perception.model import Member, Preprocess

    torch.manual_seed(0)
    member = Member('resnet_compact')
    pre = Preprocess(32)
    opt = torch.optim.SGD(member.parameters(), lr=1e-2, momentum=0.9)
    gen = torch.Generator().manual_seed(0)
    left = torch.randint(0, 256, (4, 32, 32, 3), dtype=torch.uint8, generator=gen)
    right = torch.randint(0, 256, (4, 32, 32, 3), dtype=torch.uint8, generator=gen)
    target = torch.tensor([3.0, 8.0, 15.0, 22.0])
    return member, pre, opt, left, right, target


def test_train_step_lowers_the_batch_loss() -> None:
    """Steps on one batch fit it: its NLL falls (a step that left the weights alone, or
    stepped the wrong way, would not)."""
    from acc_perception.train import train_step

    member, pre, opt, left, right, target = _step_setup()
    censor = torch.full((4,), float('nan'))
    member.train()
    losses = [train_step(member, pre, opt, left, right, target, censor, bf16=False,
                         clip_norm=10.0) for _ in range(15)]
    assert losses[-1] < losses[0] - 1.0         # 5.13 -> 3.34 when written


def test_train_step_refuses_a_non_finite_loss_before_stepping() -> None:
    from acc_perception.train import train_step

    member, pre, opt, left, right, target = _step_setup()
    before = {k: v.clone() for k, v in member.state_dict().items()}
    target[1] = float('nan')              # an exact label that is NaN: a NaN likelihood
    with pytest.raises(TrainingError, match='loss became nan'):
        train_step(member, pre, opt, left, right, target, torch.full((4,), float('nan')),
                   bf16=False, clip_norm=10.0)
    after = member.state_dict()
    # the forward pass moved the batch norms' statistics; no weight moved
    weights = [k for k in before if 'running' not in k and 'num_batches' not in k]
    assert len(weights) > 10 and all(torch.equal(before[k], after[k]) for k in weights)


def test_a_non_finite_loss_names_member_epoch_and_step(tmp_path: Path) -> None:
    """Training stops on the first non-finite loss with where it happened."""
    from acc_perception.train import train_member

    gen = torch.Generator().manual_seed(0)
    left = torch.randint(0, 256, (8, 32, 32, 3), dtype=torch.uint8, generator=gen)
    right = torch.randint(0, 256, (8, 32, 32, 3), dtype=torch.uint8, generator=gen)
    target = torch.linspace(2.0, 20.0, 8)
    target[5] = float('inf')                  # one bad label: the scale, then the loss
    cfg = config_for('compact', image_size=32, epochs=1, max_steps_per_epoch=1,
                     batch_sizes={'alexnet_compact': 8}, archs=('alexnet_compact',))
    with pytest.raises(TrainingError, match=r'^member 3 \(alexnet_compact\): loss became '
                                            r'nan at epoch 0 step 0$'):
        train_member(3, 'alexnet_compact', cfg, left, right, target, tmp_path / 'm')
