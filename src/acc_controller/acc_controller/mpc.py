"""The chance-constrained stochastic MPC of Prop. 3, solved as a QP with OSQP.

Decision vector x = [a_0 .. a_{N-1}, delta_1 .. delta_N]. Speeds, headway means and
relative-speed means are condensed as affine functions of a (Prop. 2,
:mod:`acc_controller.prediction`), so the Hessian P and the constraint matrix A are
constant: the problem is set up once and every solve only updates q, l and u, warm
started from the previous solution shifted by one step. What the plan starts from (p_k,
p'_k and the horizon's variances, a :class:`HorizonPrior`) comes from two estimates
(``prediction: paper`` or ``exact``) or from the lead-state filter (``filter``).

Cost: sum_i r1 a_i^2 + r2 (a_i - a_{i-1})^2 + sum_i q1 (v_i - v_s)^2 + q2 p'_i^2 + rho delta_i.
Rows of A: safety (p_i - T_s v_i + delta_i >= d_s + sqrt(2 s_i^2) erfinv(1 - 2 eps_i)),
speed limits, acceleration limits, delta >= 0 (``slack: priority`` changes bounds, not
rows; see :class:`StochasticMpc`). Bounds are clipped to +-:data:`OSQP_INFTY`; a problem
whose bounds cross (l > u, only from absurd inputs) is not sent to OSQP but falls back.

Fallback: if OSQP does not report ``solved`` the result carries ``outcome =
MpcStatus.FALLBACK`` (``status`` text ``'fallback:<osqp status>'``) and a constant
braking command: the ``fallback_accel_mps2`` parameter (default -2 m/s^2), or a_min
when the current mean headway is already inside d_s + T_s v; with ``slack: priority``
and a positive least slack S*, the hardest-braking plan instead. It is never NaN and never positive.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import StrEnum
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import osqp
import scipy.sparse as sp
from scipy.special import erfinv

from acc_controller.errors import InputError, ParameterError
from acc_controller.lead_filter import LeadState, horizon_variances
from acc_controller.params import MpcParams
from acc_controller.prediction import (
    Estimate,
    FloatArray,
    Prediction,
    check_estimate,
    exact_variances,
    predict,
    relative_speed,
    variance_recursion,
)

INF = np.inf


class MpcInput(NamedTuple):
    """Everything one MPC step needs (SI units)."""

    prev: Estimate                 # (p_{k-1}, s^2_{k-1}), one gap earlier
    cur: Estimate                  # (p_k, s^2_k)
    accel_prev_mps2: float         # a_{k-1}: last command (comfort term)
    speed_mps: float               # v_k
    set_speed_mps: float           # v_s
    gap_s: float | None = None     # time between the two estimates (default Dt)
    accel_prev_kinematic_mps2: float | None = None   # a_{k-1} in Prop. 2 (default: same)


class MpcStatus(StrEnum):
    """How an MPC step ended."""

    SOLVED = 'solved'        # the QP's solution (or the plan the safety bounds force)
    FALLBACK = 'fallback'    # the solver failed: a constant braking plan instead


@dataclass(frozen=True)
class MpcResult:
    """Outcome of one MPC step: the plan, its predictions and solver facts."""

    outcome: MpcStatus
    accel_mps2: tuple[float, ...]
    slack_m: tuple[float, ...]
    speed_mps: tuple[float, ...]
    headway_mean_m: tuple[float, ...]
    headway_var_m2: tuple[float, ...]
    rel_speed_mean_mps: tuple[float, ...]
    cost: float
    solve_time_us: float
    rel_speed_now_mps: float   # p'_k, the Prop. 2 relative speed the plan starts from
    solver_status: str = 'solved'   # OSQP's own status text

    @property
    def ok(self) -> bool:
        """True when the QP was solved (not a fallback)."""
        return self.outcome is MpcStatus.SOLVED

    @property
    def status(self) -> str:
        """The status as text: ``solved`` or ``fallback:<OSQP status>`` (what ``acc mpc
        solve`` prints and the diagnostics carry)."""
        return 'solved' if self.ok else f'fallback:{self.solver_status}'

    @property
    def command_mps2(self) -> float:
        """The first action a_k, to be applied now."""
        return self.accel_mps2[0]

    def as_dict(self) -> dict[str, object]:
        """JSON-ready dictionary (the ``acc mpc solve`` output)."""
        return {'status': self.status, 'accel_mps2': list(self.accel_mps2),
                'slack_m': list(self.slack_m), 'speed_mps': list(self.speed_mps),
                'headway_mean_m': list(self.headway_mean_m),
                'headway_var_m2': list(self.headway_var_m2),
                'rel_speed_mean_mps': list(self.rel_speed_mean_mps), 'cost': self.cost,
                'solve_time_us': self.solve_time_us, 'rel_speed_now_mps': self.rel_speed_now_mps}


def fallback_accel(params: MpcParams, headway_m: float, speed_mps: float) -> float:
    """The documented fallback command: a_min when the mean headway is already inside
    d_s + T_s v, else ``fallback_accel_mps2``."""
    if headway_m < params.stop_distance_m + params.time_headway_s * speed_mps:
        return params.accel_min_mps2
    return params.fallback_accel_mps2


def approach_speed_mps(params: MpcParams, state: LeadState, speed_mps: float) -> float:
    """The comfortable-approach cap on the speed reference [m/s] (``approach_decel_mps2``
    b > 0; +inf when it is 0).

    The gap one may plan on is its first-step chance-constraint quantile, g = d -
    sqrt(2 P_dd) erfinv(1 - 2 eps_1); the ego can still come down to the lead's speed
    v_l = v + r at deceleration b before g shrinks to the following distance d_s + T_s v_l
    if it is no faster than v_l + sqrt(2 b (g - d_s - T_s v_l)). Tracking this instead
    of v_s above it starts the approach where b suffices rather than where the
    horizon first sees the constraint (for a constant lead, following the cap exactly
    decelerates at b). It is a reference, not a constraint: the chance constraint stays
    what enforces the gap."""
    b = params.approach_decel_mps2
    if b <= 0.0:
        return INF
    eps = params.epsilon[0]
    z = max(0.0, math.sqrt(2.0) * float(erfinv(1.0 - 2.0 * eps))) if eps < 1.0 else 0.0
    gap_low = state.gap_m - z * math.sqrt(max(state.p_dd, 0.0))
    lead = max(speed_mps + state.rel_speed_mps, 0.0)
    room = gap_low - params.stop_distance_m - params.time_headway_s * lead
    return lead + math.sqrt(2.0 * b * max(room, 0.0))


def safety_margins(params: MpcParams, var_p: FloatArray) -> FloatArray:
    """sqrt(2 s_i^2) erfinv(1 - 2 eps_i) per step; -inf where eps_i = 1 (no constraint)."""
    out = np.empty(params.horizon_steps)
    for i, (eps, var) in enumerate(zip(params.epsilon, var_p, strict=True)):
        out[i] = -INF if eps >= 1.0 else math.sqrt(2.0 * var) * float(erfinv(1.0 - 2.0 * eps))
    return out


OSQP_INFTY = 1e30
"""OSQP's infinity: a bound at or beyond it is treated as absent."""

ADAPTIVE_RHO_INTERVAL = 50
"""``slack: priority``: OSQP iterations between adaptations of its step size rho (osqp
1.x's own default, pinned here: adaptation by iteration count, so runs are
deterministic)."""


class _Osqp:
    """One OSQP workspace behind OSQP's public API (update, warm_start, solve).

    osqp 1.x also keeps its compiled solver as the private ``OSQP._solver``; calling it
    directly saved about 35 % of a whole tick here (build + update + solve), not the half
    that would justify depending on a private attribute, so only the public calls are used.
    """

    def __init__(self, P: sp.csc_matrix, A: sp.csc_matrix, settings: dict[str, object]) -> None:
        n, m = P.shape[0], A.shape[0]
        self.api = osqp.OSQP()
        self.api.setup(P, np.zeros(n), A, np.full(m, -OSQP_INFTY), np.full(m, OSQP_INFTY),
                       **settings)

    def update(self, q: FloatArray, lower: FloatArray, upper: FloatArray) -> None:
        """Replace the vectors (bounds already clipped to +-OSQP_INFTY)."""
        self.api.update(q=q, l=lower, u=upper)

    def warm_start(self, x: FloatArray, y: FloatArray) -> None:
        """Start the next solve from (x, y)."""
        self.api.warm_start(x=x, y=y)

    def solve(self) -> tuple[str, FloatArray, FloatArray, float]:
        """Solve; return (status, x, y, objective)."""
        res = self.api.solve(raise_error=False)
        return str(res.info.status), res.x, res.y, res.info.obj_val


def _block_shift(blocks: int, n: int) -> npt.NDArray[np.intp]:
    """Indices that shift each of ``blocks`` consecutive length-n blocks one step
    earlier, repeating its last entry."""
    one = np.minimum(np.arange(1, n + 1), n - 1)
    return np.concatenate([b * n + one for b in range(blocks)])


class HorizonPrior(NamedTuple):
    """Where a plan starts and how uncertain its horizon is, whatever estimated it.

    ``gap_m`` p_k and ``rel_speed_mps`` p'_k are the means now; ``var_p`` and ``var_rel``
    (N,) the marginal variances of headway and relative speed at steps 1..N [m^2,
    (m/s)^2], and ``var_rel_now`` that of p'_k."""

    gap_m: float
    rel_speed_mps: float
    var_rel_now: float
    var_p: FloatArray
    var_rel: FloatArray


class StochasticMpc:
    """Prop. 3's QP with a persistent OSQP workspace.

    Solver settings (chosen on random states with ``acc bench`` and a grid over
    OSQP's settings): no Ruiz scaling (P and A are small and already well scaled;
    scaling doubled the iteration count and its tail), rho 10 (fixed for ``slack:
    paper``; for ``priority``, whose second stage fixes actions, the starting value,
    adapted every :data:`ADAPTIVE_RHO_INTERVAL` iterations), no over-relaxation (alpha
    1), termination checked every 10 iterations, tolerance ``solver_eps`` (1e-6), then solution
    polishing, which recovers the active-set solution (first action within about 3e-6
    of Clarabel at tight tolerances); without polishing it would still be within about
    6e-5.

    ``slack: priority`` (the ``safe`` profile) solves lexicographically. The first stage,
    the least slack any admissible plan can reach, has a closed form: every entry of the
    safety rows' map Fp - T_s Fv is < 0 (braking earlier never shortens a later
    headway), so the plan g that brakes as hard as the acceleration and speed limits
    allow reaches the least slack of every step at once, need_i = max(0, l_i - (A_s g)_i),
    and their sum S* is the least total slack (:meth:`minimal_slack`; a test checks it
    against an LP solver). Where S* > 0, let i* be the last step with need_i > 0: the
    headway of step i* is strictly decreasing in each of a_0 .. a_{i*-1}, and g is the
    unique plan that maximises it, so every least-slack plan shares g's first i* actions.
    The second stage is this same QP with those actions fixed at g, each step's safety
    bound lowered by its least slack need_i (and by ``priority_tolerance_m`` more where
    need_i > 0, so that g lies strictly inside) and no further slack allowed: the
    paper's cost is minimised only among the plans that are as safe as possible. Where
    the hard chance-constrained problem is feasible, S* = 0 and the plan is the hard
    problem's; where it is not, the plan brakes as hard as the violation demands. (One
    row sum(delta) <= S* + tol says the same but leaves OSQP a thin feasible set on which
    it often needed thousands of iterations.)
    """

    def __init__(self, params: MpcParams | None = None) -> None:
        """Assemble P and A once (fixed sparsity) and set OSQP up."""
        self.params = p = params or MpcParams()
        n = p.horizon_steps
        dummy = predict(Estimate(0.0, 0.0), Estimate(0.0, 0.0), accel_prev_mps2=0.0,
                        speed_mps=0.0, horizon_steps=n, step_s=p.step_s)
        self._Fv, self._Fp, self._Fr = dummy.Fv, dummy.Fp, dummy.Fr
        self._F_all = np.vstack([self._Fv, self._Fp, self._Fr])
        diff = np.eye(n) - np.eye(n, k=-1)           # rows: a_i - a_{i-1} (a_{-1} in q)
        haa = 2.0 * (p.r1 * np.eye(n) + p.r2 * diff.T @ diff + p.q1 * self._Fv.T @ self._Fv
                     + p.q2 * self._Fr.T @ self._Fr)
        self._P = sp.block_diag([sp.csc_matrix(np.triu(haa)), sp.csc_matrix((n, n))],
                                format='csc')
        eye = np.eye(n)
        zeros = np.zeros((n, n))
        self._safety = self._Fp - p.time_headway_s * self._Fv   # margin map of the plan
        if (self._safety > 1e-12).any():
            raise ParameterError('internal: the safety rows must not grow with acceleration')
        self.priority = p.slack == 'priority'
        self._A = sp.csc_matrix(np.vstack([np.hstack([self._safety, eye]),
                                           np.hstack([self._Fv, zeros]),
                                           np.hstack([eye, zeros]), np.hstack([zeros, eye])]))
        self._n = n
        self._settings: dict[str, object] = dict(
            verbose=False, eps_abs=p.solver_eps, eps_rel=p.solver_eps,
            max_iter=p.solver_max_iter, polishing=True, warm_starting=True, scaling=0,
            check_termination=10, rho=10.0, alpha=1.0, adaptive_rho=False)
        if self.priority:
            # rho 10 is sized for the usual solve. When the least-slack stage fixes a_0
            # (l = u on its row), some second stages with rho fixed at 10 ran to
            # max_iter and were retried cold; adapted (it grows by orders of magnitude
            # on those), rho converges on them in a few hundred iterations. The adapted
            # rho stays in the workspace from one solve to the next, as the iterate
            # does, until a rebuild: a plan depends on the inputs before it, the same
            # way for the same sequence
            self._settings.update(adaptive_rho=True,
                                  adaptive_rho_interval=ADAPTIVE_RHO_INTERVAL)
        self._solver = _Osqp(self._P, self._A, self._settings)
        self.rebuilds = 0
        self._warm: tuple[FloatArray, FloatArray] | None = None
        self.last_build_us = math.nan
        self.last_minimal_slack_m = math.nan
        self.cold_retries = 0
        self.standstill_brakes = 0
        self.last_forced_steps = 0
        self._P_full = self._P.toarray() + np.triu(self._P.toarray(), 1).T
        # constant pieces of q, l, u (the state enters only through a few scalars)
        self._steps = np.arange(1, n + 1, dtype=float)
        self._brake_reach = p.accel_min_mps2 * p.step_s * self._steps   # v_k - v_0 at a_min
        self._shift = _block_shift(2, n)
        self._shift_y = _block_shift(4, n)
        self._qv = 2.0 * p.q1 * self._Fv.T @ np.ones(n)       # times (v_k - v_s)
        self._qr = 2.0 * p.q2 * self._Fr.T @ np.ones(n)       # times p'_k
        self._qa = np.concatenate([np.zeros(n), p.rho * np.ones(n)])
        self._erfinv = np.array([0.0 if e >= 1.0 else float(erfinv(1.0 - 2.0 * e))
                                 for e in p.epsilon])
        self._unconstrained = np.flatnonzero(np.array(p.epsilon) >= 1.0)   # eps_i = 1
        self._lower = np.concatenate([np.zeros(n), np.zeros(n), p.accel_min_mps2 * np.ones(n),
                                      np.zeros(n)])
        self._upper = np.concatenate([OSQP_INFTY * np.ones(n), np.zeros(n),
                                      p.accel_max_mps2 * np.ones(n), OSQP_INFTY * np.ones(n)])

    def reset(self) -> None:
        """Forget the warm start (e.g. after a fallback or a scenario restart). An
        adapted rho (``slack: priority``) is kept: only a rebuild of the workspace
        starts it from 10 again."""
        self._warm = None

    def _check(self, inp: MpcInput) -> float:
        """Validate the inputs; return a_{k-1} for Prop. 2."""
        check_estimate(inp.prev, 'previous estimate')
        check_estimate(inp.cur, 'current estimate')
        a_kin = inp.accel_prev_mps2 if inp.accel_prev_kinematic_mps2 is None \
            else inp.accel_prev_kinematic_mps2
        if not math.isfinite(a_kin):
            raise InputError(f'a_{{k-1}} is not finite: {a_kin}')
        return a_kin     # the estimate gap is checked by prediction.relative_speed

    def _check_ego(self, accel_prev_mps2: float, speed_mps: float, set_speed_mps: float) -> None:
        for name, val in (('set_speed_mps', set_speed_mps), ('speed_mps', speed_mps),
                          ('accel_prev_mps2', accel_prev_mps2)):
            if not math.isfinite(val):
                raise InputError(f'{name} is not finite: {val}')
        if speed_mps < 0:
            raise InputError(f'speed_mps must be >= 0, got {speed_mps}')

    def prior_from_input(self, inp: MpcInput) -> HorizonPrior:
        """The two-point prior of ``inp``: Prop. 2 (``prediction: paper``) or its exact
        variance (``exact``).

        Raises:
            InputError: on NaN/inf inputs or negative variances, or with
                ``prediction: filter``, which needs a lead state (:meth:`solve_state`).
        """
        p, n = self.params, self._n
        self._check_ego(inp.accel_prev_mps2, inp.speed_mps, inp.set_speed_mps)
        a_kin = self._check(inp)
        gap = inp.gap_s if inp.gap_s is not None else p.step_s
        rel_k, var_rel_k = relative_speed(inp.prev, inp.cur, a_kin, gap)
        if p.prediction == 'paper':
            var_p, var_rel = variance_recursion(inp.cur.var_m2, var_rel_k, n, p.step_s)
        elif p.prediction == 'exact':
            var_p, var_rel = exact_variances(inp.prev, inp.cur, gap, n, p.step_s)
        else:
            raise InputError('prediction: filter needs a lead state (solve_state), not '
                             'two estimates')
        return HorizonPrior(inp.cur.mean_m, rel_k, var_rel_k, np.array(var_p),
                            np.array(var_rel))

    def prior_from_state(self, state: LeadState, accel_std_mps2: float) -> HorizonPrior:
        """The prior of a lead-filter state: its means, and its covariance propagated
        exactly over the horizon with the lead's acceleration as process noise.

        Raises:
            InputError: for a non-finite state or a negative variance.
        """
        vals = (state.gap_m, state.rel_speed_mps, state.p_dd, state.p_dr, state.p_rr)
        if not all(math.isfinite(v) for v in vals) or state.p_dd < 0 or state.p_rr < 0:
            raise InputError(f'lead state is not finite or has a negative variance: {state}')
        var_p, var_rel = horizon_variances(state, self._n, self.params.step_s,
                                           accel_std_mps2)
        return HorizonPrior(state.gap_m, state.rel_speed_mps, state.p_rr, np.array(var_p),
                            np.array(var_rel))

    def build(self, inp: MpcInput) -> tuple[FloatArray, FloatArray, FloatArray, Prediction]:
        """Return (q, l, u, prediction) of the QP for ``inp`` (two-point prior). Absent
        bounds are +-:data:`OSQP_INFTY`; with ``slack: priority`` the solve then bounds
        the slacks and fixes the forced actions (:meth:`priority_bounds`).

        Raises:
            InputError: on NaN/inf inputs or negative variances.
        """
        return self.build_prior(self.prior_from_input(inp), inp.accel_prev_mps2,
                                inp.speed_mps, inp.set_speed_mps)

    def build_prior(self, prior: HorizonPrior, accel_prev_mps2: float, speed_mps: float,
                    set_speed_mps: float
                    ) -> tuple[FloatArray, FloatArray, FloatArray, Prediction]:
        """(q, l, u, prediction) for a prior (the fast path: the constant maps were built
        once; only the offsets and variances are new)."""
        p, n = self.params, self._n
        dt = p.step_s
        rel_k = prior.rel_speed_mps
        var_arr = prior.var_p
        v0 = np.full(n, speed_mps)
        p0 = prior.gap_m + (rel_k * dt) * self._steps
        pred = Prediction(v0, self._Fv, p0, self._Fp, np.full(n, rel_k), self._Fr, var_arr,
                          prior.var_rel, rel_k, prior.var_rel_now)
        q = self._qa.copy()
        q[:n] = self._qv * (speed_mps - set_speed_mps) + self._qr * rel_k
        q[0] -= 2.0 * p.r2 * accel_prev_mps2
        lower, upper = self._lower.copy(), self._upper.copy()
        lower[:n] = np.sqrt(2.0 * var_arr) * self._erfinv + (
            p.stop_distance_m + p.time_headway_s * speed_mps) - p0
        if self._unconstrained.size:
            lower[self._unconstrained] = -OSQP_INFTY
        lower[n:2 * n] = p.speed_min_mps - speed_mps
        if self.priority:
            # slack: priority (the safe profile) keeps the QP feasible for any accepted
            # input: v_k <= v_max, but never tighter than full braking from the current
            # speed meets, so above v_max (odometry is accepted up to 100 m/s) it brakes
            # back. The paper's form keeps the hard bound (infeasible: the fallback)
            upper[n:2 * n] = (np.maximum(p.speed_max_mps, speed_mps + self._brake_reach)
                              - speed_mps)
        else:
            upper[n:2 * n] = p.speed_max_mps - speed_mps
        np.clip(lower, -OSQP_INFTY, OSQP_INFTY, out=lower)
        np.clip(upper, -OSQP_INFTY, OSQP_INFTY, out=upper)
        return q, lower, upper, pred

    def hardest_braking(self, speed_mps: float) -> FloatArray:
        """The plan that brakes as hard as a_min and v_min allow, step by step (never
        positive: below v_min it holds 0 and the speed rows make the QP infeasible)."""
        p = self.params
        a = np.empty(self._n)
        v = speed_mps
        for i in range(self._n):
            a[i] = min(0.0, max(p.accel_min_mps2, (p.speed_min_mps - v) / p.step_s))
            v += a[i] * p.step_s
        return a

    def least_slack(self, safety_lower: FloatArray, speed_mps: float
                    ) -> tuple[FloatArray, FloatArray]:
        """(need, g): each step's least slack need_i and the hardest-braking plan g that
        reaches all of them, for the safety rows' lower bounds ``safety_lower`` (rows
        A_s a + delta >= l_s; rows at -:data:`OSQP_INFTY` are absent)."""
        g = self.hardest_braking(speed_mps)
        need = safety_lower - self._safety @ g
        need[safety_lower <= -OSQP_INFTY] = 0.0
        return np.maximum(need, 0.0), g

    def minimal_slack(self, safety_lower: FloatArray, speed_mps: float) -> float:
        """S*: the least total slack of any admissible plan (see :meth:`least_slack`)."""
        return float(self.least_slack(safety_lower, speed_mps)[0].sum())

    def priority_bounds(self, lower: FloatArray, upper: FloatArray, speed_mps: float) -> float:
        """Turn the QP's bounds (l, u from :meth:`build_prior`) into the second stage's,
        in place, and return S*.

        Each safety row's bound drops by that step's least slack need_i (plus the
        tolerance where need_i > 0, so the hardest-braking plan is strictly inside), the
        slack variables are pinned to 0 by their own rows, and the actions before the
        last violated step are fixed at the hardest-braking plan. The plan's slack is
        then read off as max(0, l_i - (A_s a)_i) against the original bounds."""
        n, tol = self._n, self.params.priority_tolerance_m
        need, g = self.least_slack(lower[:n], speed_mps)
        violated = np.flatnonzero(need > 0.0)
        lower[violated] -= need[violated] + tol
        upper[3 * n:] = 0.0
        forced = int(violated[-1]) + 1 if violated.size else 0     # a_0 .. a_{i*-1}
        lower[2 * n:2 * n + forced] = g[:forced]
        upper[2 * n:2 * n + forced] = g[:forced]
        self.last_forced_steps = forced
        return float(need.sum())

    def plan_slack(self, a: FloatArray, safety_lower: FloatArray) -> tuple[float, ...]:
        """Each step's violation of its chance constraint by plan ``a`` [m]."""
        slack = np.maximum(safety_lower - self._safety @ a, 0.0)
        slack[safety_lower <= -OSQP_INFTY] = 0.0
        return tuple(slack.tolist())

    def solve(self, inp: MpcInput) -> MpcResult:
        """Solve one step from two estimates; never raises for solver trouble (see the
        fallback above).

        Raises:
            InputError: on NaN/inf inputs or negative variances.
        """
        t_build = time.perf_counter()
        prior = self.prior_from_input(inp)
        return self.solve_prior(prior, inp.accel_prev_mps2, inp.speed_mps, inp.set_speed_mps,
                                t_build=t_build)

    def solve_state(self, state: LeadState, accel_std_mps2: float, accel_prev_mps2: float,
                    speed_mps: float, set_speed_mps: float) -> MpcResult:
        """Solve one step from a lead-filter state (``prediction: filter``).

        Raises:
            InputError: on NaN/inf inputs or negative variances.
        """
        t_build = time.perf_counter()
        self._check_ego(accel_prev_mps2, speed_mps, set_speed_mps)
        prior = self.prior_from_state(state, accel_std_mps2)
        return self.solve_prior(prior, accel_prev_mps2, speed_mps, set_speed_mps,
                                t_build=t_build)

    def solve_prior(self, prior: HorizonPrior, accel_prev_mps2: float, speed_mps: float,
                    set_speed_mps: float, *, t_build: float | None = None) -> MpcResult:
        """Solve one step for a prior.

        ``solve_time_us`` is the solver part: the first stage (priority), update of
        q/l/u, warm start, solve and reading the solution; ``last_build_us`` the
        condensation before it.
        """
        p, n = self.params, self._n
        t_build = time.perf_counter() if t_build is None else t_build
        self.last_minimal_slack_m = math.nan
        self._check_ego(accel_prev_mps2, speed_mps, set_speed_mps)
        q, lower, upper, pred = self.build_prior(prior, accel_prev_mps2, speed_mps,
                                                 set_speed_mps)
        t0 = time.perf_counter()
        self.last_build_us = (t0 - t_build) * 1e6
        solver = self._solver
        if (lower > upper).any():       # only from absurd inputs: never sent to OSQP
            self.reset()
            return self._fallback(prior, speed_mps, pred, 'bounds cross',
                                  (time.perf_counter() - t0) * 1e6)
        safety_lower = lower[:n].copy()
        if self.priority:
            forced_before = self.last_forced_steps
            self.last_minimal_slack_m = self.priority_bounds(lower, upper, speed_mps)
            if self.last_forced_steps != forced_before:
                # other actions fixed: the old iterate is a poor start, so start from zero
                self._warm = (np.zeros(2 * n), np.zeros(4 * n))
            if lower[3 * n - 1] == upper[3 * n - 1]:    # every action forced: nothing to solve
                self.reset()
                forced = lower[2 * n:3 * n]
                speeds = self._Fv @ forced        # the speed rows: is the plan admissible?
                if ((speeds < lower[n:2 * n] - 1e-9) | (speeds > upper[n:2 * n] + 1e-9)).any():
                    return self._fallback(prior, speed_mps, pred, 'primal infeasible',
                                          (time.perf_counter() - t0) * 1e6)
                return self._forced_result(accel_prev_mps2, speed_mps, set_speed_mps, pred,
                                           q, safety_lower, forced, t0)
        solver.update(q, lower, upper)
        warm = self._warm
        if warm is not None:
            solver.warm_start(*warm)
        status, x, y, obj = solver.solve()
        if status != 'solved' and warm is not None and self.priority and warm[0].any():
            # a second stage whose forced actions changed can stall from the old iterate;
            # from zero it converges (counted in cold_retries)
            self.cold_retries += 1
            solver.warm_start(np.zeros(2 * n), np.zeros(4 * n))
            status, x, y, obj = solver.solve()
        elapsed_us = (time.perf_counter() - t0) * 1e6
        if status != 'solved' or x is None or not np.isfinite(x).all():
            # the workspace's iterate may be poisoned (a huge input leaves OSQP unable to
            # converge on the valid ones after it): set it up anew, not just the warm start
            self.reset()
            self._solver = _Osqp(self._P, self._A, self._settings)
            self.rebuilds += 1
            return self._fallback(prior, speed_mps, pred, status, elapsed_us)
        # next step's warm start: this plan and its multipliers shifted one step (the
        # last entry of each block repeated), prepared now, off the next solve's path
        self._warm = (x[self._shift], y[self._shift_y])
        a = np.minimum(np.maximum(x[:n], p.accel_min_mps2), p.accel_max_mps2)
        slack = self.plan_slack(a, safety_lower) if self.priority \
            else tuple(max(d, 0.0) for d in x[n:].tolist())
        if self.priority:
            self._brake_to_standstill(a, speed_mps)
        if self.priority:     # the cost with the plan's own slack, as in the paper's form
            obj += p.rho * sum(slack)
        return self._result(MpcStatus.SOLVED, a, slack, pred,
                            float(obj) + self._constant_cost(accel_prev_mps2, speed_mps,
                                                             set_speed_mps, pred),
                            elapsed_us)

    def _brake_to_standstill(self, a: FloatArray, speed_mps: float) -> None:
        """Where the constraint is violated (S* > 0) and the plan brakes to v_min within
        its first step, command a_min now (in place).

        The model steps the speed in Dt = 1 s, so its row v_1 >= v_min caps the first
        braking at (v_min - v_k) / Dt: -5 m/s^2 from 5 m/s. Replanned every 0.5 s that
        cap shrinks with the speed and the ego never brakes fully, though a vehicle
        simply stops and stands at 0 (measured: collisions behind stopped leads in the
        WLTC windows that full braking avoids). Braking harder only shortens every
        later travel, so this never lowers a headway."""
        p = self.params
        if self.last_minimal_slack_m > 0 and a[0] < 0 and \
                speed_mps + a[0] * p.step_s <= p.speed_min_mps + 1e-6:
            a[0] = p.accel_min_mps2
            self.standstill_brakes += 1

    def _forced_result(self, accel_prev_mps2: float, speed_mps: float, set_speed_mps: float,
                       pred: Prediction, q: FloatArray, safety_lower: FloatArray,
                       a: FloatArray, t0: float) -> MpcResult:
        """The result when the least-slack stage leaves no freedom: the whole plan is
        the hardest-braking one, its slacks the least ones."""
        a = a.copy()
        slack = self.plan_slack(a, safety_lower)
        self._brake_to_standstill(a, speed_mps)
        x = np.concatenate([a, slack])
        obj = float(0.5 * x @ self._P_full @ x + q @ x)
        cost = obj + self._constant_cost(accel_prev_mps2, speed_mps, set_speed_mps, pred)
        return self._result(MpcStatus.SOLVED, a, slack, pred, cost,
                            (time.perf_counter() - t0) * 1e6)

    def _result(self, outcome: MpcStatus, a: FloatArray, slack: tuple[float, ...],
                pred: Prediction, cost: float, elapsed_us: float,
                solver_status: str = 'solved') -> MpcResult:
        """The result for plan ``a``, with the predicted means it leads to."""
        n = self._n
        means = (np.concatenate([pred.v0, pred.p0, pred.r0]) + self._F_all @ a).tolist()
        return MpcResult(outcome, tuple(a.tolist()), slack, tuple(means[:n]),
                         tuple(means[n:2 * n]), tuple(pred.var_p.tolist()),
                         tuple(means[2 * n:]), cost, elapsed_us, pred.rel_k, solver_status)

    def _constant_cost(self, accel_prev_mps2: float, speed_mps: float, set_speed_mps: float,
                       pred: Prediction) -> float:
        """Cost terms that do not depend on x, so ``cost`` is the full objective value."""
        p = self.params
        n = self._n    # v0 and r0 are constant vectors (v_k and p'_k)
        err = speed_mps - set_speed_mps
        return (p.r2 * accel_prev_mps2 * accel_prev_mps2 + n * p.q1 * err * err
                + n * p.q2 * pred.rel_k * pred.rel_k)

    def _fallback(self, prior: HorizonPrior, speed_mps: float, pred: Prediction, status: str,
                  elapsed_us: float) -> MpcResult:
        p, n = self.params, self._n
        if self.priority and self.last_minimal_slack_m > 0:
            a = self.hardest_braking(speed_mps)    # the least-slack plan: safety first
        else:
            a = np.full(n, fallback_accel(p, prior.gap_m, speed_mps))
        return self._result(MpcStatus.FALLBACK, a, (0.0,) * n, pred, math.nan, elapsed_us,
                            solver_status=status)
