"""Folding (acc_perception.folding): the folded ensemble computes the trained one's
function, checked against the unfolded ensemble evaluated in float64; no batch norm and no
separate projection is left; the trained ensemble is untouched; training mode is refused."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from torch import nn

from acc_perception.backbones import Preset, architectures
from acc_perception.errors import ModelConfigError
from acc_perception.folding import FoldedEnsemble, fold_batch_norms
from acc_perception.model import Ensemble, head_gaussian


def _with_batch_norm_statistics(ens: Ensemble, seed: int) -> Ensemble:
    """``ens`` in evaluation mode with every batch norm's statistics and affine terms
    drawn away from their initial 0 / 1 (which would make the folding trivial)."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in ens.modules():
            if isinstance(m, nn.BatchNorm2d):
                c = m.num_features
                m.running_mean.copy_(0.2 * torch.randn(c, generator=gen))
                m.running_var.copy_(0.5 + 1.5 * torch.rand(c, generator=gen))
                m.weight.copy_(0.5 + torch.rand(c, generator=gen))
                m.bias.copy_(0.1 * torch.randn(c, generator=gen))
    return ens.eval()


def _pairs(n: int, size: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(seed)
    return (torch.from_numpy(rng.integers(0, 256, (n, size, size, 3), dtype=np.uint8)),
            torch.from_numpy(rng.integers(0, 256, (n, size, size, 3), dtype=np.uint8)))


def _float64_reference(ens: Ensemble, left: torch.Tensor, right: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor]:
    """The trained ensemble's member means and variances computed in float64 from its
    modules (encoder, then head on [z_l; z_r]), without Member.forward's fp32 casts."""
    e = copy.deepcopy(ens).double()
    b = left.shape[0]
    x = e.preprocess(torch.cat([left, right], 0))
    outs = []
    for m in e.members:
        z = m.encoder(x)
        outs.append(head_gaussian(m.head(torch.cat([z[:b], z[b:]], 1)), m.target_mean_m,
                                  m.target_std_m))
    return torch.stack([o[0] for o in outs]), torch.stack([o[1] for o in outs])


@pytest.mark.parametrize(('preset', 'size'), [(Preset.COMPACT, 96), (Preset.PAPER, 64)])
def test_folded_ensemble_matches_the_float64_reference(preset: Preset, size: int) -> None:
    """For both presets the folded fp32 ensemble is as close to the unfolded ensemble run
    in float64 as the unfolded fp32 one is (float rounding only), with no batch norm left
    and one linear layer before each head's ReLU taking both images' pooled features."""
    torch.manual_seed(0)
    ens = _with_batch_norm_statistics(Ensemble(architectures(preset), size), seed=1)
    folded = FoldedEnsemble(ens)
    left, right = _pairs(2, size, seed=2)
    with torch.inference_mode():
        ref_m, ref_v = _float64_reference(ens, left, right)
        m32, v32 = ens(left, right)
        m, v = folded(left, right)
    assert m.dtype == torch.float32 and m.shape == (len(ens.members), 2)
    unfolded_err = float((m32.double() - ref_m).abs().max())
    folded_err = float((m.double() - ref_m).abs().max())
    assert folded_err < 1e-4 and folded_err < 20 * unfolded_err + 1e-6
    torch.testing.assert_close(v.double(), ref_v, rtol=1e-4, atol=1e-6)
    assert not any(isinstance(x, nn.BatchNorm2d) for x in folded.modules())
    for member, original in zip(folded.members, ens.members, strict=True):
        project = original.encoder.project
        width = (project.in_features if isinstance(project, nn.Linear)
                 else project(torch.zeros(1, 1280)).shape[1])
        assert member.head[0].in_features == 2 * width and member.head[0].out_features == 512


def test_identity_projection_leaves_the_head_as_trained() -> None:
    """A member whose features already are the 1280-d embedding (MobileNetV2 of the paper
    preset) keeps its head's first layer's weights exactly, in a module of its own (no
    module is shared with the trained ensemble)."""
    ens = Ensemble(['mobilenet_v2'], 64).eval()
    folded = FoldedEnsemble(ens)
    first, trained = folded.members[0].head[0], ens.members[0].head[0]
    assert first is not trained
    assert torch.equal(first.weight, trained.weight) and torch.equal(first.bias, trained.bias)
    shared = {id(m) for m in ens.modules()} & {id(m) for m in folded.modules()}
    assert not shared


def test_the_trained_ensemble_is_left_unchanged_and_training_mode_is_refused() -> None:
    """Folding works on copies; a module in training mode (batch statistics) is refused
    with a named error."""
    ens = _with_batch_norm_statistics(Ensemble(architectures(Preset.COMPACT), 64), seed=3)
    before = {k: v.clone() for k, v in ens.state_dict().items()}
    FoldedEnsemble(ens)
    assert all(torch.equal(before[k], v) for k, v in ens.state_dict().items())
    assert any(isinstance(x, nn.BatchNorm2d) for x in ens.modules())
    with pytest.raises(ModelConfigError, match='evaluation mode'):
        FoldedEnsemble(ens.train())
    with pytest.raises(ModelConfigError, match='evaluation mode'):
        fold_batch_norms(ens.members[0].encoder.features)


def test_folded_heads_stay_fp32_under_bf16_autocast() -> None:
    """Under CPU bf16 autocast the encoders run in bf16 but every layer of the folded
    head, as of the trained one, in fp32 (the features reach it as fp32 and each layer
    returns fp32), and the outputs stay within bf16's rounding of the unfolded ensemble
    under the same autocast."""
    torch.manual_seed(4)
    ens = _with_batch_norm_statistics(Ensemble(architectures(Preset.COMPACT), 64), seed=5)
    folded = FoldedEnsemble(ens)
    left, right = _pairs(2, 64, seed=6)
    seen: list[tuple[torch.dtype, torch.dtype]] = []

    def record(_m: nn.Module, args: tuple[torch.Tensor, ...], out: torch.Tensor) -> None:
        seen.append((args[0].dtype, out.dtype))

    hooks = [layer.register_forward_hook(record) for member in folded.members
             for layer in member.head]
    with torch.inference_mode(), torch.autocast('cpu', dtype=torch.bfloat16):
        m16, v16 = folded(left, right)
        m_ref, v_ref = ens(left, right)
    for h in hooks:
        h.remove()
    assert len(seen) == 3 * len(folded.members)
    assert all(dtypes == (torch.float32, torch.float32) for dtypes in seen)
    torch.testing.assert_close(m16, m_ref, rtol=0.0, atol=0.02)
    torch.testing.assert_close(v16, v_ref, rtol=0.02, atol=1e-4)
