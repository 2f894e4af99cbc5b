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

import functools
import math
import time
from collections.abc import Sequence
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


@functools.lru_cache(maxsize=64)
def risk_quantile(eps: float) -> float:
    """erfinv(1 - 2 eps), the chance constraint's quantile factor for risk ``eps`` (< 1),
    computed once per value: scipy's ufunc call on one float cost a few microseconds of
    each tick."""
    return float(erfinv(1.0 - 2.0 * eps))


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
    z = max(0.0, math.sqrt(2.0) * risk_quantile(eps)) if eps < 1.0 else 0.0
    gap_low = state.gap_m - z * math.sqrt(max(state.p_dd, 0.0))
    lead = max(speed_mps + state.rel_speed_mps, 0.0)
    room = gap_low - params.stop_distance_m - params.time_headway_s * lead
    return lead + math.sqrt(2.0 * b * max(room, 0.0))


def safety_margins(params: MpcParams, var_p: FloatArray) -> FloatArray:
    """sqrt(2 s_i^2) erfinv(1 - 2 eps_i) per step; -inf where eps_i = 1 (no constraint)."""
    out = np.empty(params.horizon_steps)
    for i, (eps, var) in enumerate(zip(params.epsilon, var_p, strict=True)):
        out[i] = -INF if eps >= 1.0 else math.sqrt(2.0 * var) * risk_quantile(eps)
    return out


OSQP_INFTY = 1e30
"""OSQP's infinity: a bound at or beyond it is treated as absent."""

ADAPTIVE_RHO_INTERVAL = 50
"""``slack: priority``: OSQP iterations between adaptations of its step size rho (osqp
1.x's own default, pinned here: adaptation by iteration count, so runs are
deterministic)."""


DIRECT_OSQP_VERSIONS = ('1.1.3',)
"""osqp releases whose compiled workspace (``OSQP._solver``) :class:`_Osqp` drives
directly; requirements.txt pins the first, and a test fails when the installed one is
not listed here."""


_OSQP_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
_OSQP_NON_CVX = int(osqp.SolverStatus.OSQP_NON_CVX)


class _Osqp:
    """One OSQP workspace: set up through osqp's public API, then updated and solved.

    The public wrapper's ``update`` and ``solve`` spend more time than the C solve itself
    on this 6-variable QP: each update looks its algebra module up through importlib
    and OSQP's infinity up twice, clips bounds we have already clipped, and copies every info field
    into a namespace. For the osqp releases in :data:`DIRECT_OSQP_VERSIONS` the same
    three calls go straight to the compiled workspace the wrapper holds (``direct``),
    which is what the wrapper itself ends up calling. With any other release, or if that
    object lacks one of them, the public calls are used (``direct`` is False); a test
    checks both give the same solutions. ``acc bench`` times a whole tick both ways.
    """

    def __init__(self, P: sp.csc_matrix, A: sp.csc_matrix, settings: dict[str, object],
                 *, direct: bool = True) -> None:
        n, m = P.shape[0], A.shape[0]
        self.api = osqp.OSQP()
        self.api.setup(P, np.zeros(n), A, np.full(m, -OSQP_INFTY), np.full(m, OSQP_INFTY),
                       **settings)
        ext = getattr(self.api, '_solver', None)
        self._ext = ext if direct and osqp.__version__ in DIRECT_OSQP_VERSIONS and all(
            hasattr(ext, name) for name in ('update_data_vec', 'warm_start', 'solve',
                                            'info', 'solution')) else None

    @property
    def direct(self) -> bool:
        """Whether the compiled workspace is driven directly."""
        return self._ext is not None

    def update(self, q: Sequence[float], lower: Sequence[float], upper: Sequence[float]
               ) -> None:
        """Replace the vectors (bounds already clipped to +-OSQP_INFTY; lists or
        arrays, converted to float64 either way)."""
        if self._ext is not None:
            self._ext.update_data_vec(q, lower, upper)
        else:
            self.api.update(q=q, l=lower, u=upper)

    def warm_start(self, x: FloatArray, y: FloatArray) -> None:
        """Start the next solve from (x, y)."""
        if self._ext is not None:
            self._ext.warm_start(x, y)
        else:
            self.api.warm_start(x=x, y=y)

    def solve(self) -> tuple[str, FloatArray, FloatArray, float]:
        """Solve; return (status, x, y, objective)."""
        ext = self._ext
        if ext is None:
            res = self.api.solve(raise_error=False)
            return str(res.info.status), res.x, res.y, res.info.obj_val
        ext.solve()
        info, sol = ext.info, ext.solution
        status_val = info.status_val
        if status_val == _OSQP_SOLVED:
            return 'solved', sol.x, sol.y, info.obj_val
        obj = math.nan if status_val == _OSQP_NON_CVX else info.obj_val
        return str(info.status), sol.x, sol.y, obj


def _block_shift(blocks: int, n: int) -> npt.NDArray[np.intp]:
    """Indices that shift each of ``blocks`` consecutive length-n blocks one step
    earlier, repeating its last entry."""
    one = np.minimum(np.arange(1, n + 1), n - 1)
    return np.concatenate([b * n + one for b in range(blocks)])


class HorizonPrior(NamedTuple):
    """Where a plan starts and how uncertain its horizon is, whatever estimated it.

    ``gap_m`` p_k and ``rel_speed_mps`` p'_k are the means now; ``var_p`` and ``var_rel``
    (N values) the marginal variances of headway and relative speed at steps 1..N [m^2,
    (m/s)^2], and ``var_rel_now`` that of p'_k."""

    gap_m: float
    rel_speed_mps: float
    var_rel_now: float
    var_p: tuple[float, ...]
    var_rel: tuple[float, ...]


class _Vectors(NamedTuple):
    """The QP's vectors for one solve as Python floats, with the mean headways p0 (N)
    of a plan of zero accelerations."""

    q: list[float]
    lower: list[float]
    upper: list[float]
    p0: list[float]


def _clip_inf(value: float) -> float:
    """``value`` within +-:data:`OSQP_INFTY` (NaN stays NaN, as with ``np.clip``)."""
    return min(max(value, -OSQP_INFTY), OSQP_INFTY)


def _total(values: list[float]) -> float:
    """The sum of ``values`` in the order NumPy's sum takes (left to right below 8
    terms, pairwise from 8), so a least slack S* is the array form's to the bit for any
    horizon, and the same on every Python (3.12's ``sum()`` compensates)."""
    if len(values) >= 8:
        return float(np.sum(values))
    total = values[0] if values else 0.0
    for value in values[1:]:
        total += value
    return total


def _positive_part(value: float) -> float:
    """max(value, 0) as ``np.maximum(value, 0.0)`` gives it: +0.0 for -0.0, NaN for NaN."""
    return value if value > 0.0 or value != value else 0.0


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
        # Constant pieces of q, l, u (the state enters only through a few scalars), as
        # Python floats: per solve the vectors are built by scalar loops, since on N = 3
        # NumPy's per-call overhead cost more than the arithmetic. Each entry is the
        # same IEEE operation in the same order as in the array form it replaced (the
        # matrix products stay NumPy's), so the vectors are the same to the bit; tests
        # compare them with the array form and replay recorded solves
        self._steps = [float(k) for k in range(1, n + 1)]
        self._brake_reach = [p.accel_min_mps2 * p.step_s * k for k in self._steps]  # at a_min
        self._shift = _block_shift(2, n)
        self._shift_y = _block_shift(4, n)
        self._qv = (2.0 * p.q1 * self._Fv.T @ np.ones(n)).tolist()    # times (v_k - v_s)
        self._qr = (2.0 * p.q2 * self._Fr.T @ np.ones(n)).tolist()    # times p'_k
        self._q_slack = [p.rho] * n
        # erfinv(1 - 2 eps_i) per step; None where eps_i = 1 (no constraint)
        self._erfinv = [None if e >= 1.0 else risk_quantile(e) for e in p.epsilon]
        self._action_lower = [_clip_inf(float(p.accel_min_mps2))] * n
        self._action_upper = [_clip_inf(float(p.accel_max_mps2))] * n

    def use_public_osqp(self) -> None:
        """Drive OSQP through its public wrapper only, from a fresh workspace: the
        baseline of ``acc bench``'s ``*_public_osqp`` ticks, and of the test that both
        ways give the same plans."""
        self._solver = _Osqp(self._P, self._A, self._settings, direct=False)
        self._warm = None

    @property
    def direct_osqp(self) -> bool:
        """Whether the OSQP workspace is driven directly (see :class:`_Osqp`)."""
        return self._solver.direct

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
        return HorizonPrior(inp.cur.mean_m, rel_k, var_rel_k, tuple(var_p), tuple(var_rel))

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
        return HorizonPrior(state.gap_m, state.rel_speed_mps, state.p_rr, tuple(var_p),
                            tuple(var_rel))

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
        """(q, l, u, prediction) for a prior, as arrays (the solve itself uses
        :meth:`_vectors`, the same values as Python floats)."""
        n = self._n
        vec = self._vectors(prior, accel_prev_mps2, speed_mps, set_speed_mps)
        rel_k = prior.rel_speed_mps
        pred = Prediction(np.full(n, speed_mps), self._Fv, np.array(vec.p0), self._Fp,
                          np.full(n, rel_k), self._Fr, np.array(prior.var_p),
                          np.array(prior.var_rel), rel_k, prior.var_rel_now)
        return np.array(vec.q), np.array(vec.lower), np.array(vec.upper), pred

    def _vectors(self, prior: HorizonPrior, accel_prev_mps2: float, speed_mps: float,
                 set_speed_mps: float) -> _Vectors:
        """q, l, u and p0 for a prior: the constant maps were built once, only the
        offsets and variances are new. Absent bounds are +-:data:`OSQP_INFTY`."""
        p = self.params
        rel_k = prior.rel_speed_mps
        travel = rel_k * p.step_s
        p0 = [prior.gap_m + travel * k for k in self._steps]
        err = speed_mps - set_speed_mps
        q = [qv * err + qr * rel_k for qv, qr in zip(self._qv, self._qr, strict=True)]
        q[0] -= 2.0 * p.r2 * accel_prev_mps2
        q += self._q_slack
        follow = p.stop_distance_m + p.time_headway_s * speed_mps
        lower = [-OSQP_INFTY if z is None else _clip_inf(
                     (math.sqrt(2.0 * var) if var >= 0.0 else math.nan) * z + follow - d)
                 for z, var, d in zip(self._erfinv, prior.var_p, p0, strict=True)]
        lower += [_clip_inf(p.speed_min_mps - speed_mps)] * self._n
        if self.priority:
            # slack: priority (the safe profile) keeps the QP feasible for any accepted
            # input: v_k <= v_max, but never tighter than full braking from the current
            # speed meets, so above v_max (odometry is accepted up to 100 m/s) it brakes
            # back. The paper's form keeps the hard bound (infeasible: the fallback)
            speed_upper = [_clip_inf(max(p.speed_max_mps, speed_mps + reach) - speed_mps)
                           for reach in self._brake_reach]
        else:
            speed_upper = [_clip_inf(p.speed_max_mps - speed_mps)] * self._n
        lower += self._action_lower
        lower += [0.0] * self._n
        upper = [OSQP_INFTY] * self._n + speed_upper + self._action_upper
        upper += [OSQP_INFTY] * self._n
        return _Vectors(q, lower, upper, p0)

    def hardest_braking(self, speed_mps: float) -> list[float]:
        """The plan that brakes as hard as a_min and v_min allow, step by step (never
        positive: below v_min it holds 0 and the speed rows make the QP infeasible)."""
        p = self.params
        a = []
        v = speed_mps
        for _ in range(self._n):
            a_i = float(min(0.0, max(p.accel_min_mps2, (p.speed_min_mps - v) / p.step_s)))
            a.append(a_i)
            v += a_i * p.step_s
        return a

    def _shortfall(self, a: Sequence[float], safety_lower: Sequence[float]) -> list[float]:
        """Each step's violation of its safety row by plan ``a``, max(0, l_i - (A_s a)_i)
        (0 where the row is absent)."""
        reach = (self._safety @ np.asarray(a, dtype=float)).tolist()
        return [0.0 if low <= -OSQP_INFTY else _positive_part(low - r)
                for low, r in zip(safety_lower, reach, strict=True)]

    def least_slack(self, safety_lower: Sequence[float], speed_mps: float
                    ) -> tuple[list[float], list[float]]:
        """(need, g): each step's least slack need_i and the hardest-braking plan g that
        reaches all of them, for the safety rows' lower bounds ``safety_lower`` (rows
        A_s a + delta >= l_s; rows at -:data:`OSQP_INFTY` are absent)."""
        g = self.hardest_braking(speed_mps)
        return self._shortfall(g, safety_lower), g

    def minimal_slack(self, safety_lower: Sequence[float], speed_mps: float) -> float:
        """S*: the least total slack of any admissible plan (see :meth:`least_slack`)."""
        return _total(self.least_slack(safety_lower, speed_mps)[0])

    def priority_bounds(self, lower: list[float], upper: list[float], speed_mps: float
                        ) -> float:
        """Turn the QP's bounds (l, u from :meth:`_vectors`) into the second stage's,
        in place, and return S*.

        Each safety row's bound drops by that step's least slack need_i (plus the
        tolerance where need_i > 0, so the hardest-braking plan is strictly inside), the
        slack variables are pinned to 0 by their own rows, and the actions before the
        last violated step are fixed at the hardest-braking plan. The plan's slack is
        then read off as max(0, l_i - (A_s a)_i) against the original bounds."""
        n, tol = self._n, self.params.priority_tolerance_m
        need, g = self.least_slack(lower[:n], speed_mps)
        forced = 0                                       # a_0 .. a_{i*-1}
        for i, extra in enumerate(need):
            if extra > 0.0:
                lower[i] -= extra + tol
                forced = i + 1
        upper[3 * n:] = [0.0] * n
        lower[2 * n:2 * n + forced] = g[:forced]
        upper[2 * n:2 * n + forced] = g[:forced]
        self.last_forced_steps = forced
        return _total(need)

    def plan_slack(self, a: Sequence[float], safety_lower: Sequence[float]
                   ) -> tuple[float, ...]:
        """Each step's violation of its chance constraint by plan ``a`` [m]."""
        return tuple(self._shortfall(a, safety_lower))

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
        q, lower, upper, p0 = self._vectors(prior, accel_prev_mps2, speed_mps, set_speed_mps)
        t0 = time.perf_counter()
        self.last_build_us = (t0 - t_build) * 1e6
        solver = self._solver
        if any(low > up for low, up in zip(lower, upper, strict=True)):
            self.reset()                # only from absurd inputs: never sent to OSQP
            return self._fallback(prior, speed_mps, p0, 'bounds cross',
                                  (time.perf_counter() - t0) * 1e6)
        safety_lower = lower[:n]
        if self.priority:
            forced_before = self.last_forced_steps
            self.last_minimal_slack_m = self.priority_bounds(lower, upper, speed_mps)
            if self.last_forced_steps != forced_before:
                # other actions fixed: the old iterate is a poor start, so start from zero
                self._warm = (np.zeros(2 * n), np.zeros(4 * n))
            if lower[3 * n - 1] == upper[3 * n - 1]:    # every action forced: nothing to solve
                self.reset()
                forced = lower[2 * n:3 * n]
                # the speed rows: is the plan admissible?
                speeds = (self._Fv @ np.array(forced)).tolist()
                if any(v < low - 1e-9 or v > up + 1e-9 for v, low, up
                       in zip(speeds, lower[n:2 * n], upper[n:2 * n], strict=True)):
                    return self._fallback(prior, speed_mps, p0, 'primal infeasible',
                                          (time.perf_counter() - t0) * 1e6)
                return self._forced_result(accel_prev_mps2, speed_mps, set_speed_mps, prior,
                                           p0, q, safety_lower, forced, t0)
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
        xs = x.tolist() if x is not None else []
        if status != 'solved' or not xs or not all(map(math.isfinite, xs)):
            # the workspace's iterate may be poisoned (a huge input leaves OSQP unable to
            # converge on the valid ones after it): set it up anew, not just the warm start
            self.reset()
            self._solver = _Osqp(self._P, self._A, self._settings,
                                 direct=self._solver.direct)
            self.rebuilds += 1
            return self._fallback(prior, speed_mps, p0, status, elapsed_us)
        # next step's warm start: this plan and its multipliers shifted one step (the
        # last entry of each block repeated), prepared now, off the next solve's path
        self._warm = (x[self._shift], y[self._shift_y])
        a = [float(min(max(a_i, p.accel_min_mps2), p.accel_max_mps2)) for a_i in xs[:n]]
        if self.priority:
            slack = self.plan_slack(a, safety_lower)
            self._brake_to_standstill(a, speed_mps)
            obj += p.rho * sum(slack)   # the cost with the plan's own slack, as in the paper's
        else:
            slack = tuple(max(d, 0.0) for d in xs[n:])
        return self._result(MpcStatus.SOLVED, a, slack, prior, speed_mps, p0,
                            float(obj) + self._constant_cost(accel_prev_mps2, speed_mps,
                                                             set_speed_mps, prior.rel_speed_mps),
                            elapsed_us)

    def _brake_to_standstill(self, a: list[float], speed_mps: float) -> None:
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
            a[0] = float(p.accel_min_mps2)
            self.standstill_brakes += 1

    def _forced_result(self, accel_prev_mps2: float, speed_mps: float, set_speed_mps: float,
                       prior: HorizonPrior, p0: list[float], q: list[float],
                       safety_lower: list[float], forced: list[float], t0: float
                       ) -> MpcResult:
        """The result when the least-slack stage leaves no freedom: the whole plan is
        the hardest-braking one, its slacks the least ones."""
        a = list(forced)
        slack = self.plan_slack(a, safety_lower)
        self._brake_to_standstill(a, speed_mps)
        x = np.array(a + list(slack))
        obj = float(0.5 * x @ self._P_full @ x + np.array(q) @ x)
        cost = obj + self._constant_cost(accel_prev_mps2, speed_mps, set_speed_mps,
                                         prior.rel_speed_mps)
        return self._result(MpcStatus.SOLVED, a, slack, prior, speed_mps, p0, cost,
                            (time.perf_counter() - t0) * 1e6)

    def _result(self, outcome: MpcStatus, a: list[float], slack: tuple[float, ...],
                prior: HorizonPrior, speed_mps: float, p0: list[float], cost: float,
                elapsed_us: float, solver_status: str = 'solved') -> MpcResult:
        """The result for plan ``a``, with the predicted means it leads to (the zero
        plan's speed v_k, headways p0 and relative speed p'_k, moved by F a)."""
        n = self._n
        moved = (self._F_all @ np.array(a)).tolist()
        rel_k = prior.rel_speed_mps
        return MpcResult(outcome, tuple(a), slack,
                         tuple([speed_mps + m for m in moved[:n]]),
                         tuple([d + m for d, m in zip(p0, moved[n:2 * n], strict=True)]),
                         tuple(prior.var_p), tuple([rel_k + m for m in moved[2 * n:]]),
                         cost, elapsed_us, rel_k, solver_status)

    def _constant_cost(self, accel_prev_mps2: float, speed_mps: float, set_speed_mps: float,
                       rel_k: float) -> float:
        """Cost terms that do not depend on x, so ``cost`` is the full objective value
        (the zero plan's speed and relative speed are v_k and p'_k at every step)."""
        p = self.params
        n = self._n
        err = speed_mps - set_speed_mps
        return (p.r2 * accel_prev_mps2 * accel_prev_mps2 + n * p.q1 * err * err
                + n * p.q2 * rel_k * rel_k)

    def _fallback(self, prior: HorizonPrior, speed_mps: float, p0: list[float], status: str,
                  elapsed_us: float) -> MpcResult:
        p, n = self.params, self._n
        if self.priority and self.last_minimal_slack_m > 0:
            a = self.hardest_braking(speed_mps)    # the least-slack plan: safety first
        else:
            a = [float(fallback_accel(p, prior.gap_m, speed_mps))] * n
        return self._result(MpcStatus.FALLBACK, a, (0.0,) * n, prior, speed_mps, p0,
                            math.nan, elapsed_us, solver_status=status)
