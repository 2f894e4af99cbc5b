"""Prop. 2's recursion against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acc_controller.errors import InputError
from acc_controller.prediction import Estimate, exact_variances, predict, relative_speed


def test_relative_speed_hand_case() -> None:
    """p'_k = (p_k - p_{k-1})/Dt - a Dt/2 and s'^2 = (s_k^2 + s_{k-1}^2)/Dt^2."""
    rel, var = relative_speed(Estimate(20.0, 0.5), Estimate(18.0, 0.3), 1.0, 1.0)
    assert rel == pytest.approx(-2.0 - 0.5)
    assert var == pytest.approx(0.8)
    rel, var = relative_speed(Estimate(20.0, 0.5), Estimate(18.0, 0.3), 1.0, 0.5)
    assert rel == pytest.approx(-4.0 - 0.25)
    assert var == pytest.approx(0.8 / 0.25)


def test_recursion_hand_case() -> None:
    """Two steps of Prop. 2 with Dt = 1 worked out by hand."""
    pred = predict(Estimate(21.0, 0.2), Estimate(20.0, 0.1), accel_prev_mps2=0.0,
                   speed_mps=10.0, horizon_steps=2, step_s=1.0)
    a = np.array([1.0, -2.0])
    # p'_k = -1; p1 = 20 - 1 - 0.5 = 18.5; p'1 = -1 - 1 = -2; p2 = 18.5 - 2 + 1 = 17.5
    np.testing.assert_allclose(pred.p0 + pred.Fp @ a, [18.5, 17.5])
    np.testing.assert_allclose(pred.r0 + pred.Fr @ a, [-2.0, 0.0])
    np.testing.assert_allclose(pred.v0 + pred.Fv @ a, [11.0, 9.0])
    # s'^2_k = 0.3; s1 = 0.1 + 0.3 = 0.4; s'1 = 2*0.1 + 0.3 = 0.5; s2 = 0.4 + 0.5 = 0.9
    np.testing.assert_allclose(pred.var_p, [0.4, 0.9])
    np.testing.assert_allclose(pred.var_rel, [0.5, 2 * 0.4 + 0.5])


def test_recursion_with_other_step() -> None:
    """With Dt = 0.5 the Dt^2 factors of the recursion are applied."""
    dt = 0.5
    pred = predict(Estimate(10.0, 0.0), Estimate(10.0, 0.2), accel_prev_mps2=0.0,
                   speed_mps=0.0, horizon_steps=1, step_s=dt)
    a = np.array([2.0])
    assert float((pred.p0 + pred.Fp @ a)[0]) == pytest.approx(10.0 - 2.0 * dt * dt / 2)
    assert float(pred.var_p[0]) == pytest.approx(0.2 + dt * dt * (0.2 / dt ** 2))


def test_means_match_exact_kinematics() -> None:
    """With a constant-speed lead, predicted headways equal the true kinematics."""
    dt, v_lead, v_ego, a_prev = 1.0, 15.0, 18.0, -1.0
    # true headways one Dt apart, ego braking at a_prev over the last step
    d_prev = 30.0
    d_now = d_prev + (v_lead - (v_ego - a_prev * dt)) * dt - 0.5 * a_prev * dt ** 2
    pred = predict(Estimate(d_prev, 0.0), Estimate(d_now, 0.0), accel_prev_mps2=a_prev,
                   speed_mps=v_ego, horizon_steps=3, step_s=dt)
    a = np.array([-2.0, 0.5, 1.0])
    d, v = d_now, v_ego
    expect = []
    for ai in a:
        d += (v_lead - v) * dt - 0.5 * ai * dt ** 2
        v += ai * dt
        expect.append(d)
    np.testing.assert_allclose(pred.p0 + pred.Fp @ a, expect, atol=1e-12)
    assert pred.rel_k == pytest.approx(v_lead - v_ego)


@pytest.mark.parametrize('bad', [Estimate(math.nan, 1.0), Estimate(1.0, math.inf),
                                 Estimate(1.0, -1e-3)])
def test_bad_estimates_raise(bad: Estimate) -> None:
    """NaN, infinite or negative-variance estimates raise InputError."""
    with pytest.raises(InputError):
        predict(bad, Estimate(1.0, 1.0), accel_prev_mps2=0.0, speed_mps=1.0,
                horizon_steps=3, step_s=1.0)
    with pytest.raises(InputError):
        predict(Estimate(1.0, 1.0), bad, accel_prev_mps2=0.0, speed_mps=1.0,
                horizon_steps=3, step_s=1.0)


def test_nan_speed_raises() -> None:
    """A NaN speed is refused."""
    with pytest.raises(InputError):
        predict(Estimate(1.0, 1.0), Estimate(1.0, 1.0), accel_prev_mps2=0.0,
                speed_mps=math.nan, horizon_steps=3, step_s=1.0)


@pytest.mark.parametrize('gap_s', [1.0, 0.6])
def test_exact_variance_matches_monte_carlo(gap_s: float) -> None:
    """The two-point predictor's headway variance: the closed form against 200 000
    simulated pairs of independent estimate errors pushed through the same prediction;
    Prop. 2's recursion is below it (it drops the covariance of p_k and p'_k)."""
    prev, cur = Estimate(22.0, 0.5), Estimate(20.0, 0.3)
    n, dt = 3, 1.0
    var_p, var_rel = exact_variances(prev, cur, gap_s, n, dt)
    rng = np.random.default_rng(3)
    m = 200_000
    p_prev = prev.mean_m + rng.normal(0, math.sqrt(prev.var_m2), m)
    p_cur = cur.mean_m + rng.normal(0, math.sqrt(cur.var_m2), m)
    rel = (p_cur - p_prev) / gap_s          # the known accelerations shift only the mean
    for i in range(1, n + 1):
        pred = p_cur + i * dt * rel
        assert np.var(pred) == pytest.approx(var_p[i - 1], rel=0.01)
        assert np.var(rel) == pytest.approx(var_rel[i - 1], rel=0.01)
    paper = predict(prev, cur, accel_prev_mps2=0.0, speed_mps=10.0, horizon_steps=n,
                    step_s=dt, gap_s=gap_s).var_p
    if gap_s == dt:
        assert np.all(np.array(paper) < np.array(var_p))
    # equal variances, tau = Dt: 5, 13, 25 s^2 against Prop. 2's 3, 7, 17 s^2
    eq, _ = exact_variances(Estimate(0.0, 1.0), Estimate(0.0, 1.0), 1.0, 3, 1.0)
    np.testing.assert_allclose(eq, [5.0, 13.0, 25.0])
    np.testing.assert_allclose(predict(Estimate(0.0, 1.0), Estimate(0.0, 1.0),
                                       accel_prev_mps2=0.0, speed_mps=0.0, horizon_steps=3,
                                       step_s=1.0).var_p, [3.0, 7.0, 17.0])
