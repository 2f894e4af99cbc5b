"""Model shapes, the loss, the mixture and training steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from acc_perception.backbones import EMBED_DIM, Preset, architectures, build_encoder
from acc_perception.errors import ModelConfigError
from acc_perception.model import VAR_FLOOR_M2, Ensemble, Member, gaussian_nll, mixture


@pytest.mark.parametrize('arch', architectures(Preset.COMPACT))
def test_compact_member_shapes_and_floor(arch: str) -> None:
    """Each compact member embeds to 1280 and outputs (B,) means and variances > floor."""
    torch.manual_seed(0)
    enc = build_encoder(arch)
    x = torch.randn(3, 3, 128, 128)
    assert enc(x).shape == (3, EMBED_DIM)
    member = Member(arch).eval()
    with torch.no_grad():
        mean, var = member(x, x)
    assert mean.shape == var.shape == (3,)
    assert torch.all(var >= VAR_FLOOR_M2)


def test_variance_floor_is_exact() -> None:
    """A hugely negative raw output gives exactly the 1e-6 floor."""
    member = Member('alexnet_compact').eval()
    with torch.no_grad():
        member.head[2].weight.zero_()
        member.head[2].bias.copy_(torch.tensor([0.0, -1e4]))
        _mean, var = member(torch.zeros(1, 3, 128, 128), torch.zeros(1, 3, 128, 128))
    assert float(var[0]) == pytest.approx(VAR_FLOOR_M2, rel=1e-6)


def test_head_is_the_papers_mlp() -> None:
    """2560 -> 512 -> ReLU -> 2."""
    head = Member('alexnet_compact').head
    assert (head[0].in_features, head[0].out_features) == (2560, 512)
    assert isinstance(head[1], torch.nn.ReLU)
    assert (head[2].in_features, head[2].out_features) == (512, 2)


def test_loss_matches_hand_computation() -> None:
    """mean(log s^2 + (d - p)^2 / s^2) for two samples."""
    loss = gaussian_nll(torch.tensor([10.0, 4.0]), torch.tensor([4.0, 0.5]),
                        torch.tensor([12.0, 4.5]))
    expect = ((math.log(4.0) + 4.0 / 4.0) + (math.log(0.5) + 0.25 / 0.5)) / 2
    assert float(loss) == pytest.approx(expect)


def test_mixture_matches_eq8_and_monte_carlo() -> None:
    """Mixture moments equal Eq. (8) and a Monte-Carlo estimate; the split adds up."""
    means = torch.tensor([[10.0], [12.0], [9.0]], dtype=torch.float64)
    variances = torch.tensor([[0.5], [1.0], [2.0]], dtype=torch.float64)
    mix = mixture(means, variances)
    eq8 = float((variances + means ** 2).mean() - means.mean() ** 2)
    assert float(mix.var_m2[0]) == pytest.approx(eq8)
    assert float(mix.aleatoric_m2[0] + mix.epistemic_m2[0]) == pytest.approx(eq8)
    rng = np.random.default_rng(0)
    k = rng.integers(0, 3, 400_000)
    samples = rng.normal(means.numpy()[k, 0], np.sqrt(variances.numpy()[k, 0]))
    assert float(mix.mean_m[0]) == pytest.approx(samples.mean(), abs=0.01)
    assert float(mix.var_m2[0]) == pytest.approx(samples.var(), rel=0.01)


def test_mixture_shape_errors() -> None:
    """Mismatched shapes are refused by name."""
    with pytest.raises(ModelConfigError):
        mixture(torch.zeros(2, 3), torch.zeros(3, 3))


def test_one_training_step_lowers_the_loss() -> None:
    """An SGD step on a fixed batch reduces the NLL on that batch."""
    torch.manual_seed(1)
    member = Member('resnet_compact')
    left, right = torch.randn(8, 3, 128, 128), torch.randn(8, 3, 128, 128)
    target = torch.linspace(2, 20, 8)
    opt = torch.optim.SGD(member.parameters(), lr=1e-3, momentum=0.9)
    member.train()
    with torch.no_grad():
        before = float(gaussian_nll(*member(left, right), target))
    for _ in range(3):
        opt.zero_grad()
        gaussian_nll(*member(left, right), target).backward()
        opt.step()
    with torch.no_grad():
        assert float(gaussian_nll(*member(left, right), target)) < before


def test_ensemble_forward_takes_uint8_of_any_size() -> None:
    """uint8 pairs of another size are resized to the model input."""
    ens = Ensemble(('alexnet_compact', 'vgg_compact'), 128).eval()
    img = torch.randint(0, 255, (2, 200, 300, 3), dtype=torch.uint8)
    with torch.no_grad():
        means, variances = ens(img, img)
    assert means.shape == variances.shape == (2, 2)


def test_unknown_architecture() -> None:
    """Unknown names raise ModelConfigError listing the known ones."""
    with pytest.raises(ModelConfigError, match='resnet50'):
        build_encoder('lenet')
