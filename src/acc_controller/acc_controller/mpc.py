"""The chance-constrained stochastic MPC of Prop. 3, solved as a QP with OSQP.

Decision vector x = [a_0 .. a_{N-1}, delta_1 .. delta_N]. Speeds, headway means and
relative-speed means are condensed as affine functions of a (Prop. 2,
:mod:`acc_controller.prediction`), so the Hessian P and the constraint matrix A are
constant: the problem is set up once and every solve only updates q, l and u, warm
started from the previous solution shifted by one step.

Cost: sum_i r1 a_i^2 + r2 (a_i - a_{i-1})^2 + sum_i q1 (v_i - v_s)^2 + q2 p'_i^2 + rho delta_i.
Rows of A: safety (p_i - T_s v_i + delta_i >= d_s + sqrt(2 s_i^2) erfinv(1 - 2 eps_i)),
speed limits, acceleration limits, delta >= 0.

Fallback: if OSQP does not report ``solved`` the result carries
``status = 'fallback:<osqp status>'`` and a constant braking command: the
``fallback_accel_mps2`` parameter (default -2 m/s^2), or a_min when the current mean
headway is already inside d_s + T_s v. It is never NaN and never positive.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
import numpy.typing as npt
import osqp
import scipy.sparse as sp
from scipy.special import erfinv

from acc_controller.errors import InputError
from acc_controller.params import MpcParams
from acc_controller.prediction import (
    Estimate, FloatArray, Prediction, check_estimate, predict, relative_speed,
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


@dataclass(frozen=True)
class MpcResult:
    """Outcome of one MPC step: the plan, its predictions and solver facts."""

    status: str
    accel_mps2: tuple[float, ...]
    slack_m: tuple[float, ...]
    speed_mps: tuple[float, ...]
    headway_mean_m: tuple[float, ...]
    headway_var_m2: tuple[float, ...]
    rel_speed_mean_mps: tuple[float, ...]
    cost: float
    solve_time_us: float
    rel_speed_now_mps: float   # p'_k, the Prop. 2 relative speed the plan starts from

    @property
    def ok(self) -> bool:
        """True when the QP was solved (not a fallback)."""
        return self.status == 'solved'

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


def safety_margins(params: MpcParams, var_p: FloatArray) -> FloatArray:
    """sqrt(2 s_i^2) erfinv(1 - 2 eps_i) per step; -inf where eps_i = 1 (no constraint)."""
    out = np.empty(params.horizon_steps)
    for i, (eps, var) in enumerate(zip(params.epsilon, var_p)):
        out[i] = -INF if eps >= 1.0 else math.sqrt(2.0 * var) * float(erfinv(1.0 - 2.0 * eps))
    return out


OSQP_INFTY = 1e30
"""OSQP's infinity: a bound at or beyond it is treated as absent."""
_OSQP_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)


class _Osqp:
    """One OSQP workspace, called through its compiled solver object when possible.

    ``osqp.OSQP.update`` and ``osqp.OSQP.solve`` wrap the pybind11 solver with per-call
    bookkeeping (a derivative cache, a namespace holding every info field) that cost
    more than the solve itself for this 6-variable QP (about 60 us against 30 us,
    ``bench/bench_mpc.py``). osqp 1.x keeps the compiled object as ``OSQP._solver``
    with the same update / warm start / solve calls; it is used when it has them, and
    the public wrapper otherwise (``tests/acc_controller/test_mpc.py`` runs both).
    """

    _EXT_CALLS = ('update_data_vec', 'warm_start', 'solve', 'info', 'solution')

    def __init__(self, P: sp.csc_matrix, A: sp.csc_matrix, settings: dict[str, object],
                 *, use_compiled: bool = True) -> None:
        n, m = P.shape[0], A.shape[0]
        self.api = osqp.OSQP()
        self.api.setup(P, np.zeros(n), A, np.full(m, -OSQP_INFTY), np.full(m, OSQP_INFTY),
                       **settings)
        ext = getattr(self.api, '_solver', None)
        self.ext = ext if use_compiled and all(hasattr(ext, k) for k in self._EXT_CALLS) \
            else None
        self.update: Callable[[FloatArray, FloatArray, FloatArray], object]
        """update(q, l, u): replace the vectors (bounds already clipped to +-OSQP_INFTY)."""
        self.warm_start: Callable[[FloatArray, FloatArray], object]
        """warm_start(x, y): start the next solve from (x, y)."""
        if self.ext is not None:     # bound methods: no Python frame of ours per call
            self.update, self.warm_start = self.ext.update_data_vec, self.ext.warm_start
        else:
            self.update = lambda q, lower, upper: self.api.update(q=q, l=lower, u=upper)
            self.warm_start = self.api.warm_start

    def solve(self) -> tuple[str, FloatArray, FloatArray, float]:
        """Solve; return (status, x, y, objective)."""
        if self.ext is not None:
            self.ext.solve()
            info, sol = self.ext.info, self.ext.solution
            status = 'solved' if info.status_val == _OSQP_SOLVED else str(info.status)
            return status, sol.x, sol.y, info.obj_val
        res = self.api.solve(raise_error=False)
        return str(res.info.status), res.x, res.y, res.info.obj_val


def _block_shift(blocks: int, n: int) -> npt.NDArray[np.intp]:
    """Indices that shift each of ``blocks`` consecutive length-n blocks one step
    earlier, repeating its last entry."""
    one = np.minimum(np.arange(1, n + 1), n - 1)
    return np.concatenate([b * n + one for b in range(blocks)])


class StochasticMpc:
    """Prop. 3's QP with a persistent OSQP workspace.

    Solver settings (chosen on random states with ``bench/bench_mpc.py`` and a grid over
    OSQP's settings): no Ruiz scaling (P and A are small and already well scaled;
    scaling doubled the iteration count and its tail), rho fixed at 10 (adaptive rho
    off), no over-relaxation (alpha 1), termination checked every 10 iterations,
    tolerance ``solver_eps`` (1e-6), then solution polishing, which recovers the
    active-set solution (first action within about 3e-6 of Clarabel at tight
    tolerances); without polishing it would still be within about 6e-5.
    """

    def __init__(self, params: MpcParams | None = None, *, use_compiled: bool = True) -> None:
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
        safety = np.hstack([self._Fp - p.time_headway_s * self._Fv, eye])
        self._A = sp.csc_matrix(np.vstack([safety, np.hstack([self._Fv, zeros]),
                                           np.hstack([eye, zeros]), np.hstack([zeros, eye])]))
        self._n = n
        self._solver = _Osqp(self._P, self._A, dict(
            verbose=False, eps_abs=p.solver_eps, eps_rel=p.solver_eps,
            max_iter=p.solver_max_iter, polishing=True, warm_starting=True, scaling=0,
            check_termination=10, rho=10.0, alpha=1.0, adaptive_rho=False),
            use_compiled=use_compiled)
        self._warm: tuple[FloatArray, FloatArray] | None = None
        self.last_build_us = math.nan
        # constant pieces of q, l, u (the state enters only through a few scalars)
        self._steps = np.arange(1, n + 1, dtype=float)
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
        """Forget the warm start (e.g. after a fallback or a scenario restart)."""
        self._warm = None

    def _check(self, inp: MpcInput) -> float:
        """Validate the inputs; return a_{k-1} for Prop. 2."""
        check_estimate(inp.prev, 'previous estimate')
        check_estimate(inp.cur, 'current estimate')
        a_kin = inp.accel_prev_mps2 if inp.accel_prev_kinematic_mps2 is None \
            else inp.accel_prev_kinematic_mps2
        for name, val in (('set_speed_mps', inp.set_speed_mps), ('speed_mps', inp.speed_mps),
                          ('accel_prev_mps2', inp.accel_prev_mps2), ('a_{k-1}', a_kin)):
            if not math.isfinite(val):
                raise InputError(f'{name} is not finite: {val}')
        if inp.speed_mps < 0:
            raise InputError(f'speed_mps must be >= 0, got {inp.speed_mps}')
        return a_kin     # the estimate gap is checked by prediction.relative_speed

    def build(self, inp: MpcInput) -> tuple[FloatArray, FloatArray, FloatArray, Prediction]:
        """Return (q, l, u, prediction) of the QP for ``inp`` (the fast path of Prop. 2:
        the constant maps were built once; only the offsets and variances are new).
        Absent bounds are +-:data:`OSQP_INFTY`.

        Raises:
            InputError: on NaN/inf inputs or negative variances.
        """
        p, n = self.params, self._n
        a_kin = self._check(inp)
        dt = p.step_s
        gap = inp.gap_s if inp.gap_s is not None else dt
        rel_k, var_rel_k = relative_speed(inp.prev, inp.cur, a_kin, gap)
        var_p, var_rel = variance_recursion(inp.cur.var_m2, var_rel_k, n, dt)
        var_arr = np.array(var_p)
        v0 = np.full(n, inp.speed_mps)
        p0 = inp.cur.mean_m + (rel_k * dt) * self._steps
        pred = Prediction(v0, self._Fv, p0, self._Fp, np.full(n, rel_k), self._Fr, var_arr,
                          np.array(var_rel), rel_k, var_rel_k)
        q = self._qa.copy()
        q[:n] = self._qv * (inp.speed_mps - inp.set_speed_mps) + self._qr * rel_k
        q[0] -= 2.0 * p.r2 * inp.accel_prev_mps2
        lower, upper = self._lower.copy(), self._upper.copy()
        lower[:n] = np.sqrt(2.0 * var_arr) * self._erfinv + (
            p.stop_distance_m + p.time_headway_s * inp.speed_mps) - p0
        if self._unconstrained.size:
            lower[self._unconstrained] = -OSQP_INFTY
        lower[n:2 * n] = p.speed_min_mps - inp.speed_mps
        upper[n:2 * n] = p.speed_max_mps - inp.speed_mps
        return q, lower, upper, pred

    def solve(self, inp: MpcInput) -> MpcResult:
        """Solve one step; never raises for solver trouble (see the fallback above).

        ``solve_time_us`` is the solver part: update of q/l/u, warm start, solve and
        reading the solution; ``last_build_us`` the Prop. 2 condensation before it.

        Raises:
            InputError: on NaN/inf inputs or negative variances.
        """
        p, n = self.params, self._n
        t_build = time.perf_counter()
        q, lower, upper, pred = self.build(inp)
        t0 = time.perf_counter()
        self.last_build_us = (t0 - t_build) * 1e6
        solver = self._solver
        solver.update(q, lower, upper)
        if self._warm is not None:
            solver.warm_start(*self._warm)
        status, x, y, obj = solver.solve()
        elapsed_us = (time.perf_counter() - t0) * 1e6
        if status != 'solved' or x is None or not np.isfinite(x).all():
            self.reset()
            return self._fallback(inp, pred, status, elapsed_us)
        # next step's warm start: this plan and its multipliers shifted one step (the
        # last entry of each block repeated), prepared now, off the next solve's path
        self._warm = (x[self._shift], y[self._shift_y])
        a = np.minimum(np.maximum(x[:n], p.accel_min_mps2), p.accel_max_mps2)
        return self._result('solved', a, tuple(max(d, 0.0) for d in x[n:].tolist()), pred,
                            float(obj) + self._constant_cost(inp, pred), elapsed_us)

    def _result(self, status: str, a: FloatArray, slack: tuple[float, ...], pred: Prediction,
                cost: float, elapsed_us: float) -> MpcResult:
        """The result for plan ``a``, with the predicted means it leads to."""
        n = self._n
        means = (np.concatenate([pred.v0, pred.p0, pred.r0]) + self._F_all @ a).tolist()
        return MpcResult(status, tuple(a.tolist()), slack, tuple(means[:n]),
                         tuple(means[n:2 * n]), tuple(pred.var_p.tolist()),
                         tuple(means[2 * n:]), cost, elapsed_us, pred.rel_k)

    def _constant_cost(self, inp: MpcInput, pred: Prediction) -> float:
        """Cost terms that do not depend on x, so ``cost`` is the full objective value."""
        p = self.params
        n = self._n    # v0 and r0 are constant vectors (v_k and p'_k)
        return (p.r2 * inp.accel_prev_mps2 ** 2 + n * p.q1 * (inp.speed_mps - inp.set_speed_mps) ** 2
                + n * p.q2 * pred.rel_k ** 2)

    def _fallback(self, inp: MpcInput, pred: Prediction, status: str, elapsed_us: float) -> MpcResult:
        p, n = self.params, self._n
        a = np.full(n, fallback_accel(p, inp.cur.mean_m, inp.speed_mps))
        return self._result(f'fallback:{status}', a, (0.0,) * n, pred, math.nan, elapsed_us)
