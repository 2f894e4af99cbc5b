"""The controller's output messages shared by the node and the in-process engine:
``/diagnostics``, ``/acc/lead`` and the command pair."""

from __future__ import annotations

import math
from typing import Any

from acc_controller import NATIVE
from acc_controller.lockstep import TickGate
from acc_controller.supervisor import LeadReport, Supervisor, TickResult, TickStatus
from acc_msgs_py import contract, convert
from acc_msgs_py.node_util import diagnostic_status


def tick_diagnostics(r: TickResult, *, set_speed_mps: float, fallbacks: int, rejected: int,
                     ticks: int, supervisor: Supervisor | None = None,
                     gate: TickGate | None = None) -> Any:
    """Build the DiagnosticArray reporting one control tick (``gate``: the lockstep
    counts, ticks solved before their clock and waits given up)."""
    msg = contract.DIAGNOSTICS.python_type()()
    convert.set_stamp(msg.header, r.stamp_ns)
    level = 0 if r.status is TickStatus.SOLVED else 1   # history_gap too is a warning
    values: dict[str, Any] = {
        'status': r.status.value, 'accel_mps2': r.accel_mps2,
        'solve_time_us': r.mpc.solve_time_us if r.mpc else float('nan'),
        'slack_m': r.mpc.slack_m[0] if r.mpc else float('nan'),
        'rel_speed_mps': r.mpc.rel_speed_now_mps if r.mpc else float('nan'),
        'fallback': r.status is not TickStatus.SOLVED, 'fallbacks': fallbacks,
        'estimate_age_s': r.estimate_age_s, 'odom_age_s': r.odom_age_s,
        'estimate_gap_s': r.gap_s, 'accel_prev_kinematic_mps2': r.accel_prev_kinematic_mps2,
        'set_speed_mps': set_speed_mps, 'rejected_inputs': rejected, 'ticks': ticks,
        'controller_core': NATIVE.core,
    }
    if r.mpc is not None:
        values['slack_total_m'] = sum(r.mpc.slack_m)
    if gate is not None:
        values.update(lockstep_early_ticks=gate.early_ticks,
                      lockstep_wait_timeouts=gate.timeouts)
    if supervisor is not None:
        p = supervisor.mpc.params
        values.update(planner=p.planner, slack_mode=p.slack, prediction=p.prediction,
                      stop_distance_m=p.stop_distance_m, time_headway_s=p.time_headway_s,
                      clamped_set_speeds=supervisor.clamped_set_speeds,
                      time_resets=supervisor.time_resets, solver_rebuilds=supervisor.mpc.rebuilds)
        if p.slack == 'priority' and p.planner == 'mpc':
            values['least_slack_m'] = supervisor.mpc.last_minimal_slack_m
        filt = supervisor.filter
        if filt is not None:
            values.update(filter_updates=filt.updates, filter_outliers=filt.outliers,
                          filter_reinits=filt.reinits, late_estimates=filt.late,
                          filter_beyond_range_updates=filt.beyond_updates,
                          filter_track_drops=filt.drops,
                          filter_manoeuvre_probability=filt.manoeuvre_probability)
        values.update(lead_status=supervisor.lead_status.value,
                      beyond_range_estimates=supervisor.beyond_range_estimates,
                      lead_range_max_m=supervisor.params.lead_range_max_m,
                      no_lead_min_m=supervisor.params.no_lead_min_m)
    if r.lead is not None:
        values.update(lead_gap_m=r.lead.gap_m, lead_gap_std_m=math.sqrt(r.lead.p_dd),
                      lead_rel_speed_mps=r.lead.rel_speed_mps,
                      lead_rel_speed_std_mps=math.sqrt(r.lead.p_rr),
                      lead_gap_rel_cov=r.lead.p_dr)
    msg.status = [diagnostic_status(contract.DIAG_CONTROLLER, level,
                                    r.detail or r.status.value, values)]
    return msg


def lead_message(report: LeadReport) -> Any:
    """The ``/acc/lead`` message of a processed estimate's lead state.

    Raises:
        ContractError: for a non-finite state.
    """
    state = report.state
    return convert.lead_to_msg(convert.LeadEstimate(
        state.stamp_ns, state.gap_m, state.p_dd, state.rel_speed_mps, state.p_rr,
        report.status.value))


def command_messages(stamp_ns: int, accel_mps2: float, target_speed_mps: float
                     ) -> tuple[Any, Any]:
    """The ``/control/accel_cmd`` and ``/control/speed_cmd`` messages of one command.

    Raises:
        ContractError: for a non-finite acceleration or speed.
    """
    return (convert.accel_to_msg(convert.AccelCommand(stamp_ns, accel_mps2)),
            convert.speed_cmd_to_msg(stamp_ns, target_speed_mps))
