"""Deep-ensemble headway estimator (the paper's Section III-A), pure PyTorch.

Member i (Fig. 2a of the paper): a siamese encoder f_cnn(. | Theta_i) with shared
weights embeds the left and right images into z_l, z_r in R^1280; the MLP of Eq. (5)
maps [z_l; z_r] in R^2560 through Linear(2560, 512) -> ReLU -> Linear(512, 2) to the
raw outputs (p_i, s_i).

Output scaling: the network works in normalised units. The head's first output is
mapped to metres as p_i = mu_d + std_d * out_0, and the variance as
sigma_i^2 = 1e-6 + std_d^2 * softplus(out_1), i.e. the paper's positivity assignment
with its 1e-6 floor, applied in m^2. mu_d and std_d are the training set's headway
statistics, stored as buffers in the checkpoint. This affine rescaling changes nothing
the network can represent; it only starts training near the data instead of at 0 m.

The ensemble combines members as the Gaussian mixture of Eq. (8) (:func:`mixture`).

References:
    X. Li, H. E. Tseng, A. Girard, I. Kolmanovsky, "Autonomous Driving With Perception
    Uncertainties: Deep-Ensemble Based Adaptive Cruise Control".
    B. Lakshminarayanan, A. Pritzel, C. Blundell, "Simple and Scalable Predictive
    Uncertainty Estimation using Deep Ensembles", NeurIPS 2017.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

from acc_perception.backbones import EMBED_DIM, build_encoder
from acc_perception.errors import ModelConfigError

VAR_FLOOR_M2 = 1e-6
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


ImageSize = int | tuple[int, int]
"""A model's input size: S for S x S, or (height, width) in pixels."""


def image_hw(size: ImageSize) -> tuple[int, int]:
    """(height, width) of an input size."""
    if isinstance(size, int):
        return size, size
    return int(size[0]), int(size[1])


class Preprocess(nn.Module):
    """uint8 RGB (B, H, W, 3) -> normalised float (B, 3, h, w), channels_last.

    Resizing uses area averaging (``F.interpolate(mode='area')``) whenever the input is
    not already h x w; training pre-resizes its data with this same module, so training
    and inference see identical pixels.
    """

    mean: torch.Tensor   # buffers, registered in __init__
    std: torch.Tensor

    def __init__(self, image_size: ImageSize) -> None:
        """Set the model's input size (S, or (h, w))."""
        super().__init__()
        self.image_size = image_size
        self.hw = image_hw(image_size)
        self.register_buffer('mean', torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1) * 255.0)
        self.register_buffer('std', torch.tensor(IMAGENET_STD).view(1, 3, 1, 1) * 255.0)

    def resize_u8(self, images: torch.Tensor) -> torch.Tensor:
        """Resize uint8 (B, H, W, 3) images to (B, h, w, 3) uint8 (rounded)."""
        if images.shape[1] == self.hw[0] and images.shape[2] == self.hw[1]:
            return images
        x = images.permute(0, 3, 1, 2).float()
        x = F.interpolate(x, size=self.hw, mode='area')
        return x.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Normalise (and resize if needed) a uint8 batch."""
        x = self.resize_u8(images).permute(0, 3, 1, 2).float()
        x = (x - self.mean) / self.std
        return x.contiguous(memory_format=torch.channels_last)


class Member(nn.Module):
    """One ensemble member: siamese encoder + the paper's 2560-512-2 MLP head."""

    target_mean_m: torch.Tensor   # buffers, registered in __init__
    target_std_m: torch.Tensor

    def __init__(self, arch: str) -> None:
        """Build a randomly initialised member with encoder ``arch``."""
        super().__init__()
        self.arch = arch
        self.encoder = build_encoder(arch)
        self.head = nn.Sequential(nn.Linear(2 * EMBED_DIM, 512), nn.ReLU(inplace=True),
                                  nn.Linear(512, 2))
        self.register_buffer('target_mean_m', torch.tensor(13.0))
        self.register_buffer('target_std_m', torch.tensor(7.0))

    def set_target_scale(self, mean_m: float, std_m: float) -> None:
        """Set the headway statistics used to map outputs to metres."""
        self.target_mean_m.fill_(mean_m)
        self.target_std_m.fill_(std_m)

    def forward(self, left: torch.Tensor, right: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Return (p_i, sigma_i^2) in (m, m^2) for normalised image batches (B, 3, S, S)."""
        z = self.encoder(torch.cat([left, right], 0))       # one pass for both images
        return pair_head(self.head, z, left.shape[0], self.target_mean_m, self.target_std_m)


def pair_head(head: nn.Module, z: torch.Tensor, b: int, mean_m: torch.Tensor,
              std_m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Run ``head`` on [z_l; z_r] for the ``b`` pairs stacked in ``z`` (the left images
    first) and scale its outputs (:func:`head_gaussian`).

    The small head runs in fp32 even under bf16 autocast: the variance comes out of a
    softplus of its output, which bf16's 8-bit mantissa would visibly coarsen."""
    with torch.autocast(z.device.type, enabled=False):
        out = head(torch.cat([z[:b], z[b:]], 1).float()).float()
    return head_gaussian(out, mean_m, std_m)


def head_gaussian(out: torch.Tensor, mean_m: torch.Tensor, std_m: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """The head's raw outputs (B, 2) as (p_i, sigma_i^2) in (m, m^2): the module doc's
    scaling by the training set's headway mean ``mean_m`` and spread ``std_m`` [m]."""
    mean = mean_m + std_m * out[:, 0]
    var = VAR_FLOOR_M2 + std_m ** 2 * F.softplus(out[:, 1])
    return mean, var


def run_members(members: Sequence[nn.Module], *args: object, fork: bool = False
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Call every member on ``args`` and stack their (mean, variance) outputs, each
    (n, B). ``fork`` starts every member as a ``torch.jit.fork`` task and then waits
    for all: in a traced graph the members then run side by side (eager fork runs them
    one after another, with the same results)."""
    if fork:
        futures = [torch.jit.fork(m, *args) for m in members]
        outs = [torch.jit.wait(f) for f in futures]
    else:
        outs = [m(*args) for m in members]
    return torch.stack([o[0] for o in outs]), torch.stack([o[1] for o in outs])


class Mixture(NamedTuple):
    """Ensemble estimate: mixture mean/variance and its split (all per sample)."""

    mean_m: torch.Tensor
    var_m2: torch.Tensor
    aleatoric_m2: torch.Tensor
    epistemic_m2: torch.Tensor


def mixture(means: torch.Tensor, variances: torch.Tensor) -> Mixture:
    """Combine member Gaussians (n, B) into the moments of their equal-weight mixture.

    Eq. (8) of the paper: p = mean_i p_i, sigma^2 = mean_i (sigma_i^2 + p_i^2) - p^2.
    The variance splits exactly into an aleatoric part mean_i sigma_i^2 and an epistemic
    part var_i p_i (population variance); the sum is computed in that form, which equals
    Eq. (8) but cannot go negative through cancellation.
    """
    if means.shape != variances.shape or means.ndim != 2 or means.shape[0] < 1:
        raise ModelConfigError(f'means {tuple(means.shape)} and variances '
                               f'{tuple(variances.shape)} must both be (n, B)')
    mean = means.mean(0)
    aleatoric = variances.mean(0)
    epistemic = (means - mean).square().mean(0)
    return Mixture(mean, aleatoric + epistemic, aleatoric, epistemic)


def gaussian_nll(mean: torch.Tensor, var: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Prop. 1's loss averaged over the mini-batch: log sigma^2 + (d - p)^2 / sigma^2."""
    return (torch.log(var) + (target - mean).square() / var).mean()


def censored_nll(mean: torch.Tensor, var: torch.Tensor, threshold: torch.Tensor) -> torch.Tensor:
    """Per-sample loss of a right-censored label "d > threshold" under N(p, sigma^2):
    -2 log(1 - Phi((threshold - p) / sigma)) = -2 log Phi((p - threshold) / sigma).

    The factor 2 puts it on Prop. 1's scale (log sigma^2 + z^2 is -2 log N(d; p,
    sigma^2) up to a constant), so an in-range and a censored frame weigh as two
    observations of one likelihood. ``log_ndtr`` keeps it finite for any z.
    """
    out: torch.Tensor = -2.0 * torch.special.log_ndtr((mean - threshold) / var.sqrt())
    return out


def headway_nll(mean: torch.Tensor, var: torch.Tensor, target: torch.Tensor,
                censor_at: torch.Tensor) -> torch.Tensor:
    """The mini-batch mean of Prop. 1's NLL on exact labels and :func:`censored_nll` on
    censored ones.

    ``censor_at`` is NaN where ``target`` is an exact headway and the censoring
    distance [m] where the label only says "d > censor_at" (a far lead: R; no lead: the
    dataset's farthest lead). Without censored labels this is :func:`gaussian_nll`.
    """
    censored = ~torch.isnan(censor_at)
    exact_target = torch.where(censored, mean.detach(), target)
    exact = torch.log(var) + (exact_target - mean).square() / var
    cens = censored_nll(mean, var, torch.where(censored, censor_at, mean.detach()))
    return torch.where(censored, cens, exact).mean()


class Ensemble(nn.Module):
    """A deep ensemble of heterogeneous members sharing one preprocessing."""

    def __init__(self, archs: Sequence[str], image_size: ImageSize) -> None:
        """Build members (randomly initialised) for ``archs`` at input ``image_size``.

        Raises:
            ModelConfigError: on an empty member list or unknown architecture.
        """
        super().__init__()
        if not archs:
            raise ModelConfigError('an ensemble needs at least one member')
        self.archs = tuple(archs)
        self.image_size = image_size
        self.preprocess = Preprocess(image_size)
        self.members = nn.ModuleList(Member(a) for a in archs)

    def forward(self, left_u8: torch.Tensor, right_u8: torch.Tensor, *, fork: bool = False
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Return member means and variances, each (n, B), for uint8 (B, H, W, 3) pairs
        (``fork``: :func:`run_members`)."""
        b = left_u8.shape[0]
        x = self.preprocess(torch.cat([left_u8, right_u8], 0))
        return run_members(list(self.members), x[:b], x[b:], fork=fork)
