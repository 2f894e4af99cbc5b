"""The OSQP MPC against an independent cvxpy/Clarabel formulation, and hand cases."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import cvxpy as cp
import numpy as np
import osqp
import pytest
from scipy.special import erfinv

from acc_controller.errors import InputError, ParameterError
from acc_controller.lead_filter import LeadState
from acc_controller.mpc import (
    OSQP_INFTY,
    HorizonPrior,
    MpcInput,
    StochasticMpc,
    approach_speed_mps,
)
from acc_controller.params import MpcParams
from acc_controller.prediction import Estimate
from acc_controller.profiles import profile_params

DATA = Path(__file__).resolve().parent / 'data'


def reference_first_action(params: MpcParams,
                           inp: MpcInput) -> tuple[float, np.ndarray, np.ndarray]:
    """Solve Prop. 3 with explicit state variables (not condensed) using Clarabel."""
    n, dt = params.horizon_steps, params.step_s
    a = cp.Variable(n)
    delta = cp.Variable(n)
    v = cp.Variable(n + 1)
    pm = cp.Variable(n + 1)
    rel = cp.Variable(n + 1)
    rel_k = (inp.cur.mean_m - inp.prev.mean_m) / dt - inp.accel_prev_mps2 * dt / 2
    s2, sr2 = inp.cur.var_m2, (inp.cur.var_m2 + inp.prev.var_m2) / dt ** 2
    var = []
    for _ in range(n):
        s2, sr2 = s2 + dt * dt * sr2, 2 / dt ** 2 * s2 + sr2
        var.append(s2)
    cons = [v[0] == inp.speed_mps, pm[0] == inp.cur.mean_m, rel[0] == rel_k, delta >= 0,
            a >= params.accel_min_mps2, a <= params.accel_max_mps2]
    cost = 0
    a_before = inp.accel_prev_mps2
    for i in range(n):
        cons += [pm[i + 1] == pm[i] + rel[i] * dt - a[i] * dt ** 2 / 2,
                 rel[i + 1] == rel[i] - a[i] * dt, v[i + 1] == v[i] + a[i] * dt,
                 v[i + 1] >= params.speed_min_mps, v[i + 1] <= params.speed_max_mps]
        eps = params.epsilon[i]
        if eps < 1:
            margin = math.sqrt(2 * var[i]) * erfinv(1 - 2 * eps)
            cons.append(pm[i + 1] >= params.stop_distance_m + params.time_headway_s * v[i + 1]
                        + margin - delta[i])
        cost += params.r1 * cp.square(a[i]) + params.r2 * cp.square(a[i] - a_before)
        a_before = a[i]
        cost += (params.q1 * cp.square(v[i + 1] - inp.set_speed_mps)
                 + params.q2 * cp.square(rel[i + 1]) + params.rho * delta[i])
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert prob.status == cp.OPTIMAL
    return float(a.value[0]), np.array(a.value), np.array(delta.value)


def random_instance(rng: np.random.Generator) -> tuple[MpcParams, MpcInput]:
    """A random but plausible car-following state (and sometimes other parameters)."""
    params = MpcParams()
    if rng.random() < 0.3:
        n = int(rng.integers(1, 6))
        eps = tuple(np.sort(rng.uniform(0.05, 1.0, n)).tolist())
        params = MpcParams(horizon_steps=n, epsilon=eps, time_headway_s=float(rng.uniform(0, 2)),
                           step_s=float(rng.choice([0.5, 1.0])))
    d = float(rng.uniform(2, 60))
    dv = float(rng.uniform(-8, 8))
    inp = MpcInput(Estimate(d - dv * params.step_s, float(rng.uniform(0, 4))),
                   Estimate(d, float(rng.uniform(0, 4))), float(rng.uniform(-3, 3)),
                   float(rng.uniform(0, 34)), float(rng.uniform(5, 34)))
    return params, inp


def test_matches_independent_solver_on_200_instances() -> None:
    """First action within 1e-4 of Clarabel, constraints met, zero slack when feasible."""
    rng = np.random.default_rng(2024)
    cache: dict[MpcParams, StochasticMpc] = {}
    for _ in range(200):
        params, inp = random_instance(rng)
        mpc = cache.setdefault(params, StochasticMpc(params))
        res = mpc.solve(inp)
        assert res.ok, res.status
        a_ref, _a_all, delta_ref = reference_first_action(params, inp)
        assert res.command_mps2 == pytest.approx(a_ref, abs=1e-4)
        a = np.array(res.accel_mps2)
        assert np.all(a >= params.accel_min_mps2 - 1e-6)
        assert np.all(a <= params.accel_max_mps2 + 1e-6)
        assert np.all(np.array(res.speed_mps) >= params.speed_min_mps - 1e-5)
        assert np.all(np.array(res.speed_mps) <= params.speed_max_mps + 1e-5)
        if np.all(delta_ref < 1e-6):
            assert max(res.slack_m) < 1e-4


def test_far_lead_converges_to_set_speed() -> None:
    """Far lead, sigma = 0: repeated steps drive the speed to v_s."""
    mpc = StochasticMpc()
    v, a_prev = 10.0, 0.0
    for _ in range(40):
        res = mpc.solve(MpcInput(Estimate(500.0, 0.0), Estimate(500.0, 0.0), a_prev, v, 20.0))
        a_prev = res.command_mps2
        v += 0.5 * a_prev
    assert v == pytest.approx(20.0, abs=0.05)


def test_close_fast_ego_brakes() -> None:
    """d = 5 m with the ego 5 m/s faster: the paper's weights brake hard and use slack."""
    res = StochasticMpc().solve(MpcInput(Estimate(10.0, 0.05), Estimate(5.0, 0.05), 0.0,
                                         20.0, 20.0))
    assert res.ok
    assert res.command_mps2 < -3.0
    assert res.slack_m[0] > 0


def test_slack_only_where_unavoidable() -> None:
    """With a dominant slack weight, slack_i equals the shortfall left by full braking."""
    params = MpcParams(rho=2000.0)
    inp = MpcInput(Estimate(10.0, 0.05), Estimate(5.0, 0.05), 0.0, 20.0, 20.0)
    res = StochasticMpc(params).solve(inp)
    assert res.ok
    assert res.command_mps2 == pytest.approx(-6.0, abs=1e-3)
    # best headway reachable at each step: brake at a_min all the way
    full = StochasticMpc(params).build(inp)[3]
    p_max = full.p0 + full.Fp @ np.full(3, params.accel_min_mps2)
    for i, eps in enumerate(params.epsilon):
        need = 15.0 + math.sqrt(2 * full.var_p[i]) * erfinv(1 - 2 * eps)
        assert res.slack_m[i] == pytest.approx(max(need - p_max[i], 0.0), abs=1e-3)


@pytest.mark.parametrize('d', [12.0, 20.0, 30.0])
def test_first_action_monotone_in_variance(d: float) -> None:
    """With every eps_i <= 0.5, more uncertainty never gives a larger first acceleration."""
    mpc = StochasticMpc(MpcParams(epsilon=(0.2, 0.4, 0.5)))
    last = math.inf
    for var in [0.0, 0.1, 0.5, 1.0, 2.0, 4.0, 8.0]:
        res = mpc.solve(MpcInput(Estimate(d + 1.0, var), Estimate(d, var), 0.0, 18.0, 20.0))
        assert res.command_mps2 <= last + 1e-5
        last = res.command_mps2


def test_paper_eps_above_half_loosens_with_variance() -> None:
    """The paper's eps_3 = 0.6 > 0.5 gives a negative margin, so a larger variance can
    raise the first action (documented in the README)."""
    mpc = StochasticMpc()
    low = mpc.solve(MpcInput(Estimate(13.0, 0.1), Estimate(12.0, 0.1), 0.0, 18.0, 20.0))
    high = mpc.solve(MpcInput(Estimate(13.0, 4.0), Estimate(12.0, 4.0), 0.0, 18.0, 20.0))
    assert high.command_mps2 > low.command_mps2


def test_warm_start_does_not_change_answer() -> None:
    """A warm-started solve equals a cold solve of the same problem."""
    inp = MpcInput(Estimate(26.0, 0.7), Estimate(25.0, 0.6), 0.3, 17.0, 20.0)
    warm = StochasticMpc()
    warm.solve(MpcInput(Estimate(40.0, 0.1), Estimate(39.0, 0.1), 0.0, 17.0, 20.0))
    assert warm.solve(inp).command_mps2 == pytest.approx(StochasticMpc().solve(inp).command_mps2,
                                                         abs=1e-6)


def test_infeasible_speed_gives_braking_fallback() -> None:
    """A speed no acceleration can bring inside the limits falls back, never NaN or > 0."""
    mpc = StochasticMpc()
    res = mpc.solve(MpcInput(Estimate(50.0, 0.1), Estimate(50.0, 0.1), 0.0, 45.0, 20.0))
    assert res.status.startswith('fallback:')
    assert all(math.isfinite(a) and a <= 0 for a in res.accel_mps2)
    res = mpc.solve(MpcInput(Estimate(5.0, 0.1), Estimate(5.0, 0.1), 0.0, 45.0, 20.0))
    assert res.command_mps2 == -6.0   # inside d_s: the fallback brakes at a_min


def test_bad_inputs_raise_named_errors() -> None:
    """NaN speeds and negative variances raise InputError."""
    mpc = StochasticMpc()
    with pytest.raises(InputError):
        mpc.solve(MpcInput(Estimate(5.0, 0.1), Estimate(5.0, -0.1), 0.0, 10.0, 20.0))
    with pytest.raises(InputError):
        mpc.solve(MpcInput(Estimate(5.0, 0.1), Estimate(5.0, 0.1), 0.0, math.nan, 20.0))
    with pytest.raises(InputError):
        mpc.solve(MpcInput(Estimate(5.0, 0.1), Estimate(5.0, 0.1), 0.0, 10.0, math.inf))


@pytest.mark.parametrize(('kwargs', 'name'), [
    ({'horizon_steps': 0}, 'horizon_steps'), ({'step_s': 0.0}, 'step_s'),
    ({'epsilon': (0.0, 0.4, 0.6)}, 'epsilon'), ({'epsilon': (0.2, 0.4)}, 'epsilon'),
    ({'epsilon': (0.2, 0.4, 1.5)}, 'epsilon'), ({'accel_min_mps2': 1.0}, 'accel_min'),
    ({'accel_max_mps2': -1.0}, 'accel_m'), ({'speed_min_mps': 40.0}, 'speed_min'),
    ({'r1': 0.0}, 'r1'), ({'rho': -1.0}, 'rho'), ({'q2': math.nan}, 'q2'),
])
def test_parameter_validation(kwargs: dict[str, object], name: str) -> None:
    """Each invalid parameter raises ParameterError naming it."""
    with pytest.raises(ParameterError, match=name):
        MpcParams(**kwargs)  # type: ignore[arg-type]


def test_paper_defaults() -> None:
    """Defaults are the paper's values."""
    p = MpcParams()
    assert (p.horizon_steps, p.step_s, p.stop_distance_m, p.time_headway_s) == (3, 1.0, 15.0, 0.0)
    assert (p.r1, p.r2, p.q1, p.q2, p.rho) == (1.0, 5.0, 5.0, 1.0, 50.0)
    assert p.epsilon == (0.2, 0.4, 0.6)
    assert (p.speed_min_mps, p.speed_max_mps, p.accel_min_mps2, p.accel_max_mps2) == (0, 34, -6, 6)


def test_fast_build_equals_prop2_reference() -> None:
    """The precomputed QP data equal those assembled from the verbatim Prop. 2 recursion."""
    from acc_controller.mpc import safety_margins
    from acc_controller.prediction import predict

    rng = np.random.default_rng(5)
    for _ in range(50):
        params, inp = random_instance(rng)
        mpc = StochasticMpc(params)
        q, lower, upper, pred = mpc.build(inp)
        ref = predict(inp.prev, inp.cur, accel_prev_mps2=inp.accel_prev_mps2,
                      speed_mps=inp.speed_mps, horizon_steps=params.horizon_steps,
                      step_s=params.step_s, gap_s=inp.gap_s)
        for a, b in zip(pred[:8], ref[:8], strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        n = params.horizon_steps
        need = params.stop_distance_m + safety_margins(params, ref.var_p) - ref.p0 \
            + params.time_headway_s * ref.v0
        np.testing.assert_allclose(lower[:n], need, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(upper[n:2 * n], params.speed_max_mps - ref.v0)
        e0 = np.zeros(n)
        e0[0] = 1
        qa = 2 * (-params.r2 * inp.accel_prev_mps2 * e0
                  + params.q1 * ref.Fv.T @ (ref.v0 - inp.set_speed_mps)
                  + params.q2 * ref.Fr.T @ ref.r0)
        np.testing.assert_allclose(q[:n], qa, rtol=1e-10, atol=1e-9)


def test_paper_formulation_is_bit_for_bit_the_published_one() -> None:
    """``slack: paper, prediction: paper`` (the paper profile) gives exactly the plans the
    implementation gave before the profiles existed (recorded from commit 0bc80b6, in
    the same order, so the warm starts are the same too)."""
    golden = json.loads((DATA / 'paper_golden.json').read_text())['cases']
    assert len(golden) == 300
    mpc = StochasticMpc(profile_params('paper'))
    for case in golden:
        s = case['input']
        res = mpc.solve(MpcInput(Estimate(s['headway_prev_mean_m'], s['headway_prev_var_m2']),
                                 Estimate(s['headway_mean_m'], s['headway_var_m2']),
                                 s['accel_prev_mps2'], s['speed_mps'], s['set_speed_mps']))
        assert res.status == case['status']
        assert list(res.accel_mps2) == case['accel_mps2']
        assert list(res.slack_m) == case['slack_m']
        assert list(res.headway_var_m2) == case['headway_var_m2']


def _hard_reference(params: MpcParams, mpc: StochasticMpc, inp: MpcInput, tol: float
                    ) -> tuple[float, np.ndarray, float]:
    """The lexicographic problem solved independently: scipy's HiGHS LP for the least
    total slack, then Clarabel (via cvxpy) for the cost among the plans within the
    tolerance ``tol`` of it. Returns (least total slack, plan, first action)."""
    from scipy.optimize import linprog

    n, dt = params.horizon_steps, params.step_s
    q, lower, upper, pred = mpc.build(inp)
    A = mpc._A.toarray()
    # stage 1: min sum(delta) s.t. the QP's rows (an LP over x = [a, delta])
    c = np.concatenate([np.zeros(n), np.ones(n)])
    finite_l, finite_u = lower > -1e29, upper < 1e29
    A_ub = np.vstack([-A[finite_l], A[finite_u]])
    b_ub = np.concatenate([-lower[finite_l], upper[finite_u]])
    lp = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * (2 * n), method='highs')
    assert lp.status == 0, lp.message
    s_min = float(lp.fun)
    # stage 2: the paper's cost with sum(delta) <= S* + tol, explicit states
    a = cp.Variable(n)
    delta = cp.Variable(n)
    P = mpc._P.toarray()
    P = P + np.triu(P, 1).T
    x = cp.hstack([a, delta])
    cons = [A[finite_l] @ x >= lower[finite_l], A[finite_u] @ x <= upper[finite_u],
            cp.sum(delta) <= s_min + tol]
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(x, cp.psd_wrap(P)) + q @ x), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert prob.status == cp.OPTIMAL
    del dt, pred
    return s_min, np.array(a.value), float(a.value[0])


def test_least_slack_closed_form_equals_an_lp_solver() -> None:
    """S* of the closed form (hardest braking) equals HiGHS's LP optimum on seeded
    states, feasible and infeasible, with other horizons and time headways too."""
    rng = np.random.default_rng(11)
    infeasible = 0
    for _ in range(150):
        params, inp = random_instance(rng)
        params = replace(params, slack='priority')
        mpc = StochasticMpc(params)
        _q, lower, _u, _pred = mpc.build(inp)
        s_closed = mpc.minimal_slack(lower[:params.horizon_steps], inp.speed_mps)
        s_lp, _plan, _a0 = _hard_reference(params, mpc, inp, 0.0)
        assert s_closed == pytest.approx(s_lp, abs=1e-6)
        infeasible += s_lp > 1e-6
    assert 20 < infeasible < 130      # both kinds of state were tested


def test_priority_equals_the_hard_problem_where_it_is_feasible() -> None:
    """On seeded states where the hard chance-constrained problem is feasible, the
    priority plan is the hard problem's (Clarabel with delta = 0): first action within
    1e-3 m/s^2 and no constraint violated by more than the solver tolerance."""
    rng = np.random.default_rng(5)
    feasible = 0
    while feasible < 60:
        params, inp = random_instance(rng)
        params = replace(params, slack='priority', prediction='exact')
        mpc = StochasticMpc(params)
        s_min, plan, a0 = _hard_reference(params, mpc, inp, 0.0)
        if s_min > 0:
            continue
        feasible += 1
        res = mpc.solve(inp)
        assert res.ok, res.status
        assert res.command_mps2 == pytest.approx(a0, abs=1e-4)
        np.testing.assert_allclose(res.accel_mps2, plan, atol=1e-3)
        assert max(res.slack_m) < 1e-4


def test_priority_minimises_the_total_slack_where_infeasible() -> None:
    """On seeded infeasible states the priority plan's total slack is the LP's least
    one (within the tolerance), and its cost is the lexicographic reference's."""
    rng = np.random.default_rng(6)
    infeasible = 0
    while infeasible < 60:
        params, inp = random_instance(rng)
        params = replace(params, slack='priority', prediction='exact')
        mpc = StochasticMpc(params)
        s_min, plan, a0 = _hard_reference(params, mpc, inp, params.priority_tolerance_m)
        if s_min <= 1e-6:
            continue
        infeasible += 1
        res = mpc.solve(inp)
        assert res.ok, res.status
        assert sum(res.slack_m) <= s_min + 2 * params.priority_tolerance_m
        assert sum(res.slack_m) >= s_min - 1e-6
        if mpc.standstill_brakes:
            # the plan stops within its first step: commanded at a_min (see the test
            # below); the lexicographic plan itself stops exactly at Dt
            assert res.command_mps2 == params.accel_min_mps2
            assert a0 == pytest.approx((params.speed_min_mps - inp.speed_mps) / params.step_s,
                                       abs=1e-2)
        else:
            assert res.command_mps2 == pytest.approx(a0, abs=1e-2)


def test_paper_slack_is_outbid_where_priority_brakes_fully() -> None:
    """The tailgating state of the issue: 3 m behind a lead, 1 m/s faster, 9 m/s below
    v_s. The paper's L1 slack brakes only moderately; priority brakes at a_min."""
    inp = MpcInput(Estimate(3.5, 0.05), Estimate(3.0, 0.05), 0.0, 10.0, 19.0)
    paper = StochasticMpc(profile_params('paper')).solve(inp)
    safe = StochasticMpc(replace(profile_params('paper'), slack='priority')).solve(inp)
    assert paper.ok and safe.ok
    assert paper.command_mps2 > -3.0
    assert safe.command_mps2 == pytest.approx(-6.0, abs=1e-6)
    assert sum(safe.slack_m) < sum(paper.slack_m)


def test_next_warm_start_is_the_plan_shifted_one_step() -> None:
    """After a solve, the next warm start holds a_1..a_{N-1}, a_{N-1} (and the slacks
    shifted the same way)."""
    mpc = StochasticMpc()
    res = mpc.solve(MpcInput(Estimate(22.0, 0.5), Estimate(20.0, 0.5), 0.5, 18.0, 25.0))
    assert mpc._warm is not None
    x0 = mpc._warm[0]
    np.testing.assert_allclose(x0[:3], [*res.accel_mps2[1:], res.accel_mps2[-1]], atol=1e-9)
    np.testing.assert_allclose(np.maximum(x0[3:], 0), [*res.slack_m[1:], res.slack_m[-1]],
                               atol=1e-9)
    mpc.reset()
    assert mpc._warm is None


def test_a_failed_solve_does_not_poison_the_next() -> None:
    """A huge but finite variance ends at OSQP's iteration limit; the workspace is set up
    anew, so the next valid problem solves at once with the same plan as before."""
    mpc = StochasticMpc(profile_params('paper'))
    good = MpcInput(Estimate(40.0, 1.0), Estimate(40.0, 1.0), 0.0, 15.0, 20.0)
    first = mpc.solve(good)
    bad = mpc.solve(MpcInput(Estimate(10.0, 1e200), Estimate(8.0, 1e200), 0.0, 15.0, 20.0))
    assert bad.status.startswith('fallback') and mpc.rebuilds == 1
    again = mpc.solve(good)
    assert again.ok and again.command_mps2 == pytest.approx(first.command_mps2, abs=1e-6)


def test_priority_never_plans_positive_braking_when_below_v_min() -> None:
    """With v_min = 8 m/s and the ego at 1 m/s behind a close lead, no admissible plan
    exists: the result is a fallback that brakes, never full throttle marked solved."""
    params = replace(profile_params('paper'), slack='priority', prediction='exact',
                     speed_min_mps=8.0)
    res = StochasticMpc(params).solve(MpcInput(Estimate(6.0, 0.1), Estimate(5.0, 0.1), 0.0,
                                               1.0, 20.0))
    assert res.status.startswith('fallback')
    assert max(res.accel_mps2) <= 0.0


def test_priority_brakes_fully_to_a_standstill() -> None:
    """5 m behind a stopped lead at 5 m/s: the model's v_1 >= 0 row alone would cap the
    braking at -5 m/s^2 (stop exactly at Dt); with the constraint violated the command
    is a_min, and the rest of the plan is unchanged. Without a violation the cap
    stays (a gentle stop is not turned into full braking)."""
    params = replace(profile_params('paper'), slack='priority', prediction='exact')
    mpc = StochasticMpc(params)
    res = mpc.solve(MpcInput(Estimate(5.0, 0.01), Estimate(5.0, 0.01), 0.0, 5.0, 6.0))
    assert res.ok and res.command_mps2 == params.accel_min_mps2
    assert mpc.standstill_brakes == 1
    calm = StochasticMpc(params).solve(MpcInput(Estimate(60.0, 0.01), Estimate(60.0, 0.01),
                                                0.0, 1.0, 0.0))
    assert calm.ok and calm.command_mps2 > params.accel_min_mps2


def test_approach_speed_cap() -> None:
    """The comfortable-approach cap: off (+inf) at b = 0; v_l + sqrt(2 b room) on the
    gap's first-step quantile otherwise, v_l where there is no room; and a vehicle that
    follows the cap behind a constant lead decelerates at b (integrated here, an
    independent check of the formula's derivative)."""
    state = LeadState(0, 80.0, -16.0, 4.0, 0.0, 1.0)
    assert approach_speed_mps(MpcParams(), state, 28.0) == math.inf
    p = replace(MpcParams(), approach_decel_mps2=1.0, epsilon=(0.05, 0.4, 0.6),
                time_headway_s=0.5)
    z = math.sqrt(2.0) * float(erfinv(0.9))
    room = 80.0 - z * 2.0 - 15.0 - 0.5 * 12.0
    assert approach_speed_mps(p, state, 28.0) == pytest.approx(12.0 + math.sqrt(2.0 * room))
    assert approach_speed_mps(p, state._replace(gap_m=10.0), 28.0) == pytest.approx(12.0)
    # eps_1 > 0.5 has a negative quantile: the mean is used, never a gap above it
    wide = replace(p, epsilon=(0.6, 0.6, 0.6))
    assert approach_speed_mps(wide, state, 28.0) == pytest.approx(
        12.0 + math.sqrt(2.0 * (80.0 - 15.0 - 6.0)))
    # following the cap exactly behind a 12 m/s lead: deceleration b throughout
    exact = replace(p, time_headway_s=0.0)
    gap, v, dt, accels = 120.0, 28.0, 0.01, []
    v = approach_speed_mps(exact, LeadState(0, gap, 12.0 - v, 0.0, 0.0, 0.0), v)
    for _ in range(1500):
        gap += (12.0 - v) * dt
        v_new = approach_speed_mps(exact, LeadState(0, gap, 12.0 - v, 0.0, 0.0, 0.0), v)
        accels.append((v_new - v) / dt)
        v = v_new
        if v < 12.5:
            break
    assert np.median(accels) == pytest.approx(-1.0, abs=0.02)


def test_priority_stage_with_a_fixed_action_converges() -> None:
    """A second-stage QP of the ``safe`` profile recorded in closed loop: the least-slack
    stage fixed a_0 at a_min (l = u on its row), warm start from the previous plan.
    With OSQP's fixed rho it ran to the 20,000-iteration limit (and was then retried
    cold); with the profile's adaptive rho it is solved well within 2,000 iterations,
    to the plan Clarabel gives for the same QP at tight tolerances."""
    data = json.loads((DATA / 'priority_fixed_action_qp.json').read_text())
    q, lower, upper = (np.array(data[k]) for k in ('q', 'l', 'u'))
    mpc = StochasticMpc(profile_params('safe'))
    mpc._solver.update(q, lower, upper)
    mpc._solver.warm_start(np.array(data['x']), np.array(data['y']))
    res = mpc._solver.api.solve(raise_error=False)
    x = res.x
    assert res.info.status == 'solved' and res.info.iter < 2000
    fixed = dict(mpc._settings, adaptive_rho=False)
    fixed.pop('adaptive_rho_interval')
    old = osqp.OSQP()
    old.setup(mpc._P, q, mpc._A, lower, upper, **fixed)
    old.warm_start(x=np.array(data['x']), y=np.array(data['y']))
    assert old.solve(raise_error=False).info.status != 'solved'   # the failure it fixes
    z = cp.Variable(q.size)
    P = mpc._P.toarray()
    P = P + np.triu(P, 1).T
    finite = upper < 1e29
    cp.Problem(cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(P)) + q @ z),
               [mpc._A.toarray() @ z >= lower,
                mpc._A.toarray()[finite] @ z <= upper[finite]]).solve(
        solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    np.testing.assert_allclose(x[:3], z.value[:3], atol=1e-5)



def _replay(mpc: StochasticMpc, case: dict[str, object]) -> object:
    """One recorded solve of ``safe_replay.json`` on ``mpc``."""
    if 'state' in case:
        state = LeadState(*case['state'])  # type: ignore[misc]
        return mpc.solve_state(state, *case['args'])  # type: ignore[misc]
    prev, cur, a_prev, speed, set_speed = case['input']  # type: ignore[misc]
    return mpc.solve(MpcInput(Estimate(*prev), Estimate(*cur), a_prev, speed, set_speed))


REPLAY_FIELDS = ('accel_mps2', 'slack_m', 'speed_mps', 'headway_mean_m', 'headway_var_m2',
                 'rel_speed_mean_mps')


def _same_values(a: object, b: object) -> bool:
    """Equal element by element to the bit, NaN matching NaN and -0.0 not 0.0."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape or not np.array_equal(x, y, equal_nan=True):
        return False
    real = ~np.isnan(x)
    return bool(np.array_equal(np.signbit(x[real]), np.signbit(y[real])))


def _array_form(mpc: StochasticMpc, prior: HorizonPrior, a_prev: float, speed: float,
                set_speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(q, l, u, p0) as f4d24a5 built them, with NumPy arrays: the reference for the
    scalar loops that replaced them."""
    p, n = mpc.params, mpc.params.horizon_steps
    steps = np.arange(1, n + 1, dtype=float)
    qv = 2.0 * p.q1 * mpc._Fv.T @ np.ones(n)
    qr = 2.0 * p.q2 * mpc._Fr.T @ np.ones(n)
    erf = np.array([0.0 if e >= 1.0 else float(erfinv(1.0 - 2.0 * e)) for e in p.epsilon])
    unconstrained = np.flatnonzero(np.array(p.epsilon) >= 1.0)
    rel_k = prior.rel_speed_mps
    p0 = prior.gap_m + (rel_k * p.step_s) * steps
    q = np.concatenate([np.zeros(n), p.rho * np.ones(n)])
    q[:n] = qv * (speed - set_speed) + qr * rel_k
    q[0] -= 2.0 * p.r2 * a_prev
    lower = np.concatenate([np.zeros(n), np.zeros(n), p.accel_min_mps2 * np.ones(n),
                            np.zeros(n)])
    upper = np.concatenate([OSQP_INFTY * np.ones(n), np.zeros(n),
                            p.accel_max_mps2 * np.ones(n), OSQP_INFTY * np.ones(n)])
    with np.errstate(invalid='ignore'):
        lower[:n] = np.sqrt(2.0 * np.array(prior.var_p)) * erf + (
            p.stop_distance_m + p.time_headway_s * speed) - p0
    if unconstrained.size:
        lower[unconstrained] = -OSQP_INFTY
    lower[n:2 * n] = p.speed_min_mps - speed
    if p.slack == 'priority':
        upper[n:2 * n] = np.maximum(p.speed_max_mps,
                                    speed + p.accel_min_mps2 * p.step_s * steps) - speed
    else:
        upper[n:2 * n] = p.speed_max_mps - speed
    np.clip(lower, -OSQP_INFTY, OSQP_INFTY, out=lower)
    np.clip(upper, -OSQP_INFTY, OSQP_INFTY, out=upper)
    return q, lower, upper, p0


def test_scalar_vectors_are_the_array_form_to_the_bit() -> None:
    """The QP's vectors, least slack, plan slack and predicted means built with scalar
    loops equal, to the bit, the NumPy array expressions they replaced (f4d24a5), on
    any machine (both sides use the same BLAS for the matrix products): horizons of 1
    to 10 steps, unconstrained steps (eps = 1), both slack forms, and variances that
    are 0, huge, infinite, negative or NaN."""
    rng = np.random.default_rng(11)
    strange = [0.0, 1e300, math.inf, -1.0, math.nan]
    checked = 0
    for n in (1, 2, 3, 8, 10):
        for slack in ('paper', 'priority'):
            eps = tuple(float(e) for e in rng.choice([0.05, 0.2, 0.5, 1.0], size=n))
            params = replace(MpcParams(), horizon_steps=n, epsilon=eps, slack=slack,
                             time_headway_s=float(rng.choice([0.0, 1.2])))
            mpc = StochasticMpc(params)
            for _ in range(60):
                var_p = tuple(float(v) for v in rng.uniform(0.0, 40.0, n))
                if rng.random() < 0.3:
                    var_p = tuple(float(rng.choice(strange)) if rng.random() < 0.5 else v
                                  for v in var_p)
                prior = HorizonPrior(float(rng.uniform(0.0, 60.0)),
                                     float(rng.uniform(-15.0, 8.0)), 1.0, var_p,
                                     tuple([1.0] * n))
                args = (float(rng.uniform(-6.0, 6.0)), float(rng.uniform(0.0, 60.0)),
                        float(rng.uniform(5.0, 35.0)))
                q, lower, upper, pred = mpc.build_prior(prior, *args)
                ref = _array_form(mpc, prior, *args)
                for got, want in zip((q, lower, upper, pred.p0), ref, strict=True):
                    assert _same_values(got, want)
                g = mpc.hardest_braking(args[1])
                need = lower[:n] - mpc._safety @ np.array(g)
                need[lower[:n] <= -OSQP_INFTY] = 0.0
                assert _same_values(mpc.least_slack(lower[:n], args[1])[0],
                                    np.maximum(need, 0.0))
                assert _same_values(mpc.minimal_slack(lower[:n], args[1]),
                                    float(np.maximum(need, 0.0).sum()))
                if not np.isnan(lower).any():
                    braked = mpc.standstill_brakes
                    res = mpc.solve_prior(prior, *args)
                    a = np.array(res.accel_mps2)
                    # (a plan braked to standstill keeps the slack of the plan before)
                    if res.ok and slack == 'priority' and mpc.standstill_brakes == braked:
                        drop = lower[:n] - mpc._safety @ a
                        drop[lower[:n] <= -OSQP_INFTY] = 0.0
                        assert _same_values(res.slack_m, np.maximum(drop, 0.0))
                    means = np.concatenate([np.full(n, args[1]), pred.p0,
                                            np.full(n, prior.rel_speed_mps)]) + mpc._F_all @ a
                    assert _same_values(res.speed_mps + res.headway_mean_m
                                        + res.rel_speed_mean_mps, means)
                    checked += 1
    assert checked > 400


def test_safe_profile_replays_the_previous_release() -> None:
    """The ``slack: priority`` solves recorded at f4d24a5 (scripts/mpc_replay_fixture.py),
    solved again in the same order: the same status, forced actions and least slack,
    and the same plans and predictions at the solver's tolerance.

    On the machine that replaced the array form with scalar loops the replay is exact
    (the fixture written by the new code is byte for byte the recorded one). The bound
    is OSQP's, not the last bit, because the plans are a platform's: a 3x3 product
    that another BLAS kernel rounds one ulp differently moves a plan by about 1e-6
    through the solver's iterations; the vectors themselves are compared to the bit by
    :func:`test_scalar_vectors_are_the_array_form_to_the_bit`."""
    data = json.loads((DATA / 'safe_replay.json').read_text())
    forced_seen = set()
    for name, prediction in (('closed_loop', 'filter'), ('lead_states', 'filter'),
                             ('two_point', 'exact')):
        mpc = StochasticMpc(replace(profile_params('safe'), prediction=prediction))
        assert data[name]
        for case in data[name]:
            res = _replay(mpc, case)
            assert res.status == case['status']   # type: ignore[attr-defined]
            assert mpc.last_forced_steps == case['forced_steps']
            forced_seen.add(case['forced_steps'])
            assert mpc.last_minimal_slack_m == pytest.approx(case['least_slack_m'], abs=1e-6)
            for field in REPLAY_FIELDS:
                np.testing.assert_allclose(getattr(res, field), case[field], rtol=1e-6,
                                           atol=1e-4, err_msg=f'{name}: {field}')
            assert res.cost == pytest.approx(case['cost'], rel=1e-5, abs=1e-4)  # type: ignore[attr-defined]
    assert forced_seen == {0, 1, 2, 3}    # every branch: free, partly and wholly forced


def test_direct_osqp_calls_give_the_public_api_plans() -> None:
    """The installed osqp (pinned in requirements.txt) is one whose compiled workspace
    the MPC drives directly, and that gives exactly the plans of osqp's public wrapper
    on the same sequence of solves: the recorded ones, and solves OSQP cannot solve
    (the paper's hard speed limit below the speed: primal infeasible, a fallback and a
    rebuilt workspace), after which both go on alike."""
    from acc_controller.mpc import DIRECT_OSQP_VERSIONS

    assert osqp.__version__ in DIRECT_OSQP_VERSIONS
    data = json.loads((DATA / 'safe_replay.json').read_text())
    for profile in ('safe', 'paper'):
        direct = StochasticMpc(replace(profile_params(profile), prediction='exact'))
        public = StochasticMpc(replace(profile_params(profile), prediction='exact'))
        public.use_public_osqp()
        assert direct.direct_osqp and not public.direct_osqp
        cases = data['two_point'][:60]
        absurd = {'input': [[20.0, 0.5], [21.0, 0.5], 0.0, 60.0, 20.0]}   # v_k 60 > 34
        for i, case in enumerate(cases + [absurd] + cases[:20] + [absurd] + cases[20:40]):
            a, b = _replay(direct, case), _replay(public, case)
            same = replace(a, solve_time_us=0.0) == replace(b, solve_time_us=0.0)  # type: ignore[type-var]
            assert same or repr(replace(a, solve_time_us=0.0)) == repr(  # type: ignore[type-var]
                replace(b, solve_time_us=0.0)), i                         # type: ignore[type-var]
        assert direct.rebuilds == public.rebuilds
        if profile == 'paper':
            assert direct.rebuilds == 2 and direct.direct_osqp     # rebuilt, still direct
            assert not public.direct_osqp                          # and still public


def test_scalar_helpers_match_numpy() -> None:
    """The scalar loops' sum and positive part are NumPy's to the bit: the sum in
    NumPy's order for 1 to 12 terms (left to right below 8, pairwise from 8), the
    positive part +0.0 for -0.0 and NaN for NaN, as ``np.maximum(x, 0.0)``."""
    from acc_controller.mpc import _positive_part, _total

    rng = np.random.default_rng(3)
    for size in range(1, 13):
        for _ in range(200):
            values = (rng.uniform(0.0, 1.0, size) * 10.0 ** rng.uniform(-8, 8, size)).tolist()
            assert _same_values(_total(values), float(np.sum(values)))
    for value in (-0.0, 0.0, -1.0, 2.5, math.nan, math.inf, -math.inf, 1e-320):
        assert _same_values(_positive_part(value), np.maximum(value, 0.0))
