"""Model shapes, the loss, the mixture and training steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from acc_perception.backbones import EMBED_DIM, Preset, architectures, build_encoder
from acc_perception.errors import ModelConfigError
from acc_perception.model import (
    VAR_FLOOR_M2,
    Ensemble,
    Member,
    Preprocess,
    censored_nll,
    gaussian_nll,
    headway_nll,
    mixture,
)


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


def test_censored_loss_matches_hand_computation_and_gradient_sign() -> None:
    """-2 log(1 - Phi((R - p) / sigma)) by hand (math.erfc); its gradient pushes the
    mean up, past R, and for a mean already past R it shrinks sigma."""
    mean = torch.tensor([20.0, 30.0], requires_grad=True)
    var = torch.tensor([4.0, 9.0], requires_grad=True)
    loss = censored_nll(mean, var, torch.tensor(25.0))
    for k, (p, v) in enumerate(((20.0, 4.0), (30.0, 9.0))):
        survival = 0.5 * math.erfc((25.0 - p) / math.sqrt(2 * v))
        assert float(loss[k].detach()) == pytest.approx(-2 * math.log(survival), rel=1e-5)
    loss.sum().backward()
    assert mean.grad is not None and var.grad is not None
    assert torch.all(mean.grad < 0)          # descent raises the mean
    assert var.grad[1] > 0                   # p > R: descent narrows sigma
    assert var.grad[0] < 0                   # p < R: descent widens sigma
    # far past R the loss vanishes; far below it stays finite (log_ndtr)
    far = censored_nll(torch.tensor([1000.0, -1000.0]), torch.tensor([1.0, 1.0]),
                       torch.tensor(25.0))
    assert float(far[0]) == pytest.approx(0.0, abs=1e-9) and torch.isfinite(far[1])


def test_headway_nll_mixes_exact_and_censored_labels() -> None:
    """Exact labels get Prop. 1's NLL, censored ones the censored term, averaged over
    the batch; without censored labels it is gaussian_nll; an infinite target on a
    censored (no-lead) label has no effect and no NaN gradient."""
    mean = torch.tensor([10.0, 30.0, 80.0], requires_grad=True)
    var = torch.tensor([1.0, 16.0, 25.0])
    target = torch.tensor([11.0, 28.0, math.inf])
    censor = torch.tensor([math.nan, 25.0, 75.0])
    loss = headway_nll(mean, var, target, censor)
    expected = (gaussian_nll(mean[:1], var[:1], target[:1])
                + censored_nll(mean[1:2], var[1:2], torch.tensor(25.0)).sum()
                + censored_nll(mean[2:], var[2:], torch.tensor(75.0)).sum()) / 3
    assert loss.item() == pytest.approx(expected.item(), rel=1e-6)
    loss.backward()
    assert mean.grad is not None and torch.all(torch.isfinite(mean.grad))
    none = torch.full((3,), math.nan)
    assert headway_nll(mean, var, torch.tensor([11.0, 28.0, 70.0]), none).item() == \
        pytest.approx(gaussian_nll(mean, var, torch.tensor([11.0, 28.0, 70.0])).item())


def test_preprocess_takes_a_non_square_size() -> None:
    """(h, w) input sizes resize to h x w; a square int stays as before."""
    x = torch.zeros((2, 224, 448, 3), dtype=torch.uint8)
    assert Preprocess((128, 256))(x).shape == (2, 3, 128, 256)
    assert Preprocess(128)(x).shape == (2, 3, 128, 128)
