"""The controller's timing logic around the MPC, ROS-free (used by the node and the engine).

With ``prediction: filter`` (the ``safe`` profile) every tick fuses the estimates that
arrived since the last one into the lead-state filter (:mod:`acc_controller.lead_filter`)
in stamp order, with the ego acceleration between two estimates read from the odometry
speeds (and, for the part of the interval odometry does not cover yet, from the commands
sent), predicts the state to the tick and solves the MPC from it. It needs no history:
the first tick after the first estimate is solved. Estimates stamped before the filter's
time cannot be fused and are counted (``late_estimates``).

With the two-point predictions (``paper``, ``exact``) every tick (0.5 s by default):

1. picks the newest headway estimate (p_k, s_k^2) stamped no later than the tick, and the
   estimate closest to Dt earlier as (p_{k-1}, s_{k-1}^2);
2. defines a_{k-1} of Prop. 2 as the acceleration that makes Prop. 2 exact for the
   piecewise-constant commands actually sent between the two estimates:
   a_eff = (2 / tau^2) * integral_{t0}^{t1} a(u) (u - t0) du (for a constant command this
   is that command; with two 0.5 s commands a1 then a2 over Dt = 1 s it is
   (a1 + 3 a2) / 4). The comfort term r2 (a_k - a_{k-1})^2 uses the last command sent;
3. solves the MPC, or takes the documented fallback.

Before an estimate Dt old exists (the first second of a run), the oldest estimate at
least ``min_gap_s`` older is used with its actual gap tau in place of Dt in the first
line of Prop. 2; with no such estimate the tick brakes (``no_history`` fallback). When
the history is long enough but has a hole around Dt earlier (no estimate within
``gap_tolerance_s``), the estimate closest to Dt earlier is used with its actual gap, and
the tick says so (status ``history_gap``, a warning in the diagnostics).

Watchdog: no estimate, the newest estimate older than ``estimate_timeout_s``, or no
ego speed newer than ``odom_timeout_s`` -> fallback braking (``fallback_accel_mps2``,
or a_min when the last known mean headway is inside d_s + T_s v), flagged in the status.
It never acts on stale data silently.

Estimates that read as beyond the perception's range (``lead_range_max_m``) or as no
lead (``no_lead_min_m``; :mod:`acc_msgs_py.lead_status`) say only that the gap exceeds
the range. The lead filter takes them as that censored observation
(:meth:`~acc_controller.lead_filter.LeadFilter.update_beyond`), never as a distance.
With ``prediction: filter``, a tick without a track whose newest estimate reads so
plans against a virtual lead at the range's edge, the closest lead the reading allows
(deterministic; ``range_edge_lead``):

* ``ego_speed`` (default): driving at the ego's speed, a lead that has not been seen
  to close. The plan then accelerates no faster than keeps d_s to such a lead over the
  horizon, and otherwise cruises, as an ACC does without a target;
* ``standing``: standing still, the worst lead the reading allows (the sight-distance
  rule: never faster than a stop within R - d_s). Measured with the safe profile's
  d_s = 15 m, the ego settles at 1.3 m/s on the default camera's 25 m, unusable, and at
  25 m/s on the long-range camera's 100 m.

Neither sees a standing obstacle beyond the range in time at speed: that is the
camera's range, and the reason for the long-range rig.

Emergency braking (not in the paper; off by default, ``emergency_brake``): the paper's
MPC treats the safety constraint as soft with a linear penalty rho delta. Once the
constraint cannot be met, braking harder only buys rho per metre of slack, which the
speed-tracking and comfort terms can outweigh, so the MPC may brake less while a
collision approaches. With the layer on, a tick commands a_min instead of the MPC's
action whenever the pessimistic headway p_k - z sigma_k cannot absorb the mean closing
speed c = max(0, -p'_k) under full braking after a dead time T_r:
c T_r + c^2 / (2 |a_min|) > p_k - z sigma_k (:func:`emergency_brake_needed`).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

from acc_controller.errors import InputError, ParameterError
from acc_controller.idm import IdmPlanner
from acc_controller.lead_filter import LeadFilter, LeadFilterParams, LeadState
from acc_controller.mpc import (
    MpcInput,
    MpcResult,
    StochasticMpc,
    approach_speed_mps,
    fallback_accel,
)
from acc_controller.params import MpcParams
from acc_controller.prediction import Estimate
from acc_msgs_py import contract
from acc_msgs_py.lead_status import LeadStatus, lead_status
from acc_msgs_py.validate import headway_problem

NS = 1_000_000_000
MAX_SPEED_MPS = 100.0
"""Odometry speeds above this are rejected [m/s]."""
RANGE_EDGE_LEADS = ('ego_speed', 'standing')
"""Values of ``range_edge_lead`` (module docstring)."""


class TickStatus(Enum):
    """Why a tick commanded what it did."""

    SOLVED = 'solved'
    SOLVER_FALLBACK = 'solver_fallback'
    NO_ESTIMATE = 'no_estimate'
    STALE_ESTIMATE = 'stale_estimate'
    NO_HISTORY = 'no_history'
    NO_ODOMETRY = 'no_odometry'
    BAD_INPUT = 'bad_input'
    EMERGENCY_BRAKE = 'emergency_brake'
    HISTORY_GAP = 'history_gap'

    @property
    def fallback(self) -> bool:
        """True when the command is not the MPC's plan from complete inputs (counted and
        logged as a fallback by the node)."""
        return self not in (TickStatus.SOLVED, TickStatus.HISTORY_GAP)


@dataclass(frozen=True)
class SupervisorParams:
    """Timing and watchdog settings of the controller (SI units)."""

    control_period_s: float = contract.CONTROL_PERIOD_S
    estimate_timeout_s: float = 1.0
    odom_timeout_s: float = 1.0
    min_gap_s: float = 0.2
    gap_tolerance_s: float = 0.06
    history_s: float = 5.0
    set_speed_mps: float = 20.0
    emergency_brake: bool = False
    emergency_sigma: float = 2.0
    emergency_reaction_s: float = 1.0
    lead_range_max_m: float = 25.0
    no_lead_min_m: float = 75.0
    range_edge_lead: str = 'ego_speed'
    max_future_s: float = 1.0

    def __post_init__(self) -> None:
        """Validate the settings."""
        for name in ('control_period_s', 'estimate_timeout_s', 'odom_timeout_s', 'min_gap_s',
                     'history_s', 'max_future_s'):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ParameterError(f'{name} must be > 0, got {val}')
        if not 0 <= self.gap_tolerance_s < self.min_gap_s:
            raise ParameterError('need 0 <= gap_tolerance_s < min_gap_s')
        if not math.isfinite(self.set_speed_mps) or self.set_speed_mps < 0:
            raise ParameterError(f'set_speed_mps must be >= 0, got {self.set_speed_mps}')
        if not (math.isfinite(self.lead_range_max_m) and self.lead_range_max_m > 0):
            raise ParameterError(f'lead_range_max_m must be > 0, got {self.lead_range_max_m}')
        if not (math.isfinite(self.no_lead_min_m) and self.no_lead_min_m > self.lead_range_max_m):
            raise ParameterError(f'no_lead_min_m must be finite and > lead_range_max_m, got '
                                 f'{self.no_lead_min_m}')
        if self.range_edge_lead not in RANGE_EDGE_LEADS:
            raise ParameterError(f'range_edge_lead must be one of {", ".join(RANGE_EDGE_LEADS)}'
                                 f', got {self.range_edge_lead!r}')
        for name in ('emergency_sigma', 'emergency_reaction_s'):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ParameterError(f'{name} must be >= 0, got {val}')


class LeadReport(NamedTuple):
    """The lead state at one processed estimate and what the estimate read as; for a
    beyond-range or no-lead reading without a track, the state is the range's edge as
    a lower bound (relative speed 0 with the filter's prior variance: unknown)."""

    state: LeadState
    status: LeadStatus


class TickResult(NamedTuple):
    """What a control tick decided, with the facts diagnostics report."""

    stamp_ns: int
    accel_mps2: float
    status: TickStatus
    mpc: MpcResult | None
    estimate_age_s: float
    odom_age_s: float
    gap_s: float
    accel_prev_kinematic_mps2: float
    detail: str = ''
    lead: LeadState | None = None      # the filter's state at the tick (prediction: filter)


def emergency_brake_needed(est: Estimate, rel_speed_mps: float, accel_min_mps2: float,
                           sigma_factor: float, reaction_s: float) -> bool:
    """True when full braking after ``reaction_s`` could not absorb the mean closing
    speed within the pessimistic headway ``est.mean_m - sigma_factor * sigma``.

    ``rel_speed_mps`` is p'_k (lead minus ego; negative when closing)."""
    closing = max(0.0, -rel_speed_mps)
    needed = closing * reaction_s + closing * closing / (2.0 * abs(accel_min_mps2))
    return est.mean_m - sigma_factor * math.sqrt(est.var_m2) < needed


def effective_accel(commands: list[tuple[int, float]], t0_ns: int, t1_ns: int) -> float:
    """a_eff over [t0, t1] for zero-order-held commands [(stamp_ns, accel), ...] (sorted).

    Time before the first command counts as 0 m/s^2.
    """
    tau = (t1_ns - t0_ns) / NS
    if tau <= 0:
        return commands[-1][1] if commands else 0.0
    total = 0.0
    stamps = [c[0] for c in commands]
    i = bisect.bisect_right(stamps, t0_ns) - 1
    seg_start = t0_ns
    accel = commands[i][1] if i >= 0 else 0.0
    for j in range(i + 1, len(commands)):
        if commands[j][0] >= t1_ns:
            break
        s, e = (seg_start - t0_ns) / NS, (commands[j][0] - t0_ns) / NS
        total += accel * (e * e - s * s) / 2.0
        seg_start, accel = commands[j][0], commands[j][1]
    s, e = (seg_start - t0_ns) / NS, tau
    total += accel * (e * e - s * s) / 2.0
    return 2.0 * total / (tau * tau)


def _command_dv(commands: list[tuple[int, float]], t0_ns: int, t1_ns: int) -> float:
    """Speed change [m/s] over [t0, t1] that zero-order-held commands would give (0 m/s^2
    before the first; 0 for an empty interval)."""
    if t1_ns <= t0_ns:
        return 0.0
    total, seg_start = 0.0, t0_ns
    stamps = [c[0] for c in commands]
    i = bisect.bisect_right(stamps, t0_ns) - 1
    accel = commands[i][1] if i >= 0 else 0.0
    for j in range(i + 1, len(commands)):
        if commands[j][0] >= t1_ns:
            break
        total += accel * (commands[j][0] - seg_start)
        seg_start, accel = commands[j][0], commands[j][1]
    total += accel * (t1_ns - seg_start)
    return total / NS


class Supervisor:
    """Estimate history, command history, watchdog and the MPC in one object."""

    def __init__(self, mpc_params: MpcParams | None = None,
                 params: SupervisorParams | None = None,
                 filter_params: LeadFilterParams | None = None) -> None:
        """Create the supervisor, its MPC workspace and (``prediction: filter``) its
        lead-state filter."""
        self.params = params or SupervisorParams()
        mpc_params = mpc_params or MpcParams()
        self.mpc: StochasticMpc | IdmPlanner = (
            IdmPlanner(mpc_params) if mpc_params.planner == 'idm' else StochasticMpc(mpc_params))
        # one filter: the MPC plans from it with prediction: filter, and with any profile
        # it gives the lead-state output (/acc/lead)
        self.lead_filter = LeadFilter(filter_params)
        self.filter = self.lead_filter if self.mpc.params.prediction == 'filter' else None
        self.set_speed_mps = self.params.set_speed_mps
        self._estimates: deque[tuple[int, Estimate]] = deque()
        self._commands: list[tuple[int, float]] = []
        self._speed: tuple[int, float] | None = None
        self._odom: deque[tuple[int, float]] = deque()
        self.rejected_inputs = 0
        self.clamped_set_speeds = 0
        self.time_resets = 0
        self._last_tick_ns: int | None = None
        self._censored_ns: int | None = None    # newest beyond-range reading processed
        self.lead_status = LeadStatus.NO_LEAD   # what the newest processed estimate read
        self.beyond_range_estimates = 0

    @property
    def newest_estimate_ns(self) -> int | None:
        """Stamp of the newest stored estimate."""
        return self._estimates[-1][0] if self._estimates else None

    @property
    def speed_mps(self) -> float:
        """The newest ego speed (0 before any) [m/s]."""
        return self._speed[1] if self._speed else 0.0

    @property
    def speed_stamp_ns(self) -> int | None:
        """Stamp of the newest ego speed."""
        return self._speed[0] if self._speed else None

    @property
    def dt_s(self) -> float:
        """Prediction step Dt [s]."""
        return self.mpc.params.step_s

    def has_inputs_for(self, tick_ns: int) -> bool:
        """Whether an estimate and an odometry reading stamped at or after ``tick_ns``
        have arrived (what a lockstep tick waits for)."""
        return (self.newest_estimate_ns is not None and self.newest_estimate_ns >= tick_ns
                and self.speed_stamp_ns is not None and self.speed_stamp_ns >= tick_ns)

    def add_estimate(self, stamp_ns: int, mean_m: float, var_m2: float,
                     now_ns: int | None = None) -> None:
        """Store an estimate (out-of-order ones are inserted in place).

        Raises:
            InputError: for a non-finite mean, a mean outside [0, HEADWAY_MAX_M], a
                non-finite or negative variance, or (given the receiver's clock
                ``now_ns``) a stamp more than ``max_future_s`` ahead of it or more than
                ``history_s`` behind it (see :meth:`_refuse_out_of_window`).
        """
        problem = headway_problem(mean_m, var_m2)
        if problem is not None:
            self.rejected_inputs += 1
            raise InputError(f'estimate ({mean_m}, {var_m2}) rejected: {problem}')
        self._refuse_out_of_window('estimate', stamp_ns, now_ns)
        if self._estimates and stamp_ns < self._estimates[-1][0] - int(self.params.history_s * NS):
            self._jumped_back()      # far older than the newest: the clock went back
        est = (stamp_ns, Estimate(mean_m, var_m2))
        if self.lead_filter.full is not None and stamp_ns <= self.lead_filter.full.stamp_ns:
            self.lead_filter.late += 1       # older than the filter's time: counted, not fused
        if self._estimates and stamp_ns < self._estimates[-1][0]:
            items = sorted([*self._estimates, est], key=lambda x: x[0])
            self._estimates = deque(items)
        else:
            self._estimates.append(est)
        horizon = self._estimates[-1][0] - int(self.params.history_s * NS)
        while len(self._estimates) > 2 and self._estimates[0][0] < horizon:
            self._estimates.popleft()

    def set_speed(self, stamp_ns: int, speed_mps: float, now_ns: int | None = None) -> None:
        """Store the newest ego speed (an older reading than the newest is ignored).

        Raises:
            InputError: for a NaN, infinite or negative speed, one above
                ``MAX_SPEED_MPS`` (no road vehicle; an overflow risk for the QP), or
                (given the receiver's clock ``now_ns``) a stamp outside its window (see
                :meth:`_refuse_out_of_window`).
        """
        if not math.isfinite(speed_mps) or speed_mps < -1e-6 or speed_mps > MAX_SPEED_MPS:
            self.rejected_inputs += 1
            raise InputError(f'ego speed {speed_mps} rejected (valid: 0 to {MAX_SPEED_MPS})')
        self._refuse_out_of_window('ego speed', stamp_ns, now_ns)
        reading = (stamp_ns, max(speed_mps, 0.0))
        if self._speed is not None and stamp_ns < self._speed[0] - int(self.params.history_s * NS):
            self._jumped_back()
        if self._speed is not None and stamp_ns < self._speed[0]:
            return      # late: the newest reading stands
        self._speed = reading
        if self._odom and stamp_ns <= self._odom[-1][0]:
            self._odom[-1] = reading      # the same stamp again
            return
        self._odom.append(reading)
        keep = stamp_ns - int(self.params.history_s * NS)
        while len(self._odom) > 2 and self._odom[0][0] < keep:
            self._odom.popleft()

    def _refuse_out_of_window(self, what: str, stamp_ns: int, now_ns: int | None) -> None:
        """Count and raise for a stamp outside [now - history_s, now + max_future_s] of
        the receiver's clock ``now_ns`` (no check without it).

        A future stamp would prune the history and make every later input look late; a
        stamp older than the history would read as a clock that jumped back and reset
        every history. A clock that really jumps back moves ``now_ns`` too, so its
        inputs pass here and reset the histories as before."""
        if now_ns is None:
            return
        if stamp_ns > now_ns + int(self.params.max_future_s * NS):
            self.rejected_inputs += 1
            raise InputError(f'{what} stamped {(stamp_ns - now_ns) / NS:.2f} s in the '
                             f'future rejected')
        if stamp_ns < now_ns - int(self.params.history_s * NS):
            self.rejected_inputs += 1
            raise InputError(f'{what} stamped {(now_ns - stamp_ns) / NS:.2f} s in the past '
                             f'(more than history_s) rejected')

    def set_set_speed(self, speed_mps: float) -> None:
        """Change the driver-set speed v_s; a value above the MPC's ``speed_max_mps`` is
        clamped to it and counted (``clamped_set_speeds``).

        Raises:
            InputError: for a NaN, infinite or negative value.
        """
        if not math.isfinite(speed_mps) or speed_mps < 0:
            self.rejected_inputs += 1
            raise InputError(f'set speed {speed_mps} rejected')
        top = self.mpc.params.speed_max_mps
        if speed_mps > top:
            self.clamped_set_speeds += 1
            speed_mps = top
        self.set_speed_mps = speed_mps

    def _select(self, now_ns: int) -> tuple[tuple[int, Estimate] | None,
                                            tuple[int, Estimate] | None, str]:
        """(current, previous, note): the newest usable estimate, the one closest to Dt
        before it among those at least ``min_gap_s`` older, and a note when that one is
        further than ``gap_tolerance_s`` from Dt although the history reaches back that
        far (a hole in the estimates)."""
        usable = [e for e in self._estimates if e[0] <= now_ns]
        if not usable:
            return None, None, ''
        cur = usable[-1]
        target = cur[0] - int(self.dt_s * NS)
        tol = int(self.params.gap_tolerance_s * NS)
        older = [e for e in usable if cur[0] - e[0] >= int(self.params.min_gap_s * NS)]
        if not older:
            return cur, None, ''
        best = min(older, key=lambda e: abs(e[0] - target))
        note = ''
        if abs(best[0] - target) > tol and usable[0][0] <= target + tol:
            note = (f'no estimate within {self.params.gap_tolerance_s:.2f} s of Dt before the '
                    f'newest; used the one {(cur[0] - best[0]) / NS:.2f} s before it')
        return cur, best, note

    def _fallback(self, now_ns: int, status: TickStatus, est_age: float, odom_age: float,
                  detail: str) -> TickResult:
        p = self.mpc.params
        accel = p.fallback_accel_mps2
        if self._estimates:
            speed = self._speed[1] if self._speed else 0.0
            accel = fallback_accel(p, self._estimates[-1][1].mean_m, speed)
        self.mpc.reset()
        return TickResult(now_ns, accel, status, None, est_age, odom_age, math.nan, math.nan,
                          detail)

    def reset(self) -> None:
        """Forget every history, the filter's state and the warm start (a clock that
        jumped back: a restarted simulation, a replayed bag)."""
        self._estimates.clear()
        self._commands.clear()
        self._odom.clear()
        self._speed = None
        self.lead_filter.reset()
        self.mpc.reset()
        self._last_tick_ns = None
        self._censored_ns = None

    def _jumped_back(self) -> None:
        self.reset()
        self.time_resets += 1

    def tick(self, now_ns: int) -> TickResult:
        """Decide the command for the tick at ``now_ns`` (and remember it as sent).

        A tick, estimate or speed stamped more than ``history_s`` before the newest one
        means the clock jumped back (a restarted simulation, a replayed bag): everything
        is forgotten first, counted in ``time_resets``."""
        if self._last_tick_ns is not None and \
                now_ns < self._last_tick_ns - int(self.params.history_s * NS):
            self._jumped_back()
        self._last_tick_ns = now_ns
        result = self._decide(now_ns)
        self._commands.append((now_ns, result.accel_mps2))
        keep = now_ns - int(self.params.history_s * NS)
        while len(self._commands) > 2 and self._commands[1][0] < keep:
            self._commands.pop(0)
        return result

    def _decide(self, now_ns: int) -> TickResult:
        sp = self.params
        odom_age = (now_ns - self._speed[0]) / NS if self._speed else math.inf
        if self.filter is not None:       # the filter needs only the newest estimate
            cur = next((e for e in reversed(self._estimates) if e[0] <= now_ns), None)
            prev, note = None, ''
        else:
            cur, prev, note = self._select(now_ns)
        est_age = (now_ns - cur[0]) / NS if cur else math.inf
        if cur is None:
            return self._fallback(now_ns, TickStatus.NO_ESTIMATE, est_age, odom_age,
                                  'no headway estimate received yet')
        if est_age > sp.estimate_timeout_s:
            return self._fallback(now_ns, TickStatus.STALE_ESTIMATE, est_age, odom_age,
                                  f'newest estimate is {est_age:.2f} s old')
        if self._speed is None or abs(odom_age) > sp.odom_timeout_s:
            return self._fallback(now_ns, TickStatus.NO_ODOMETRY, est_age, odom_age,
                                  'no recent ego speed' if odom_age >= 0 else
                                  f'ego speed stamped {-odom_age:.2f} s in the future')
        if self.filter is not None:
            return self._decide_filter(now_ns, cur, est_age, odom_age)
        if prev is None:
            return self._fallback(now_ns, TickStatus.NO_HISTORY, est_age, odom_age,
                                  'no estimate old enough for the relative speed')
        gap = (cur[0] - prev[0]) / NS
        a_last = self._commands[-1][1] if self._commands else 0.0
        a_kin = effective_accel(self._commands, prev[0], cur[0])
        # the two-point predictions are the MPC's (planner: idm needs prediction: filter)
        assert isinstance(self.mpc, StochasticMpc)
        try:
            res = self.mpc.solve(MpcInput(prev[1], cur[1], a_last, self._speed[1],
                                          self.set_speed_mps, gap_s=gap,
                                          accel_prev_kinematic_mps2=a_kin))
        except InputError as exc:
            self.rejected_inputs += 1
            return self._fallback(now_ns, TickStatus.BAD_INPUT, est_age, odom_age, str(exc))
        status = TickStatus.SOLVED if res.ok else TickStatus.SOLVER_FALLBACK
        detail = res.status
        if note and res.ok:
            status, detail = TickStatus.HISTORY_GAP, note
        accel, status, detail = self._emergency(res, cur[1], status, detail)
        return TickResult(now_ns, accel, status, res, est_age, odom_age, gap, a_kin, detail)

    def _emergency(self, res: MpcResult, est: Estimate, status: TickStatus, detail: str
                   ) -> tuple[float, TickStatus, str]:
        """The opt-in emergency-braking layer over the MPC's first action."""
        accel = res.command_mps2
        if not self.params.emergency_brake:
            return accel, status, detail
        sp, p = self.params, self.mpc.params
        rel = res.rel_speed_now_mps     # p'_k as the MPC computed it
        if emergency_brake_needed(est, rel, p.accel_min_mps2, sp.emergency_sigma,
                                  sp.emergency_reaction_s):
            return p.accel_min_mps2, TickStatus.EMERGENCY_BRAKE, (
                f'closing at {-rel:.1f} m/s with {est.mean_m:.1f} m '
                f'(sigma {math.sqrt(est.var_m2):.2f} m): full braking; '
                f'MPC wanted {res.command_mps2:.2f} m/s^2')
        return accel, status, detail

    def _speed_at(self, stamp_ns: int) -> float | None:
        """Ego speed at ``stamp_ns`` from the odometry history: interpolated between the
        readings around it, or the nearest one within ``gap_tolerance_s``. The search
        starts at the newest reading: the filter asks about recent stamps."""
        odom = self._odom
        if not odom:
            return None
        newer: tuple[int, float] | None = None
        for reading in reversed(odom):
            if reading[0] == stamp_ns:
                return reading[1]
            if reading[0] < stamp_ns:
                if newer is None:
                    near = reading
                    break
                (t0, v0), (t1, v1) = reading, newer
                return v0 + (v1 - v0) * (stamp_ns - t0) / (t1 - t0)
            newer = reading
        else:
            near = odom[0]
        if abs(near[0] - stamp_ns) <= self.params.gap_tolerance_s * NS:
            return near[1]
        return None

    def ego_accel(self, t0_ns: int, t1_ns: int) -> float:
        """Mean ego acceleration over [t0, t1]: from the odometry speeds at both ends
        where the history covers them. Where it covers only part of the interval (late
        odometry: an estimate stamped after the newest reading) the speed change is the
        odometry's over that part plus the held commands' over the rest; with no overlap
        it is the commands' alone. Taking the commands over the whole interval instead
        misread the relative speed by 1-2 m/s where the ego did not follow them.

        Limited to the vehicle's [accel_min, accel_max]: two odometry readings
        milliseconds apart that differ by 20 m/s (a bad sensor, a reset) gave thousands
        of m/s^2, and the delay compensation then planned from 87 m/s, where the QP
        had no solution."""
        if t1_ns <= t0_ns:
            return 0.0
        v0, v1 = self._speed_at(t0_ns), self._speed_at(t1_ns)
        tau = (t1_ns - t0_ns) / NS
        if v0 is not None and v1 is not None:
            dv = v1 - v0
        else:
            odom = self._odom
            lo = max(t0_ns, odom[0][0]) if odom else t1_ns
            hi = min(t1_ns, odom[-1][0]) if odom else t0_ns
            if hi <= lo:
                return _command_dv(self._commands, t0_ns, t1_ns) / tau
            s_lo, s_hi = self._speed_at(lo), self._speed_at(hi)
            assert s_lo is not None and s_hi is not None     # inside the history
            dv = (_command_dv(self._commands, t0_ns, lo) + (s_hi - s_lo)
                  + _command_dv(self._commands, hi, t1_ns))
        p = self.mpc.params
        return min(max(dv / tau, p.accel_min_mps2), p.accel_max_mps2)

    def read(self, est: Estimate) -> LeadStatus:
        """What an estimate says about the lead, against the perception's range
        (``lead_range_max_m``) and no-lead distance (``no_lead_min_m``)."""
        return lead_status(est.mean_m, est.var_m2, self.params.lead_range_max_m,
                           self.params.no_lead_min_m)

    def edge_state(self, stamp_ns: int, var_m2: float) -> LeadState:
        """The published state of a beyond-range reading without a track: the range's
        edge as the gap (a lower bound, with the reading's variance) and an unknown
        relative speed (0 with the filter's prior variance)."""
        sr = self.lead_filter.params.initial_rel_speed_std_mps
        return LeadState(stamp_ns, self.params.lead_range_max_m, 0.0, var_m2, 0.0, sr * sr)

    def _fuse(self, now_ns: int) -> list[LeadReport]:
        """Process the stored estimates newer than the filter's time (and the newest
        beyond-range reading), up to ``now_ns``, in stamp order: an in-range one is
        fused, a beyond-range or no-lead one taken as "gap > range"
        (:meth:`LeadFilter.update_beyond`). Return a report for each one processed."""
        filt = self.lead_filter
        last = filt.full.stamp_ns if filt.full is not None else None
        if self._censored_ns is not None and (last is None or self._censored_ns > last):
            last = self._censored_ns
        pending = []
        for stamp, est in reversed(self._estimates):     # newest first, stop at the fused
            if last is not None and stamp <= last:
                break
            if stamp <= now_ns:
                pending.append((stamp, est))
        out = []
        for stamp, est in reversed(pending):
            t0 = filt.full.stamp_ns if filt.full is not None else None
            accel = self.ego_accel(t0, stamp) if t0 is not None else 0.0
            status = self.read(est)
            try:
                if status is LeadStatus.IN_RANGE:
                    if filt.update(stamp, est.mean_m, est.var_m2, accel):
                        state = filt.state
                        assert state is not None
                        out.append(LeadReport(state, status))
                else:
                    self.beyond_range_estimates += 1
                    self._censored_ns = stamp
                    tracked = filt.update_beyond(stamp, self.params.lead_range_max_m, accel)
                    state = filt.state if tracked else self.edge_state(stamp, est.var_m2)
                    assert state is not None
                    out.append(LeadReport(state, status))
                self.lead_status = status
            except InputError:
                self.rejected_inputs += 1
        return out

    def fuse_ready(self, now_ns: int | None = None) -> list[LeadReport]:
        """Fuse every stored estimate the odometry already covers (stamp at or before
        the newest ego speed, and not after ``now_ns``), so the filter's ego input comes
        from odometry; return the state at each one fused. The node calls this on each
        estimate and odometry message to publish the lead state; a tick fuses whatever
        is left."""
        if self._speed is None:
            return []
        limit = self._speed[0] if now_ns is None else min(self._speed[0], now_ns)
        return self._fuse(limit)

    def target_speed(self, result: TickResult) -> float:
        """The speed the command aims at one step ahead: the plan's v_{k+1}, or for a
        fallback the newest speed moved by the held command over Dt, at least 0 [m/s]."""
        if result.mpc is not None and result.mpc.ok and not result.status.fallback:
            return max(result.mpc.speed_mps[0], 0.0)
        return max(self.speed_mps + result.accel_mps2 * self.dt_s, 0.0)

    def _plan_to_range_edge(self, now_ns: int, status: LeadStatus, a_last: float,
                            est_age: float, odom_age: float) -> TickResult:
        """A tick without a track whose newest estimate reads beyond the range or as no
        lead: plan against the virtual lead of ``range_edge_lead`` at the range's edge,
        deterministic."""
        assert self._speed is not None
        rel = -self._speed[1] if self.params.range_edge_lead == 'standing' else 0.0
        edge = LeadState(now_ns, self.params.lead_range_max_m, rel, 0.0, 0.0, 0.0)
        try:
            res = self.mpc.solve_state(edge, 0.0, a_last, self._speed[1], self.set_speed_mps)
        except InputError as exc:
            self.rejected_inputs += 1
            return self._fallback(now_ns, TickStatus.BAD_INPUT, est_age, odom_age, str(exc))
        tick = TickStatus.SOLVED if res.ok else TickStatus.SOLVER_FALLBACK
        what = 'no lead' if status is LeadStatus.NO_LEAD else 'lead beyond the range'
        kind = 'a standing lead' if rel else 'a lead at the ego\'s speed'
        detail = (f'{what}: planning against {kind} at the '
                  f'{self.params.lead_range_max_m:g} m range edge') if res.ok else res.status
        accel, tick, detail = self._emergency(res, Estimate(edge.gap_m, 0.0), tick, detail)
        return TickResult(now_ns, accel, tick, res, est_age, odom_age, math.nan, math.nan,
                          detail, edge)

    def in_range(self, state: LeadState) -> bool:
        """Whether a lead state's gap lies inside the perception's range."""
        return state.gap_m <= self.params.lead_range_max_m

    def _decide_filter(self, now_ns: int, cur: tuple[int, Estimate], est_age: float,
                       odom_age: float) -> TickResult:
        """A tick with ``prediction: filter``."""
        filt = self.filter
        assert filt is not None and self._speed is not None
        self._fuse(now_ns)
        a_last = self._commands[-1][1] if self._commands else 0.0
        if filt.full is None:
            reading = self.read(cur[1])
            if reading is LeadStatus.IN_RANGE:
                return self._fallback(now_ns, TickStatus.NO_ESTIMATE, est_age, odom_age,
                                      'no estimate could be fused')
            return self._plan_to_range_edge(now_ns, reading, a_last, est_age, odom_age)
        try:
            at = max(now_ns, filt.full.stamp_ns)      # never predict backwards
            state = filt.state_at(at, self.ego_accel(filt.full.stamp_ns, at))
            speed = self._speed[1]
            delay = filt.params.delay_compensation_s
            if delay > 0:
                # plan from the state at which this command starts to act: the ego goes
                # on with the acceleration it has now (from the last odometry interval)
                accel_now = self.ego_accel(now_ns - int(0.1 * NS), now_ns)
                ahead = filt.predict_state(state, delay, accel_now)
                state = ahead
                speed = max(speed + accel_now * delay, 0.0)
            reference = min(self.set_speed_mps,
                            approach_speed_mps(self.mpc.params, state, speed))
            res = self.mpc.solve_state(state, filt.params.lead_accel_std_mps2, a_last,
                                       speed, reference)
        except InputError as exc:
            self.rejected_inputs += 1
            return self._fallback(now_ns, TickStatus.BAD_INPUT, est_age, odom_age, str(exc))
        status = TickStatus.SOLVED if res.ok else TickStatus.SOLVER_FALLBACK
        accel, status, detail = self._emergency(res, Estimate(state.gap_m, state.p_dd), status,
                                                res.status)
        return TickResult(now_ns, accel, status, res, est_age, odom_age, math.nan, math.nan,
                          detail, state)
