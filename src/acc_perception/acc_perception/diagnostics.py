"""Perception's output messages, shared by the node, replay and the in-process engine."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from acc_msgs_py import contract, convert
from acc_msgs_py.node_util import diagnostic_status
from acc_perception.inference import PairEstimate


def epistemic_share(est: PairEstimate) -> float:
    """Fraction of the mixture variance that is epistemic (member disagreement)."""
    return est.epistemic_m2 / est.var_m2 if est.var_m2 > 0 else 0.0


def estimate_messages(stamp_ns: int, est: PairEstimate, names: Sequence[str]) -> tuple[Any, Any]:
    """The ``/perception/headway`` and ``/perception/headway/members`` messages."""
    return (convert.headway_to_msg(convert.HeadwayEstimate(stamp_ns, est.mean_m, est.var_m2)),
            convert.members_to_msg(convert.MemberEstimates(stamp_ns, est.member_means_m,
                                                           est.member_vars_m2), names=names))


def outside_trained_range(mean_m: float, trained_range_m: tuple[float, float] | None) -> bool:
    """True when an estimate's mean lies outside the range the model was trained on."""
    if trained_range_m is None:
        return False
    lo, hi = trained_range_m
    return not lo <= mean_m <= hi


def pair_diagnostics(stamp_ns: int, est: PairEstimate, *, processed: int, skipped: int,
                     unpaired: int, rejected: int, mean_epistemic_share: float,
                     trained_range_m: tuple[float, float] | None = None,
                     outside_range: int = 0, stale: int = 0) -> Any:
    """The DiagnosticArray reporting one processed pair.

    The status is WARN when the estimate's mean lies outside ``trained_range_m``: there
    the ensemble's variance is not evidence of anything (it stays small while the mean
    saturates near the range's end), so a consumer should not read a small sigma as
    confidence. ``outside_range`` counts such pairs so far.
    """
    msg = contract.DIAGNOSTICS.python_type()()
    convert.set_stamp(msg.header, stamp_ns)
    values: dict[str, Any] = {
        'inference_latency_s': est.latency_s, 'processed_pairs': processed,
        'skipped_pairs': skipped, 'unpaired_frames': unpaired, 'stale_frames': stale,
        'rejected_inputs': rejected,
        'epistemic_share': epistemic_share(est), 'mean_epistemic_share': mean_epistemic_share,
        'mean_m': est.mean_m, 'var_m2': est.var_m2, 'outside_trained_range_pairs': outside_range}
    level, message = 0, 'ok'
    if trained_range_m is not None:
        lo, hi = trained_range_m
        values.update(trained_min_m=lo, trained_max_m=hi)
        if outside_trained_range(est.mean_m, trained_range_m):
            level = 1
            message = (f'estimate {est.mean_m:.1f} m outside the trained {lo:g}-{hi:g} m '
                       'range: its variance is not calibrated there')
    msg.status = [diagnostic_status(contract.DIAG_PERCEPTION, level, message, values)]
    return msg


class PairStats:
    """The running counts behind perception's diagnostics, shared by the node and the
    in-process engine: pairs processed, their mean epistemic share, and how many
    estimates fell outside ``trained_range_m``."""

    def __init__(self, trained_range_m: tuple[float, float] | None) -> None:
        """Start counting for a model trained on ``trained_range_m`` (None: unknown)."""
        self.trained_range_m = trained_range_m
        self.processed = 0
        self.outside_range = 0
        self._share_sum = 0.0

    def add(self, est: PairEstimate) -> None:
        """Count one processed pair."""
        self.processed += 1
        self._share_sum += epistemic_share(est)
        self.outside_range += outside_trained_range(est.mean_m, self.trained_range_m)

    def diagnostics(self, stamp_ns: int, est: PairEstimate, *, skipped: int, unpaired: int,
                    rejected: int, stale: int = 0) -> Any:
        """:func:`pair_diagnostics` for the pair counted last."""
        return pair_diagnostics(
            stamp_ns, est, processed=self.processed, skipped=skipped, unpaired=unpaired,
            rejected=rejected, mean_epistemic_share=self._share_sum / max(self.processed, 1),
            trained_range_m=self.trained_range_m, outside_range=self.outside_range,
            stale=stale)
