"""``acc bench`` MPC entries: whole control ticks of both profiles, and one OSQP step
against other formulations of the same QP.

Whole control ticks of both profiles in the same run (``tick_safe``, ``tick_paper``):
``Supervisor.tick`` on closed-loop car following (the batch's synthetic lead traces, the
plant without rendering, estimates = truth plus an AR(1) error of 0.3 m), timed per
tick. The inputs reach the supervisor as they reach the node: each frame's estimate and
odometry, then ``fuse_ready`` (the node calls it in its message callbacks, so the
filter fuses every estimate as it arrives; ``filter_update_safe`` times those that fuse
a distance, an in-range estimate).
A ``safe`` tick is then the prediction to the command's time, the closed-form least
slack and the QP; a ``paper`` tick the history selection and the QP.
``tick_safe_with_update`` is each tick plus the fusion of the estimate just before it:
the issue's "filter update + both solves". Each case's first tick is a new controller's
first, on a cold OSQP workspace (no warm start, rho not yet adapted), and takes several
times a warm one (a track restarted on a warm solver costs far less). The cases are
short, so these ticks are a far larger share of the bench's ticks than of a drive's (one
per controller start) and set its p99: ``tick_safe_with_update_first`` times them
alone, ``tick_safe_with_update_steady`` the rest (every tick after its case's first).
``*_single_model``: the same with the
previous release's filter (one quiet motion model, the error's 1 s correlation), the
baseline of the interacting multiple model. ``*_public_osqp``: the same ticks with OSQP
driven through its public wrapper only (``StochasticMpc.use_public_osqp``), the baseline
of the package's direct calls to the compiled workspace. ``*_pure_python``: the same
ticks with the interpreted modules (a subprocess with ``ACC_CONTROLLER_NATIVE=0``), the
baseline of the compiled core (:mod:`acc_controller.native`) where it is active;
``controller_core`` says which core the other entries ran.

Baselines in the same run, on the same random states: rebuilding the QP with cvxpy every
step (Clarabel), a parametrized (DPP) cvxpy problem (Clarabel), and pydrake's
MathematicalProgram (the paper's tool) when the ``drake`` package is installed, each at
its default tolerances. Accuracy: every method's first action against Clarabel run at
tight tolerances (1e-10) on the baseline states.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

from acc_controller.mpc import MpcInput, StochasticMpc
from acc_controller.params import MpcParams
from acc_controller.prediction import Estimate


def random_states(n: int, seed: int = 0) -> list[MpcInput]:
    """Plausible car-following states."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        d = float(rng.uniform(3, 40))
        dv = float(rng.uniform(-6, 6))
        out.append(MpcInput(Estimate(d - dv, float(rng.uniform(0.01, 3))),
                            Estimate(d, float(rng.uniform(0.01, 3))), float(rng.uniform(-3, 3)),
                            float(rng.uniform(0, 34)), float(rng.uniform(10, 30))))
    return out


def stats(us: list[float]) -> dict[str, float]:
    """Median and p99 in microseconds."""
    arr = np.array(us)
    return {'median_us': float(np.median(arr)), 'p99_us': float(np.percentile(arr, 99)),
            'mean_us': float(arr.mean()), 'n': int(arr.size)}


def bench_osqp(states: list[MpcInput]) -> tuple[dict[str, float], dict[str, float], list[float]]:
    """Our controller: one setup, then per state build q/l/u + update + warm-started solve.

    Returns stats of update + solve (the OSQP part) and of the whole step."""
    mpc = StochasticMpc()
    solve, total, firsts = [], [], []
    for s in states:
        t0 = time.perf_counter()
        res = mpc.solve(s)
        total.append((time.perf_counter() - t0) * 1e6)
        solve.append(res.solve_time_us)
        firsts.append(res.command_mps2)
    return stats(solve), stats(total), firsts


def _cvxpy_problem(params: MpcParams, mpc: StochasticMpc, inp: MpcInput | None) -> Any:
    """The same QP in cvxpy: with ``inp``, its data as constants; without, as parameters
    (DPP). Returns (problem, x, (q, l, u))."""
    import cvxpy

    cp: Any = cvxpy
    n = params.horizon_steps
    x = cp.Variable(2 * n)
    P = mpc._P.toarray()
    P = P + np.triu(P, 1).T
    A = mpc._A.toarray()
    q: Any
    lo: Any
    up: Any
    if inp is None:
        # DPP: infinite bounds are replaced by large finite ones when solving
        q, lo, up = cp.Parameter(2 * n), cp.Parameter(4 * n), cp.Parameter(4 * n)
        cons = [A @ x >= lo, A @ x <= up]
    else:
        q, lo, up, _ = mpc.build(inp)
        lower_ok = np.isfinite(lo) & (lo > -1e29)
        upper_ok = np.isfinite(up) & (up < 1e29)
        cons = [A[lower_ok] @ x >= lo[lower_ok], A[upper_ok] @ x <= up[upper_ok]]
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(x, cp.psd_wrap(P)) + q @ x), cons)
    return prob, x, (q, lo, up)


def tight_reference(states: list[MpcInput], mpc: StochasticMpc) -> list[float]:
    """First actions from Clarabel at tight tolerances (not timed): the yardstick for
    every method's accuracy, since the baselines run at their default tolerances."""
    import cvxpy as cp

    out = []
    for s in states:
        prob, x, _ = _cvxpy_problem(mpc.params, mpc, s)
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        out.append(float(x.value[0]))
    return out


def bench_cvxpy_rebuild(states: list[MpcInput],
                        mpc: StochasticMpc) -> tuple[dict[str, float], list[float]]:
    """Build and solve a new cvxpy problem every step."""
    import cvxpy as cp

    times, firsts = [], []
    for s in states:
        t0 = time.perf_counter()
        prob, x, _ = _cvxpy_problem(mpc.params, mpc, s)
        prob.solve(solver=cp.CLARABEL)
        times.append((time.perf_counter() - t0) * 1e6)
        firsts.append(float(x.value[0]))
    return stats(times), firsts


def bench_cvxpy_dpp(states: list[MpcInput],
                    mpc: StochasticMpc) -> tuple[dict[str, float], list[float]]:
    """One parametrized cvxpy problem; per step set parameters and solve."""
    import cvxpy as cp

    prob, x, (q, lo, up) = _cvxpy_problem(mpc.params, mpc, None)
    times, firsts = [], []
    for s in states:
        qv, lv, uv, _ = mpc.build(s)
        t0 = time.perf_counter()
        q.value, lo.value, up.value = qv, np.maximum(lv, -1e6), np.minimum(uv, 1e6)
        prob.solve(solver=cp.CLARABEL)
        times.append((time.perf_counter() - t0) * 1e6)
        firsts.append(float(x.value[0]))
    return stats(times), firsts


def bench_drake(states: list[MpcInput],
                mpc: StochasticMpc) -> tuple[dict[str, float], list[float]] | None:
    """pydrake MathematicalProgram built per step (as the paper's setup would)."""
    try:
        from pydrake.solvers import MathematicalProgram, Solve
    except ImportError:
        return None
    n = mpc.params.horizon_steps
    P = mpc._P.toarray()
    P = P + np.triu(P, 1).T
    A = mpc._A.toarray()
    times, firsts = [], []
    for s in states:
        qv, lv, uv, _ = mpc.build(s)
        t0 = time.perf_counter()
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(2 * n, 'x')
        prog.AddQuadraticCost(P, qv, x, is_convex=True)
        prog.AddLinearConstraint(A, np.where(lv > -1e29, lv, -np.inf),
                                 np.where(uv < 1e29, uv, np.inf), x)
        result = Solve(prog)
        times.append((time.perf_counter() - t0) * 1e6)
        firsts.append(float(result.GetSolution(x)[0]))
    return stats(times), firsts


def closed_loop_ticks(profile: str, cases: int, seed: int = 1, *,
                      public_osqp: bool = False, single_model: bool = False
                      ) -> dict[str, dict[str, float]]:
    """Time ``Supervisor.tick`` of ``profile`` on closed-loop car following, and each
    estimate's fusion (``public_osqp``: the baseline through osqp's public wrapper only;
    ``single_model``: the previous release's filter). Returns the ``tick``, ``update``
    and ``tick_with_update`` statistics, and the last split into each case's ``first``
    tick and the ``steady`` ones after it."""
    from acc_bringup.batch import generated_scenarios
    from acc_controller.lead_filter import LeadFilterParams
    from acc_controller.profiles import profile_params
    from acc_controller.supervisor import Supervisor, SupervisorParams
    from acc_msgs_py.lead_status import LeadStatus
    from acc_sim.simcore import SimCore

    rng = np.random.default_rng(seed)
    scenarios, _ = generated_scenarios(cases, source='synthetic', seed=seed, duration_s=30.0)
    times, updates, with_update, fallbacks = [], [], [], 0
    first: list[float] = []         # each case's first tick (with its fusion)
    steady: list[float] = []        # every tick after it
    filter_params = (LeadFilterParams(manoeuvre_accel_std_mps2=0.0,
                                      measurement_correlation_s=1.0)
                     if single_model else LeadFilterParams())
    for sc in scenarios:
        core = SimCore(sc, None, render=False)
        sup = Supervisor(profile_params(profile),
                         SupervisorParams(set_speed_mps=sc.set_speed_mps), filter_params)
        if public_osqp:
            assert isinstance(sup.mpc, StochasticMpc)
            sup.mpc.use_public_osqp()
        err = 0.0
        ticks = 0
        while not core.done:
            f = core.frame()
            err = 0.9 * err + rng.normal(0.0, 0.3 * math.sqrt(1 - 0.81))
            # an estimate is never below 0 (perception's input contract)
            sup.add_estimate(f.stamp_ns, max(f.headway_m + err, 0.05), 0.09)
            sup.set_speed(f.stamp_ns, f.ego.speed_mps)
            t0 = time.perf_counter()
            fused = sup.fuse_ready()
            update_us = (time.perf_counter() - t0) * 1e6
            if any(r.status is LeadStatus.IN_RANGE for r in fused):
                updates.append(update_us)    # a distance fused (beyond-range reads cost less)
            if f.is_control_tick:
                t0 = time.perf_counter()
                r = sup.tick(f.stamp_ns)
                times.append((time.perf_counter() - t0) * 1e6)
                with_update.append(times[-1] + update_us)
                (steady if ticks else first).append(with_update[-1])
                ticks += 1
                fallbacks += r.status.fallback
                core.set_command(r.accel_mps2)
            core.advance()
    tick: dict[str, float] = {**stats(times), 'fallback_ticks': fallbacks}
    return {'tick': tick, 'update': stats(updates), 'tick_with_update': stats(with_update),
            'first': stats(first), 'steady': stats(steady)}


PROFILES = ('safe', 'paper')

_PURE = ('import json, sys\n'
         'from acc_bringup.benchmarks.mpc import PROFILES, closed_loop_ticks\n'
         'print(json.dumps({p: closed_loop_ticks(p, int(sys.argv[1])) for p in PROFILES}))')


def pure_python_ticks(cases: int) -> dict[str, Any]:
    """The ``*_pure_python`` entries: both profiles' ticks in a fresh interpreter that
    keeps the interpreted modules, or why they were not measured."""
    from acc_controller import NATIVE

    if not NATIVE.active:
        return {'pure_python': f'not measured: every entry ran interpreted ({NATIVE.reason})'}
    env = {**os.environ, 'ACC_CONTROLLER_NATIVE': '0'}
    proc = subprocess.run([sys.executable, '-c', _PURE, str(cases)], env=env,
                          capture_output=True, text=True, timeout=1800, check=False)
    if proc.returncode != 0:
        return {'pure_python': f'failed: {proc.stderr.strip()[-500:]}'}
    timed = json.loads(proc.stdout.strip().splitlines()[-1])
    return {'tick_safe_pure_python': timed['safe']['tick'],
            'tick_safe_with_update_pure_python': timed['safe']['tick_with_update'],
            'filter_update_safe_pure_python': timed['safe']['update'],
            'tick_paper_pure_python': timed['paper']['tick']}


def run(quick: bool = False) -> dict[str, Any]:
    """Every MPC entry (``quick``: fewer states and cases, the same entries)."""
    n_states, n_base, n_cases = (300, 50, 2) if quick else (10_000, 1000, 56)
    states = random_states(n_states)
    ours, ours_total, ours_first = bench_osqp(states)
    mpc = StochasticMpc()
    base = states[:n_base]
    from acc_controller import NATIVE

    results: dict[str, Any] = {'states': n_states, 'baseline_states': n_base,
                               'tick_cases': n_cases, 'controller_core': NATIVE.reason,
                               'osqp_update_solve': ours, 'osqp_full_step': ours_total}
    for profile in PROFILES:
        timed = closed_loop_ticks(profile, n_cases)
        results[f'tick_{profile}'] = timed['tick']
        results[f'tick_{profile}_public_osqp'] = closed_loop_ticks(
            profile, n_cases, public_osqp=True)['tick']
        if profile == 'safe':
            single = closed_loop_ticks(profile, n_cases, single_model=True)
            results.update(tick_safe_with_update=timed['tick_with_update'],
                           tick_safe_with_update_steady=timed['steady'],
                           tick_safe_with_update_first=timed['first'],
                           filter_update_safe=timed['update'],
                           tick_safe_single_model=single['tick'],
                           tick_safe_with_update_single_model=single['tick_with_update'],
                           filter_update_safe_single_model=single['update'])
    results.update(pure_python_ticks(n_cases))
    reference = np.array(tight_reference(base, mpc))
    agree: dict[str, float] = {
        'osqp': float(np.max(np.abs(np.array(ours_first[:len(base)]) - reference)))}
    for name, fn in (('cvxpy_rebuild', bench_cvxpy_rebuild), ('cvxpy_dpp', bench_cvxpy_dpp),
                     ('pydrake', bench_drake)):
        out = fn(base, mpc)
        if out is None:
            results[name] = 'not installed (pip install drake: requirements-bench.txt)'
            continue
        results[name], firsts = out
        agree[name] = float(np.max(np.abs(np.array(firsts) - reference)))
    results['max_first_action_error_vs_tight_clarabel_mps2'] = agree
    return results
