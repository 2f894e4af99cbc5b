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
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.special import erfinv

from acc_controller.errors import InputError
from acc_controller.params import MpcParams
from acc_controller.prediction import Estimate, FloatArray, predict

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
                'solve_time_us': self.solve_time_us}


def safety_margins(params: MpcParams, var_p: FloatArray) -> FloatArray:
    """sqrt(2 s_i^2) erfinv(1 - 2 eps_i) per step; -inf where eps_i = 1 (no constraint)."""
    out = np.empty(params.horizon_steps)
    for i, (eps, var) in enumerate(zip(params.epsilon, var_p)):
        out[i] = -INF if eps >= 1.0 else math.sqrt(2.0 * var) * float(erfinv(1.0 - 2.0 * eps))
    return out


class StochasticMpc:
    """Prop. 3's QP with a persistent OSQP workspace."""

    def __init__(self, params: MpcParams | None = None) -> None:
        """Assemble P and A once (fixed sparsity) and set OSQP up."""
        self.params = p = params or MpcParams()
        n = p.horizon_steps
        dummy = predict(Estimate(0.0, 0.0), Estimate(0.0, 0.0), accel_prev_mps2=0.0,
                        speed_mps=0.0, horizon_steps=n, step_s=p.step_s)
        self._Fv, self._Fp, self._Fr = dummy.Fv, dummy.Fp, dummy.Fr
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
        self._solver = osqp.OSQP()
        self._solver.setup(self._P, np.zeros(2 * n), self._A, -INF * np.ones(4 * n),
                           INF * np.ones(4 * n), verbose=False, eps_abs=p.solver_eps,
                           eps_rel=p.solver_eps, max_iter=p.solver_max_iter, polishing=True,
                           warm_starting=True)
        self._last_x: FloatArray | None = None
        self._last_y: FloatArray | None = None

    def reset(self) -> None:
        """Forget the warm start (e.g. after a fallback or a scenario restart)."""
        self._last_x = self._last_y = None

    def build(self, inp: MpcInput) -> tuple[FloatArray, FloatArray, FloatArray, object]:
        """Return (q, l, u, prediction) of the QP for ``inp``.

        Raises:
            InputError: on NaN/inf inputs or negative variances.
        """
        p, n = self.params, self._n
        if not math.isfinite(inp.set_speed_mps):
            raise InputError(f'set_speed_mps is not finite: {inp.set_speed_mps}')
        if not math.isfinite(inp.accel_prev_mps2):
            raise InputError(f'accel_prev_mps2 is not finite: {inp.accel_prev_mps2}')
        a_kin = inp.accel_prev_mps2 if inp.accel_prev_kinematic_mps2 is None \
            else inp.accel_prev_kinematic_mps2
        pred = predict(inp.prev, inp.cur, accel_prev_mps2=a_kin, speed_mps=inp.speed_mps,
                       horizon_steps=n, step_s=p.step_s, gap_s=inp.gap_s)
        e0 = np.zeros(n)
        e0[0] = 1.0
        qa = 2.0 * (-p.r2 * inp.accel_prev_mps2 * e0
                    + p.q1 * self._Fv.T @ (pred.v0 - inp.set_speed_mps)
                    + p.q2 * self._Fr.T @ pred.r0)
        q = np.concatenate([qa, p.rho * np.ones(n)])
        margin = safety_margins(p, pred.var_p)
        lower = np.concatenate([
            p.stop_distance_m + margin - pred.p0 + p.time_headway_s * pred.v0,
            p.speed_min_mps - pred.v0, p.accel_min_mps2 * np.ones(n), np.zeros(n)])
        upper = np.concatenate([INF * np.ones(n), p.speed_max_mps - pred.v0,
                                p.accel_max_mps2 * np.ones(n), INF * np.ones(n)])
        return q, lower, upper, pred

    def solve(self, inp: MpcInput) -> MpcResult:
        """Solve one step; never raises for solver trouble (see the fallback above).

        Raises:
            InputError: on NaN/inf inputs or negative variances.
        """
        p, n = self.params, self._n
        q, lower, upper, pred = self.build(inp)
        t0 = time.perf_counter()
        self._solver.update(q=q, l=lower, u=upper)
        if self._last_x is not None:
            x0 = np.concatenate([self._last_x[1:n], self._last_x[n - 1:n],
                                 self._last_x[n + 1:], self._last_x[-1:]])
            self._solver.warm_start(x=x0, y=self._last_y)
        res = self._solver.solve(raise_error=False)
        elapsed_us = (time.perf_counter() - t0) * 1e6
        status = str(res.info.status)
        x = res.x
        if status != 'solved' or x is None or not np.all(np.isfinite(x)):
            self.reset()
            return self._fallback(inp, pred, status, elapsed_us)
        self._last_x, self._last_y = np.array(x), np.array(res.y)
        a = np.clip(x[:n], p.accel_min_mps2, p.accel_max_mps2)
        slack = np.maximum(x[n:], 0.0)
        cost = float(res.info.obj_val) + self._constant_cost(inp, pred)
        return MpcResult('solved', tuple(a.tolist()), tuple(slack.tolist()),
                         tuple((pred.v0 + pred.Fv @ a).tolist()),
                         tuple((pred.p0 + pred.Fp @ a).tolist()), tuple(pred.var_p.tolist()),
                         tuple((pred.r0 + pred.Fr @ a).tolist()), cost, elapsed_us)

    def _constant_cost(self, inp: MpcInput, pred: object) -> float:
        """Cost terms that do not depend on x, so ``cost`` is the full objective value."""
        p = self.params
        return float(p.r2 * inp.accel_prev_mps2 ** 2
                     + p.q1 * np.sum((pred.v0 - inp.set_speed_mps) ** 2)  # type: ignore[attr-defined]
                     + p.q2 * np.sum(pred.r0 ** 2))  # type: ignore[attr-defined]

    def _fallback(self, inp: MpcInput, pred: object, status: str, elapsed_us: float) -> MpcResult:
        p, n = self.params, self._n
        unsafe = inp.cur.mean_m < p.stop_distance_m + p.time_headway_s * inp.speed_mps
        a_cmd = p.accel_min_mps2 if unsafe else p.fallback_accel_mps2
        a = np.full(n, a_cmd)
        v = pred.v0 + pred.Fv @ a  # type: ignore[attr-defined]
        return MpcResult(f'fallback:{status}', tuple(a.tolist()), tuple([0.0] * n),
                         tuple(v.tolist()),
                         tuple((pred.p0 + pred.Fp @ a).tolist()),  # type: ignore[attr-defined]
                         tuple(pred.var_p.tolist()),  # type: ignore[attr-defined]
                         tuple((pred.r0 + pred.Fr @ a).tolist()),  # type: ignore[attr-defined]
                         math.nan, elapsed_us)
