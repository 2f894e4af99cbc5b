"""The Intelligent Driver Model as a baseline planner (the controller profile ``idm``).

IDM (Treiber, Hennecke and Helbing, 2000) commands

    a = a_max [1 - (v / v_0)^delta - (s* / s)^2],
    s* = s_0 + max(0, v T + v dv / (2 sqrt(a_max b))),

with s the gap [m], v the ego speed, v_0 the set speed, dv = v - v_lead the closing
speed [m/s] and T the desired time gap [s]. The ``max(0, .)`` keeps a receding lead from
pulling the desired gap below s_0, the usual safeguard. Here s_0 is the controller's
stopping distance d_s, so the IDM keeps the same standstill spacing as the MPC, and the
result is clipped to the MPC's acceleration limits [a_min, a_max].

The gap and relative speed are the lead-state filter's means (the ensemble's mean
filtered over time): the model has no use for the variance, which is what makes it a
baseline for the uncertainty-aware controllers. The plan over the MPC's horizon is the
IDM rolled forward with the lead's speed held, so the diagnostics and the speed command
have the same shape as the MPC's.
"""

from __future__ import annotations

import math
import time

from acc_controller.errors import InputError
from acc_controller.lead_filter import LeadState
from acc_controller.mpc import MpcResult, MpcStatus
from acc_controller.params import MpcParams


def idm_accel(gap_m: float, speed_mps: float, rel_speed_mps: float, set_speed_mps: float,
              params: MpcParams) -> float:
    """The IDM acceleration [m/s^2], clipped to [accel_min_mps2, accel_max_mps2].

    ``rel_speed_mps`` is lead minus ego (the contract's sign). A gap at or below 0 and a
    set speed of 0 both ask for a_min.
    """
    p = params
    if gap_m <= 0.0:
        return p.accel_min_mps2
    closing = -rel_speed_mps
    dynamic = speed_mps * p.idm_time_headway_s + speed_mps * closing / (
        2.0 * math.sqrt(p.idm_accel_mps2 * p.idm_decel_mps2))
    desired = p.stop_distance_m + max(0.0, dynamic)
    free = (speed_mps / set_speed_mps) ** p.idm_exponent if set_speed_mps > 0 else math.inf
    accel = p.idm_accel_mps2 * (1.0 - free - (desired / gap_m) ** 2)
    return min(max(accel, p.accel_min_mps2), p.accel_max_mps2)


class IdmPlanner:
    """The IDM behind the interface the supervisor uses for the MPC."""

    def __init__(self, params: MpcParams) -> None:
        """Keep the parameters (``planner`` must be ``idm``)."""
        if params.planner != 'idm':
            raise ValueError(f'IdmPlanner needs planner: idm, got {params.planner!r}')
        self.params = params
        self.rebuilds = 0                  # the MPC's solver facts, never used here
        self.last_minimal_slack_m = math.nan

    def reset(self) -> None:
        """Nothing to forget: the model has no state."""

    def solve_state(self, state: LeadState, accel_std_mps2: float, accel_prev_mps2: float,
                    speed_mps: float, set_speed_mps: float) -> MpcResult:
        """The IDM's command for a lead-filter state, and its roll-out over the horizon.

        Raises:
            InputError: on a non-finite state, speed or set speed, or a negative speed.
        """
        t0 = time.perf_counter()
        for name, val in (('gap_m', state.gap_m), ('rel_speed_mps', state.rel_speed_mps),
                          ('speed_mps', speed_mps), ('set_speed_mps', set_speed_mps)):
            if not math.isfinite(val):
                raise InputError(f'{name} is not finite: {val}')
        if speed_mps < 0:
            raise InputError(f'speed_mps must be >= 0, got {speed_mps}')
        p = self.params
        dt = p.step_s
        lead_speed = speed_mps + state.rel_speed_mps
        gap, v = state.gap_m, speed_mps
        accels, speeds, gaps, rels = [], [], [], []
        for _ in range(p.horizon_steps):
            a = idm_accel(gap, v, lead_speed - v, set_speed_mps, p)
            v_next = max(v + a * dt, 0.0)
            # the gap over the step with the ego speed changing linearly (held at 0)
            gap += (lead_speed - 0.5 * (v + v_next)) * dt
            v = v_next
            accels.append(a)
            speeds.append(v)
            gaps.append(gap)
            rels.append(lead_speed - v)
        n = p.horizon_steps
        return MpcResult(MpcStatus.SOLVED, tuple(accels), (0.0,) * n, tuple(speeds),
                         tuple(gaps), (state.p_dd,) * n, tuple(rels), math.nan,
                         (time.perf_counter() - t0) * 1e6, state.rel_speed_mps, 'idm')
