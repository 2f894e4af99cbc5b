"""Perception's output messages, shared by the node, replay and the in-process engine."""

from __future__ import annotations

from typing import Any, Sequence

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


def pair_diagnostics(stamp_ns: int, est: PairEstimate, *, processed: int, skipped: int,
                     unpaired: int, rejected: int, mean_epistemic_share: float) -> Any:
    """The DiagnosticArray reporting one processed pair."""
    msg = contract.DIAGNOSTICS.python_type()()
    convert.set_stamp(msg.header, stamp_ns)
    msg.status = [diagnostic_status('acc/perception', 0, 'ok', {
        'inference_latency_s': est.latency_s, 'processed_pairs': processed,
        'skipped_pairs': skipped, 'unpaired_frames': unpaired, 'rejected_inputs': rejected,
        'epistemic_share': epistemic_share(est), 'mean_epistemic_share': mean_epistemic_share,
        'mean_m': est.mean_m, 'var_m2': est.var_m2})]
    return msg
