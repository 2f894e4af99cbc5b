"""Inference-time folding of a trained ensemble: the same function in fewer operations.

Two rewrites, exact in real arithmetic (only float rounding differs):

* **Batch norms into convolutions.** In evaluation a batch norm is a per-channel affine
  map, y = gamma (x - mu) / sqrt(var + eps) + beta, so it folds into the weights and
  bias of the convolution before it (``torch.fx.experimental.optimization.fuse``).
* **Each member's projection into its head.** The encoder ends in a projection
  z = W_p f + b_p of the pooled features f (:class:`~acc_perception.backbones.Encoder`),
  and the head's first layer sees [z_l; z_r] with nothing nonlinear in between:
  A z_l + B z_r + b_h = (A W_p) f_l + (B W_p) f_r + (A + B) b_p + b_h, where [A | B]
  is that layer's weight. One Linear(2F, 512) on [f_l; f_r] replaces the projection of
  both images and the head's first layer. The composed weights are formed in float64.

Why: in the frozen graph every member runs in a ``torch.jit.fork`` task, and
``torch.jit.freeze`` folds batch norms only outside such tasks, so each batch norm ran
as an operation of its own. And for the compact presets, whose encoders keep a 4 x 4
grid, the projections and heads hold most of the weights; with one stereo pair per call
they are read for two rows of arithmetic each, so their cost is memory traffic, which
the composed layer cuts to under half. ``acc bench`` measures the folded frozen graph
against the unfolded one in the same run (``fp32_frozen_unfolded``).

Under bf16 autocast the folded projection runs in fp32, inside the head (which stays
fp32, as :class:`~acc_perception.model.Member`'s does), where the trained member ran it in
bf16 at the end of its encoder: there the folded ensemble matches the unfolded one to
bf16's rounding, not fp32's.

The trained ensemble is not changed, and shares no module with its folded copy:
:class:`~acc_perception.inference.HeadwayEstimator` folds its own copy at load
(``InferenceOptions.fold``, on by default).
"""

from __future__ import annotations

import copy
from typing import cast

import torch
from torch import nn

from acc_perception.errors import ModelConfigError
from acc_perception.model import Ensemble, Member, Preprocess, pair_head, run_members


def fold_batch_norms(module: nn.Module) -> nn.Module:
    """A copy of ``module`` (in evaluation mode) with each batch norm folded into the
    convolution before it (``fuse`` leaves a batch norm alone where that convolution's
    output has another user, or where it keeps no running statistics; none of this
    project's encoders has either, which the tests check).

    Raises:
        ModelConfigError: if ``module`` is in training mode (its batch norms then use
            the batch's statistics, which no weight can hold), or cannot be traced.
    """
    from torch.fx.experimental.optimization import fuse

    if module.training:
        raise ModelConfigError('batch norms fold only in evaluation mode: call .eval() first')
    try:
        return fuse(module)
    except Exception as exc:  # noqa: BLE001 - torch.fx raises many kinds on untraceable code
        raise ModelConfigError(f'cannot fold the batch norms of {type(module).__name__}: '
                               f'{type(exc).__name__}: {exc} (InferenceOptions.fold=False, '
                               'the node\'s fold parameter, runs it unfolded)') from exc


def _bias(layer: nn.Linear) -> torch.Tensor:
    """The layer's bias, zeros for a layer built without one."""
    bias: torch.Tensor | None = layer.bias
    if bias is None:
        return torch.zeros(layer.out_features, dtype=layer.weight.dtype,
                           device=layer.weight.device)
    return bias.detach()


def _compose_head(member: Member) -> nn.Linear:
    """The head's first layer with the encoder's projection folded in (module doc)."""
    first = cast(nn.Linear, member.head[0])
    project = member.encoder.project
    if not isinstance(project, nn.Linear):       # an identity: the features are z
        return copy.deepcopy(first)
    dtype = first.weight.dtype
    w = first.weight.detach().double()
    half = w.shape[1] // 2
    a, b = w[:, :half], w[:, half:]
    wp = project.weight.detach().double()
    bp = _bias(project).double()
    # skip_init: the weights are set below, so no random draws (nor a CPU round trip)
    out = cast(nn.Linear, torch.nn.utils.skip_init(
        nn.Linear, 2 * project.in_features, first.out_features, device=first.weight.device,
        dtype=dtype))
    with torch.no_grad():
        out.weight.copy_(torch.cat([a @ wp, b @ wp], 1).to(dtype))
        out.bias.copy_((_bias(first).double() + (a + b) @ bp).to(dtype))
    return out


class FoldedMember(nn.Module):
    """A :class:`~acc_perception.model.Member` folded (module doc): called on both images'
    normalised batch at once, (2B, 3, H, W), the left images first."""

    target_mean_m: torch.Tensor   # buffers, registered in __init__
    target_std_m: torch.Tensor

    def __init__(self, member: Member) -> None:
        """Fold ``member`` (in evaluation mode; it is not changed)."""
        super().__init__()
        self.arch = member.arch
        self.features = fold_batch_norms(member.encoder.features)
        self.pool = copy.deepcopy(member.encoder.pool)
        # the trained head with its first layer composed (the rest copied as trained)
        self.head = nn.Sequential(_compose_head(member),
                                  *copy.deepcopy(list(member.head)[1:]))
        self.register_buffer('target_mean_m', member.target_mean_m.detach().clone())
        self.register_buffer('target_std_m', member.target_std_m.detach().clone())

    def forward(self, x: torch.Tensor, b: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Return (p_i, sigma_i^2) in (m, m^2) for ``b`` pairs stacked in ``x``."""
        f = torch.flatten(self.pool(self.features(x)), 1)
        return pair_head(self.head, f, b, self.target_mean_m, self.target_std_m)


class FoldedEnsemble(nn.Module):
    """An :class:`~acc_perception.model.Ensemble` with every member folded; called as the
    ensemble is, with the same outputs up to float rounding."""

    def __init__(self, ensemble: Ensemble) -> None:
        """Fold ``ensemble`` (in evaluation mode; it is not changed).

        Raises:
            ModelConfigError: for an ensemble in training mode, or a member that cannot
                be folded.
        """
        super().__init__()
        if ensemble.training:
            raise ModelConfigError('an ensemble folds only in evaluation mode: call '
                                   '.eval() first')
        self.archs = ensemble.archs
        self.image_size = ensemble.image_size
        self.preprocess: Preprocess = copy.deepcopy(ensemble.preprocess)
        self.members = nn.ModuleList(FoldedMember(cast(Member, m)) for m in ensemble.members)
        self.eval()

    def forward(self, left_u8: torch.Tensor, right_u8: torch.Tensor, *, fork: bool = False
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Member means and variances, each (n, B), for uint8 (B, H, W, 3) pairs
        (``fork``: :func:`~acc_perception.model.run_members`)."""
        b = left_u8.shape[0]
        x = self.preprocess(torch.cat([left_u8, right_u8], 0))
        return run_members(list(self.members), x, b, fork=fork)
