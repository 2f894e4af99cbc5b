"""Headway and relative-speed prediction under Gaussian estimates (Prop. 2 of the paper).

Means are affine in the candidate accelerations and returned as (offset, matrix) pairs,
so the QP can be assembled once; variances do not depend on the accelerations.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from acc_controller.errors import InputError
from acc_msgs_py.validate import gaussian_problem

FloatArray = npt.NDArray[np.float64]


class Estimate(NamedTuple):
    """A Gaussian headway estimate d ~ N(mean_m, var_m2)."""

    mean_m: float
    var_m2: float


class Prediction(NamedTuple):
    """Affine maps from accelerations a (N,) to predicted means, and the variances.

    For i = 1..N (row i-1): ``v = v0 + Fv @ a``, ``p = p0 + Fp @ a``,
    ``rel = r0 + Fr @ a`` (mean relative speed p'), with variances ``var_p`` and
    ``var_rel`` (N,) and the step-0 values ``rel_k``, ``var_rel_k``.
    """

    v0: FloatArray
    Fv: FloatArray
    p0: FloatArray
    Fp: FloatArray
    r0: FloatArray
    Fr: FloatArray
    var_p: FloatArray
    var_rel: FloatArray
    rel_k: float
    var_rel_k: float


def check_estimate(est: Estimate, what: str) -> None:
    """Raise :class:`InputError` unless the estimate is finite with variance >= 0."""
    problem = gaussian_problem(est.mean_m, est.var_m2)
    if problem is not None:
        raise InputError(f'{what}: {problem}')


def relative_speed(prev: Estimate, cur: Estimate, accel_prev_mps2: float, gap_s: float
                   ) -> tuple[float, float]:
    """Mean and variance of the relative speed Delta v_k (first line of Prop. 2).

    p'_k = (p_k - p_{k-1}) / gap - a_{k-1} gap / 2, s'^2_k = (s^2_k + s^2_{k-1}) / gap^2.
    With ``gap_s = Dt`` this is the paper's formula; the controller node passes a shorter
    gap only before an estimate Dt old exists.
    """
    if not gap_s > 0:
        raise InputError(f'estimate gap must be > 0, got {gap_s}')
    rel = (cur.mean_m - prev.mean_m) / gap_s - accel_prev_mps2 * gap_s / 2.0
    var = (cur.var_m2 + prev.var_m2) / gap_s ** 2
    return rel, var


def variance_recursion(var_m2: float, var_rel_m2: float, horizon_steps: int, step_s: float
                       ) -> tuple[list[float], list[float]]:
    """Prop. 2's variances over the horizon from s^2_k and s'^2_k: for i = 0..N-1,
    s^2_{k+i+1} = s^2_{k+i} + Dt^2 s'^2_{k+i}, s'^2_{k+i+1} = (2/Dt^2) s^2_{k+i} + s'^2_{k+i}.
    Returns (s^2_{k+1..k+N}, s'^2_{k+1..k+N})."""
    dt = step_s
    s2, sr2 = var_m2, var_rel_m2
    var_p, var_rel = [], []
    for _ in range(horizon_steps):
        s2, sr2 = s2 + dt * dt * sr2, 2.0 / (dt * dt) * s2 + sr2
        var_p.append(s2)
        var_rel.append(sr2)
    return var_p, var_rel


def exact_variances(prev: Estimate, cur: Estimate, gap_s: float, horizon_steps: int,
                    step_s: float) -> tuple[list[float], list[float]]:
    """The exact variances of the two-point predictor (``prediction: exact``).

    With p'_k = (p_k - p_{k-1}) / tau - a tau / 2 the mean headway i steps ahead is
    p_{k+i} = (1 + g_i) p_k - g_i p_{k-1} + (terms in the known accelerations), with
    g_i = i Dt / tau. For independent estimate errors
    Var p_{k+i} = (1 + g_i)^2 s^2_k + g_i^2 s^2_{k-1}, and the relative speed keeps
    Var p'_{k+i} = (s^2_k + s^2_{k-1}) / tau^2 (the plan's accelerations are known).
    Prop. 2's recursion gives less (0.75, 1.75, 4.25 s^2 against 1.25, 3.25, 6.25 s^2 for
    equal variances and tau = Dt): it drops the covariance between p_k and p'_k.
    Returns (s^2_{k+1..k+N}, s'^2_{k+1..k+N}).

    Raises:
        InputError: for a gap that is not > 0.
    """
    if not gap_s > 0:
        raise InputError(f'estimate gap must be > 0, got {gap_s}')
    var_rel = (cur.var_m2 + prev.var_m2) / gap_s ** 2
    var_p = []
    for i in range(1, horizon_steps + 1):
        g = i * step_s / gap_s
        var_p.append((1.0 + g) ** 2 * cur.var_m2 + g * g * prev.var_m2)
    return var_p, [var_rel] * horizon_steps


def predict(prev: Estimate, cur: Estimate, *, accel_prev_mps2: float, speed_mps: float,
            horizon_steps: int, step_s: float, gap_s: float | None = None) -> Prediction:
    """Propagate Prop. 2's recursion over the horizon as affine maps of a.

    Raises:
        InputError: on non-finite inputs or negative variances.
    """
    check_estimate(prev, 'previous estimate')
    check_estimate(cur, 'current estimate')
    for name, val in (('accel_prev_mps2', accel_prev_mps2), ('speed_mps', speed_mps)):
        if not math.isfinite(val):
            raise InputError(f'{name} is not finite: {val}')
    if speed_mps < 0:
        raise InputError(f'speed_mps must be >= 0, got {speed_mps}')
    n, dt = horizon_steps, step_s
    rel_k, var_rel_k = relative_speed(prev, cur, accel_prev_mps2, gap_s or dt)
    # Means as (offset, coefficient row) pairs, stepped exactly as the recursion.
    p_off, p_row = cur.mean_m, np.zeros(n)
    r_off, r_row = rel_k, np.zeros(n)
    v_off, v_row = speed_mps, np.zeros(n)
    var_p, var_rel = variance_recursion(cur.var_m2, var_rel_k, n, dt)
    out: dict[str, list[Any]] = {k: [] for k in ('p0', 'Fp', 'r0', 'Fr', 'v0', 'Fv')}
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        p_off, p_row = p_off + r_off * dt, p_row + r_row * dt - e * dt * dt / 2.0
        r_off, r_row = r_off, r_row - e * dt
        v_off, v_row = v_off, v_row + e * dt
        step: tuple[tuple[str, Any], ...] = (
            ('p0', p_off), ('Fp', p_row.copy()), ('r0', r_off), ('Fr', r_row.copy()),
            ('v0', v_off), ('Fv', v_row.copy()))
        for key, row in step:
            out[key].append(row)
    return Prediction(np.array(out['v0']), np.array(out['Fv']), np.array(out['p0']),
                      np.array(out['Fp']), np.array(out['r0']), np.array(out['Fr']),
                      np.array(var_p), np.array(var_rel), rel_k, var_rel_k)
