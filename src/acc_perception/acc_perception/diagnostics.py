"""Perception's output messages, shared by the node, replay and the in-process engine."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from acc_msgs_py import contract, convert
from acc_msgs_py.lead_status import LeadStatus, lead_status, prob_beyond
from acc_msgs_py.node_util import diagnostic_status
from acc_perception.inference import ModelRange, PairEstimate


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


def read_estimate(est: PairEstimate, rng: ModelRange | None) -> LeadStatus | None:
    """What the estimate says about the lead (:func:`acc_msgs_py.lead_status.lead_status`
    against the model's range); None when the checkpoint does not give its range."""
    if rng is None:
        return None
    return lead_status(est.mean_m, est.var_m2, rng.range_m, rng.no_lead_m)


def pair_diagnostics(stamp_ns: int, est: PairEstimate, *, processed: int, skipped: int,
                     unpaired: int, rejected: int, mean_epistemic_share: float,
                     rng: ModelRange | None = None, status_counts: dict[str, int] | None = None,
                     outside_range: int = 0, stale: int = 0, inference_path: str = '') -> Any:
    """The DiagnosticArray reporting one processed pair (``inference_path``: the
    estimator's :class:`~acc_perception.inference.InferencePath`, as text).

    ``lead_status`` says what the estimate reads as: in_range, beyond_range (P(d > R)
    >= 0.9: "farther than the camera's range, distance unknown") or no_lead, with
    P(d > R) and per-status counts so far. A model trained with censored labels says
    this with its variance, so those are normal readings (level OK). A model trained
    without them (no far or empty frames) gets WARN whenever its mean lies outside its
    trained range: its variance is not evidence of anything there (it stays small while
    the mean saturates near the range's end). ``outside_trained_range_pairs`` counts
    those estimates.
    """
    msg = contract.DIAGNOSTICS.python_type()()
    convert.set_stamp(msg.header, stamp_ns)
    values: dict[str, Any] = {
        'inference_latency_s': est.latency_s, 'processed_pairs': processed,
        'skipped_pairs': skipped, 'unpaired_frames': unpaired, 'stale_frames': stale,
        'rejected_inputs': rejected,
        'epistemic_share': epistemic_share(est), 'mean_epistemic_share': mean_epistemic_share,
        'mean_m': est.mean_m, 'var_m2': est.var_m2, 'outside_trained_range_pairs': outside_range}
    if inference_path:
        values['inference_path'] = inference_path
    level, message = 0, 'ok'
    status = read_estimate(est, rng)
    if rng is not None and status is not None:
        values.update(trained_min_m=rng.min_m, trained_max_m=rng.range_m,
                      no_lead_m=rng.no_lead_m, censored_training=rng.censored,
                      lead_status=status.value,
                      p_beyond_range=prob_beyond(est.mean_m, est.var_m2, rng.range_m))
        for name, count in (status_counts or {}).items():
            values[f'{name}_pairs'] = count
        if not rng.censored and outside_trained_range(est.mean_m, (rng.min_m, rng.range_m)):
            level = 1
            message = (f'estimate {est.mean_m:.1f} m outside the trained {rng.min_m:g}-'
                       f'{rng.range_m:g} m range: its variance is not calibrated there')
        elif status is LeadStatus.BEYOND_RANGE:
            message = f'lead beyond the {rng.range_m:g} m range, distance unknown'
        elif status is LeadStatus.NO_LEAD:
            message = 'no lead'
    msg.status = [diagnostic_status(contract.DIAG_PERCEPTION, level, message, values)]
    return msg


class PairStats:
    """The running counts behind perception's diagnostics, shared by the node and the
    in-process engine: pairs processed, their mean epistemic share, how each estimate
    read (:func:`read_estimate`) and how many fell outside the trained range."""

    def __init__(self, rng: ModelRange | None, inference_path: str = '') -> None:
        """Start counting for a model of range ``rng`` (None: unknown) run on
        ``inference_path``."""
        self.rng = rng
        self.inference_path = inference_path
        self.processed = 0
        self.outside_range = 0
        self.status_counts = {s.value: 0 for s in LeadStatus}
        self._share_sum = 0.0

    def add(self, est: PairEstimate) -> None:
        """Count one processed pair."""
        self.processed += 1
        self._share_sum += epistemic_share(est)
        if self.rng is not None:
            self.outside_range += outside_trained_range(est.mean_m,
                                                        (self.rng.min_m, self.rng.range_m))
        status = read_estimate(est, self.rng)
        if status is not None:
            self.status_counts[status.value] += 1

    def diagnostics(self, stamp_ns: int, est: PairEstimate, *, skipped: int, unpaired: int,
                    rejected: int, stale: int = 0) -> Any:
        """:func:`pair_diagnostics` for the pair counted last."""
        return pair_diagnostics(
            stamp_ns, est, processed=self.processed, skipped=skipped, unpaired=unpaired,
            rejected=rejected, mean_epistemic_share=self._share_sum / max(self.processed, 1),
            rng=self.rng, status_counts=self.status_counts, outside_range=self.outside_range,
            stale=stale, inference_path=self.inference_path)
