"""The lead-state Kalman filter: covariance against Monte Carlo, dropouts, outliers,
the first-frame start and late estimates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acc_controller.errors import InputError, ParameterError
from acc_controller.lead_filter import LeadFilter, LeadFilterParams, horizon_variances

NS = 1_000_000_000
T = 0.1


def _simulate(rng: np.random.Generator, params: LeadFilterParams, frames: int,
              sigma: float, ego_accel: float) -> tuple[np.ndarray, np.ndarray]:
    """One synthetic lead and its estimates drawn from the filter's own model: lead
    acceleration white per frame, the estimate error a Gauss-Markov process of variance
    sigma^2 plus a small white part. Returns (true (d, r) per frame, estimates)."""
    q = params.lead_accel_std_mps2
    phi = math.exp(-T / params.measurement_correlation_s)
    d, r = 30.0, rng.normal(0.0, params.initial_rel_speed_std_mps)
    b = rng.normal(0.0, sigma)
    truth, z = [], []
    for k in range(frames):
        if k:
            w = rng.normal(0.0, q)
            d += T * r + 0.5 * T * T * (w - ego_accel)
            r += T * (w - ego_accel)
            b = phi * b + rng.normal(0.0, sigma * math.sqrt(1 - phi * phi))
        truth.append((d, r))
        z.append(d + b + rng.normal(0.0, math.sqrt(params.white_measurement_var_m2)))
    return np.array(truth), np.array(z)


def test_covariance_matches_monte_carlo() -> None:
    """Over 1500 synthetic leads drawn from the filter's model, the errors of the gap and
    relative speed after 4 s have the covariance the filter reports (within sampling
    error), and their means are 0. The leads' acceleration is the quiet model's, so the
    single quiet filter is checked (the manoeuvring model's mixture is checked against
    an independent IMM below)."""
    params = LeadFilterParams(gate_nis=1e9, manoeuvre_accel_std_mps2=0.0)
    sigma, frames, ego_accel = 0.8, 40, -1.5
    rng = np.random.default_rng(42)
    errors, cov = [], None
    for _ in range(1500):
        truth, z = _simulate(rng, params, frames, sigma, ego_accel)
        f = LeadFilter(params)
        for k in range(frames):
            f.update(int(round(k * T * NS)), float(z[k]),
                     sigma * sigma, ego_accel)
        s = f.state
        assert s is not None
        errors.append((s.gap_m - truth[-1, 0], s.rel_speed_mps - truth[-1, 1]))
        cov = (s.p_dd, s.p_dr, s.p_rr)
    e = np.array(errors)
    emp = np.cov(e.T)
    assert cov is not None
    assert emp[0, 0] == pytest.approx(cov[0], rel=0.12)
    assert emp[1, 1] == pytest.approx(cov[2], rel=0.12)
    assert emp[0, 1] == pytest.approx(cov[1], abs=0.12 * math.sqrt(cov[0] * cov[2]))
    assert abs(e[:, 0].mean()) < 3 * math.sqrt(cov[0] / len(e))
    assert abs(e[:, 1].mean()) < 3 * math.sqrt(cov[2] / len(e))
    # correlated errors: the filter does not claim to know the gap much better than one
    # estimate does (averaging cannot remove an error that persists for 1 s)
    assert cov[0] > 0.3 * sigma * sigma


def test_first_estimate_starts_the_filter() -> None:
    """The first estimate gives a state at once: its gap, relative speed 0 with the wide
    prior, and the estimate's own variance (plus the white part) on the gap."""
    f = LeadFilter()
    assert f.state is None
    assert f.update(5 * NS, 12.0, 0.25, 0.0)
    s = f.state
    assert s is not None and (s.stamp_ns, s.gap_m, s.rel_speed_mps) == (5 * NS, 12.0, 0.0)
    assert s.p_rr == pytest.approx(f.params.initial_rel_speed_std_mps ** 2)
    assert s.p_dd == pytest.approx(0.25 + f.params.white_measurement_var_m2)
    with pytest.raises(InputError):
        LeadFilter().state_at(0, 0.0)


def test_dropout_is_predicted_with_growing_covariance() -> None:
    """Without estimates the state moves with its relative speed and the ego's
    acceleration, and the covariance grows with the gap in time."""
    f = LeadFilter()
    for k in range(30):
        f.update(int(round(k * T * NS)), 30.0 - 2.0 * k * T, 0.09, 0.0)   # closing at 2 m/s
    s = f.state
    assert s is not None and s.rel_speed_mps == pytest.approx(-2.0, abs=0.3)
    later = [f.predicted(s.stamp_ns + int(dt * NS), 0.0) for dt in (0.2, 0.5, 1.0)]
    assert later[-1].gap_m == pytest.approx(s.gap_m + s.rel_speed_mps * 1.0, abs=1e-9)
    assert s.p_dd < later[0].p_dd < later[1].p_dd < later[2].p_dd
    assert s.p_rr < later[0].p_rr < later[1].p_rr < later[2].p_rr
    braking = f.predicted(s.stamp_ns + NS, -2.0)       # the ego brakes: the gap grows
    assert braking.gap_m == pytest.approx(later[-1].gap_m + 1.0, abs=1e-9)
    assert braking.rel_speed_mps == pytest.approx(s.rel_speed_mps + 2.0, abs=1e-9)


def test_outlier_is_gated_counted_and_a_persistent_change_restarts() -> None:
    """One estimate 20 m off is rejected and counted; the state is unchanged but for the
    prediction. Three in a row (a new lead) restart the filter from the newest."""
    f = LeadFilter()
    for k in range(20):
        f.update(int(round(k * T * NS)), 25.0, 0.09, 0.0)
    before = f.state
    assert before is not None
    assert not f.update(int(round(20 * T * NS)), 45.0, 0.09, 0.0)
    assert f.outliers == 1 and f.reinits == 0
    assert f.state is not None and f.state.gap_m == pytest.approx(before.gap_m, abs=0.05)
    assert f.update(int(round(21 * T * NS)), 25.0, 0.09, 0.0)
    for k in range(22, 25):
        f.update(int(round(k * T * NS)), 45.0, 0.09, 0.0)
    assert f.outliers == 4 and f.reinits == 1
    assert f.state is not None and f.state.gap_m == 45.0 and f.state.rel_speed_mps == 0.0


def test_a_much_closer_estimate_restarts_at_once() -> None:
    """An estimate far closer than predicted (a lead entering the range, a cut-in) is
    not dismissed: the filter restarts from it at once, and counts it."""
    f = LeadFilter()
    for k in range(20):
        f.update(int(round(k * T * NS)), 26.5, 0.5, 0.0)       # a saturated far reading
    assert f.update(int(round(20 * T * NS)), 18.0, 0.1, 0.0)
    assert (f.outliers, f.reinits) == (1, 1)
    assert f.state is not None and f.state.gap_m == 18.0


def test_late_and_bad_estimates() -> None:
    """An estimate older than the filter's time is counted, not fused; NaN is an
    InputError."""
    f = LeadFilter()
    f.update(NS, 20.0, 0.1, 0.0)
    assert not f.update(NS // 2, 10.0, 0.1, 0.0)
    assert f.late == 1 and f.state is not None and f.state.gap_m == 20.0
    with pytest.raises(InputError):
        f.update(2 * NS, math.nan, 0.1, 0.0)
    with pytest.raises(InputError):
        f.update(2 * NS, 20.0, -1.0, 0.0)


def test_horizon_variances_are_the_exact_propagation() -> None:
    """Over the horizon the (gap, relative speed) covariance follows F P F^T + Q with the
    correlation kept, checked against the matrix form."""
    f = LeadFilter()
    for k in range(10):
        f.update(int(round(k * T * NS)), 20.0 - 0.3 * k, 0.2, 0.5)
    s = f.state
    assert s is not None
    var_p, var_rel = horizon_variances(s, 3, 1.0, 1.0)
    P = np.array([[s.p_dd, s.p_dr], [s.p_dr, s.p_rr]])
    F = np.array([[1.0, 1.0], [0.0, 1.0]])
    Q = np.array([[0.25, 0.5], [0.5, 1.0]])
    for i in range(3):
        P = F @ P @ F.T + Q
        assert var_p[i] == pytest.approx(P[0, 0])
        assert var_rel[i] == pytest.approx(P[1, 1])


@pytest.mark.parametrize('kwargs', [{'lead_accel_std_mps2': 0.0}, {'gate_nis': -1.0},
                                    {'reinit_after_rejections': 0},
                                    {'measurement_correlation_s': math.inf},
                                    {'delay_compensation_s': -0.1},
                                    {'rel_speed_floor_window_s': -1.0},
                                    {'manoeuvre_accel_std_mps2': 0.5},
                                    {'manoeuvre_accel_std_mps2': -4.0},
                                    {'manoeuvre_onset_per_s': 0.0},
                                    {'manoeuvre_end_per_s': math.nan}])
def test_parameters_validated(kwargs: dict[str, float]) -> None:
    """Each bad setting is a ParameterError naming it."""
    with pytest.raises(ParameterError, match=next(iter(kwargs))):
        LeadFilterParams(**kwargs)  # type: ignore[arg-type]


def test_covariance_stays_psd_after_a_useless_estimate() -> None:
    """A first estimate with variance 1e16 (taken as the 1e4 m^2 bound) and ordinary
    ones after it: the (gap, relative speed, error) covariance stays positive
    semi-definite (Joseph form)."""
    f = LeadFilter()
    f.update(0, 20.0, 1e16, 0.0)
    for k in range(1, 30):
        f.update(int(round(k * T * NS)), 20.0 - 0.2 * k, 1.0 if k % 7 else 1e9, -0.5)
        full = f.full
        assert full is not None
        P = np.array([[full.dd, full.dr, full.db], [full.dr, full.rr, full.rb],
                      [full.db, full.rb, full.bb]])
        assert np.linalg.eigvalsh(P).min() > -1e-9 * max(1.0, np.abs(P).max())


def test_rejected_outlier_leaves_the_error_model_alone() -> None:
    """A rejected (far) outlier with a tiny claimed variance does not reset the
    measurement-error state: the next good estimate sees the same model."""
    def run(outlier_var: float) -> float:
        f = LeadFilter()
        for k in range(20):
            f.update(int(round(k * T * NS)), 25.0, 1.0, 0.0)
        assert not f.update(int(round(20 * T * NS)), 60.0, outlier_var, 0.0)
        f.update(int(round(21 * T * NS)), 25.0, 1.0, 0.0)
        assert f.state is not None
        return f.state.p_dd
    assert run(1e-6) == pytest.approx(run(4.0), rel=1e-9)


def test_closer_restart_keeps_the_closing_speed() -> None:
    """A lead closing at 8 m/s, then one estimate far closer than predicted: the gap
    restarts there, the relative speed keeps its mean (still closing), wider."""
    f = LeadFilter()
    for k in range(30):
        f.update(int(round(k * T * NS)), 50.0 - 0.8 * k, 0.09, 0.0)
    before = f.state
    assert before is not None and before.rel_speed_mps == pytest.approx(-8.0, abs=0.5)
    assert f.update(int(round(30 * T * NS)), before.gap_m - 0.8 - 6.0, 0.09, 0.0)
    after = f.state
    assert after is not None and f.reinits == 1
    assert after.rel_speed_mps == pytest.approx(before.rel_speed_mps, abs=1e-9)
    assert after.p_rr > before.p_rr + 50


@pytest.mark.parametrize('sigma', [0.3, 11.0])
def test_planning_state_floors_on_an_uninformative_reading(sigma: float) -> None:
    """20 s of a reading that never changes (15 m, the firetruck in rain does this at
    sigma 11 m): the filter's own state grows confident of the gap and of a relative
    speed of about 0, but the state the controller plans from keeps the gap variance at
    sigma^2 and the relative-speed variance at sigma^2 / W^2 (W = 2 s); with the floors
    off it is the filter's prediction."""
    filt = LeadFilter()
    for k in range(200):
        filt.update(k * NS // 10, 15.0, sigma * sigma, 0.0)
    own = filt.state
    assert own is not None
    at = 200 * NS // 10
    plan = filt.state_at(at, 0.0)
    pred = filt.predicted(at, 0.0)
    w = filt.params.rel_speed_floor_window_s
    assert w == 2.0
    assert plan.p_dd == pytest.approx(max(pred.p_dd, sigma ** 2))
    assert plan.p_rr == pytest.approx(max(pred.p_rr, sigma ** 2 / w ** 2))
    if sigma > 1:
        assert own.p_rr < sigma ** 2 / w ** 2 and plan.p_rr == pytest.approx(sigma ** 2 / 4)
        assert own.p_dd < sigma ** 2 and plan.p_dd == pytest.approx(sigma ** 2)
    assert (plan.rel_speed_mps, plan.p_dr) == (pred.rel_speed_mps, pred.p_dr)
    assert plan.gap_m <= pred.gap_m
    off = LeadFilter(LeadFilterParams(gap_variance_floor=False, rel_speed_floor_window_s=0.0,
                                      gap_not_above_reading=False))
    for k in range(200):
        off.update(k * NS // 10, 15.0, sigma * sigma, 0.0)
    assert off.state_at(at, 0.0) == off.predicted(at, 0.0)


def test_planning_gap_never_above_the_newest_reading() -> None:
    """Readings swinging by +-8 m with sigma 11 m: at each fused reading the planning gap
    is the lower of the filter's gap and the reading (both cases occur), and the filter's
    own state is left alone."""
    filt = LeadFilter()
    above = below = 0
    for k in range(80):
        z = 20.0 + 8.0 * math.sin(k / 5.0)
        assert filt.update(k * NS // 10, z, 121.0, 0.0)
        own = filt.state
        assert own is not None
        plan = filt.state_at(own.stamp_ns, 0.0)
        assert plan.gap_m == pytest.approx(min(own.gap_m, z), abs=1e-9)
        above += own.gap_m > z
        below += own.gap_m < z
    assert above > 5 and below > 5


@pytest.mark.parametrize(('mean', 'var', 'bound'), [(20.0, 1.0, 25.0), (25.0, 4.0, 25.0),
                                                    (30.0, 9.0, 25.0), (10.0, 4.0, 25.0)])
def test_truncation_matches_scipy(mean: float, var: float, bound: float) -> None:
    """The moments of N(mean, var) given x > bound, against scipy's truncnorm; far in the
    tail the limit sits just above the bound."""
    from scipy.stats import truncnorm

    from acc_controller.lead_filter import truncate_below

    sd = math.sqrt(var)
    ref = truncnorm((bound - mean) / sd, math.inf, loc=mean, scale=sd)
    m, v = truncate_below(mean, var, bound)
    if (bound - mean) / sd <= 30:
        assert m == pytest.approx(float(ref.mean()), rel=1e-6)
        assert v == pytest.approx(float(ref.var()), rel=1e-4, abs=1e-9)
    assert m > bound and v < var


def test_beyond_range_reading_truncates_the_track_and_then_drops_it() -> None:
    """A track at 20 m closing at 2 m/s meets readings that say only "gap > 25 m": the
    gap moves above 25 m with a smaller variance, the relative speed follows through the
    covariance, nothing is fused as a distance; after beyond_range_drop_s of such
    readings the track is dropped. Without a track a reading starts none."""
    from acc_controller.lead_filter import LeadFilter, LeadFilterParams

    filt = LeadFilter(LeadFilterParams(beyond_range_drop_s=2.0))
    for k in range(20):
        filt.update(k * NS // 10, 20.0 - 0.2 * k, 0.3, 0.0)
    before = filt.predicted(20 * NS // 10, 0.0)
    assert filt.update_beyond(20 * NS // 10, 25.0, 0.0)
    after = filt.state
    assert after is not None and after.gap_m > 25.0 > before.gap_m
    assert after.p_dd < before.p_dd
    assert after.rel_speed_mps != pytest.approx(before.rel_speed_mps)  # moved with the gap
    assert filt.beyond_updates == 1 and filt.updates == 20
    # a track already well beyond the range is hardly changed
    far = LeadFilter()
    far.update(0, 60.0, 0.3, 0.0)
    pred = far.predicted(NS // 10, 0.0)
    assert far.update_beyond(NS // 10, 25.0, 0.0)
    assert far.state is not None and far.state.gap_m == pytest.approx(pred.gap_m, abs=1e-9)
    # readings that say only "beyond" for 2 s: the track is dropped
    for k in range(21, 45):
        filt.update_beyond(k * NS // 10, 25.0, 0.0)
    assert filt.full is None and filt.drops == 1
    empty = LeadFilter()
    assert not empty.update_beyond(0, 25.0, 0.0) and empty.full is None
    # an in-range reading in between restarts the drop window
    f2 = LeadFilter(LeadFilterParams(beyond_range_drop_s=1.0))
    f2.update(0, 24.0, 0.3, 0.0)
    for k in range(1, 30):
        if k % 5 == 0:
            f2.update(k * NS // 10, 24.0, 0.3, 0.0)
        else:
            f2.update_beyond(k * NS // 10, 25.0, 0.0)
    assert f2.full is not None and f2.drops == 0


IMM = {'manoeuvre_accel_std_mps2': 4.0, 'manoeuvre_onset_per_s': 0.1,
       'manoeuvre_end_per_s': 0.5}


def _reference_imm(params: LeadFilterParams, stamps: list[int], z: list[float],
                   var: list[float], accel: list[float]) -> list[tuple[np.ndarray, np.ndarray,
                                                                     np.ndarray]]:
    """An independent interacting-multiple-model filter in NumPy (matrices, the textbook
    mixing / model-matched update / combination, scipy's matrix exponential for the
    switching probabilities): per estimate the combined mean, covariance and model
    probabilities."""
    from scipy.linalg import expm

    rates = np.array([[-params.manoeuvre_onset_per_s, params.manoeuvre_onset_per_s],
                      [params.manoeuvre_end_per_s, -params.manoeuvre_end_per_s]])
    qs = [params.lead_accel_std_mps2 ** 2, params.manoeuvre_accel_std_mps2 ** 2]
    w, tau, sr = (params.white_measurement_var_m2, params.measurement_correlation_s,
                  params.initial_rel_speed_std_mps)
    h = np.array([1.0, 0.0, 1.0])
    x0 = np.array([z[0], 0.0, 0.0])
    p0 = np.array([[var[0] + w, 0.0, -var[0]], [0.0, sr * sr, 0.0], [-var[0], 0.0, var[0]]])
    stationary = np.array([params.manoeuvre_end_per_s, params.manoeuvre_onset_per_s])
    mu = stationary / stationary.sum()
    xs, ps, var_b = [x0.copy(), x0.copy()], [p0.copy(), p0.copy()], var[0]
    out = [(x0, p0, mu)]
    for k in range(1, len(z)):
        t = (stamps[k] - stamps[k - 1]) / NS
        trans = expm(rates * t)
        c = trans.T @ mu
        mixed = []
        for j in range(2):
            wts = trans[:, j] * mu / c[j]
            xm = sum(wts[i] * xs[i] for i in range(2))
            pm = sum(wts[i] * (ps[i] + np.outer(xs[i] - xm, xs[i] - xm)) for i in range(2))
            mixed.append((xm, pm))
        phi = math.exp(-t / tau) * min(1.0, math.sqrt(var[k] / var_b))
        f = np.array([[1.0, t, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, phi]])
        u = np.array([-0.5 * t * t * accel[k], -t * accel[k], 0.0])
        like = np.zeros(2)
        for j, (xm, pm) in enumerate(mixed):
            g = np.array([t * t / 2, t, 0.0])
            q = qs[j] * np.outer(g, g)
            q[2, 2] = max(var[k] - phi * phi * var_b, 0.0)
            xp, pp = f @ xm + u, f @ pm @ f.T + q
            s_var = h @ pp @ h + w
            gain = pp @ h / s_var
            innov = z[k] - h @ xp
            xs[j], ps[j] = xp + gain * innov, pp - np.outer(gain, gain) * s_var
            like[j] = math.exp(-0.5 * innov * innov / s_var) / math.sqrt(2 * math.pi * s_var)
        var_b = var[k]
        mu = c * like / (c * like).sum()
        xc = sum(mu[j] * xs[j] for j in range(2))
        pc = sum(mu[j] * (ps[j] + np.outer(xs[j] - xc, xs[j] - xc)) for j in range(2))
        out.append((xc, pc, mu))
    return out


def test_imm_matches_an_independent_implementation() -> None:
    """With a manoeuvring model, the filter's combined state, covariance and model
    probabilities equal a NumPy IMM written from the textbook equations, to 1e-9, over a
    lead that cruises, accelerates at 2 m/s^2 and cruises again, seen with varying
    variances and an accelerating ego (gate off, so every estimate is fused)."""
    params = LeadFilterParams(gate_nis=1e9, **IMM)
    rng = np.random.default_rng(3)
    stamps, z, var, accel = [], [], [], []
    d, r = 20.0, -1.0
    for k in range(80):
        a_lead = 2.0 if 30 <= k < 50 else 0.0
        a_ego = 0.5 * math.sin(k / 7)
        if k:
            d += T * r + 0.5 * T * T * (a_lead - a_ego)
            r += T * (a_lead - a_ego)
        stamps.append(int(round(k * T * NS)) + (k % 3) * 7_000_000)   # uneven spacing
        sigma = 0.25 + 0.1 * (k % 5)
        z.append(d + rng.normal(0.0, sigma))
        var.append(sigma * sigma)
        accel.append(a_ego)
    ref = _reference_imm(params, stamps, z, var, accel)
    filt = LeadFilter(params)
    for k in range(80):
        assert filt.update(stamps[k], z[k], var[k], accel[k])
        f = filt.full
        assert f is not None
        xc, pc, mu = ref[k]
        np.testing.assert_allclose([f.d, f.r, f.b], xc, atol=1e-9, rtol=0)
        np.testing.assert_allclose([[f.dd, f.dr, f.db], [f.dr, f.rr, f.rb],
                                    [f.db, f.rb, f.bb]], pc, atol=1e-9, rtol=0)
        np.testing.assert_allclose(filt.model_probabilities, mu, atol=1e-9, rtol=0)


def _manoeuvre_errors(params: LeadFilterParams, seed: int) -> tuple[float, float, float, float]:
    """A lead 20 m ahead cruising at the ego's speed, accelerating at 2 m/s^2 from 10 to
    13 s and cruising again, read with the filter's own error model (sigma 0.3 m): the
    relative-speed RMSE while it cruises (after 5 s) and from the manoeuvre's start to
    1 s after its end, and the largest and the last manoeuvre probability."""
    rng = np.random.default_rng(seed)
    phi = math.exp(-T / params.measurement_correlation_s)
    sigma, d, r, b = 0.3, 20.0, 0.0, 0.0
    filt = LeadFilter(params)
    cruise, manoeuvre, probs = [], [], []
    for k in range(250):
        a_lead = 2.0 if 100 <= k < 130 else 0.0
        if k:
            d += T * r + 0.5 * T * T * a_lead
            r += T * a_lead
        b = phi * b + rng.normal(0.0, sigma * math.sqrt(1 - phi * phi))
        filt.update(int(round(k * T * NS)), d + b, sigma * sigma, 0.0)
        s = filt.state
        assert s is not None
        (manoeuvre if 100 <= k < 140 else cruise if k >= 50 else []).append(
            s.rel_speed_mps - r)
        probs.append(filt.manoeuvre_probability)
    def rmse(e: list[float]) -> float:
        return float(np.sqrt(np.mean(np.square(e))))
    return rmse(cruise), rmse(manoeuvre), max(probs[100:140]), probs[-1]


def test_manoeuvring_model_follows_an_accelerating_lead_without_losing_the_cruise() -> None:
    """Over 20 seeded leads that accelerate at 2 m/s^2 for 3 s: with the manoeuvring
    model the relative speed's RMSE over the manoeuvre is well below the single quiet
    model's, while cruising it stays close to it; the manoeuvre probability rises above
    0.5 during the manoeuvre and falls back under 0.3 at the end."""
    single = LeadFilterParams(manoeuvre_accel_std_mps2=0.0)
    imm = LeadFilterParams(**IMM)
    one = np.array([_manoeuvre_errors(single, seed) for seed in range(20)])
    two = np.array([_manoeuvre_errors(imm, seed) for seed in range(20)])
    assert two[:, 1].mean() < 0.7 * one[:, 1].mean()
    assert two[:, 0].mean() < 1.3 * one[:, 0].mean()
    assert np.median(two[:, 2]) > 0.5 and np.median(two[:, 3]) < 0.3
    assert np.all(one[:, 2:] == 0.0)          # one model: no manoeuvre probability


def test_imm_probabilities_stay_a_distribution_through_every_path() -> None:
    """Outlier rejection, the restart on a much closer reading, beyond-range readings
    and the drop keep the model probabilities summing to 1 within [0, 1]."""
    filt = LeadFilter(LeadFilterParams(**IMM))
    for k in range(20):
        filt.update(k * NS // 10, 20.0, 0.09, 0.0)
    filt.update(21 * NS // 10, 40.0, 0.09, 0.0)       # far outlier: rejected
    assert filt.outliers == 1
    filt.update(22 * NS // 10, 5.0, 0.09, 0.0)        # much closer: restart
    assert filt.reinits == 1
    for k in range(23, 30):
        filt.update_beyond(k * NS // 10, 25.0, 0.0)
        mu = filt.model_probabilities
        assert len(mu) == 2 and sum(mu) == pytest.approx(1.0) and min(mu) >= 0.0
    pred = filt.predicted(31 * NS // 10, 1.0)
    assert math.isfinite(pred.gap_m) and pred.p_dd > 0
    filt.reset()
    assert filt.full is None and filt.model_probabilities == filt.params.model_prior()


def test_imm_prediction_is_the_mixture_of_the_models_predictions() -> None:
    """``predicted`` takes the short way, the combined state predicted with the expected
    process noise sum_j c_j q_j; it equals the long way (mixing, predicting each model
    with its own noise, combining) to 1e-12, at several horizons and ego accelerations."""
    from acc_controller.lead_filter import _moments

    filt = LeadFilter(LeadFilterParams(**IMM))
    rng = np.random.default_rng(11)
    d, r = 18.0, 0.0
    for k in range(60):
        r += T * (2.0 if 20 <= k < 40 else 0.0)
        d += T * r
        filt.update(int(round(k * T * NS)), d + rng.normal(0.0, 0.3), 0.09, 0.0)
    f = filt.full
    assert f is not None and 0.0 < filt.manoeuvre_probability < 1.0
    for ahead_s, accel in ((0.05, 0.0), (0.5, -2.0), (3.0, 1.0)):
        stamp = f.stamp_ns + int(ahead_s * NS)
        long = _moments(*filt._predict_models(stamp, accel, f.var_b))
        short = filt.predicted(stamp, accel)
        np.testing.assert_allclose(
            [short.gap_m, short.rel_speed_mps, short.p_dd, short.p_dr, short.p_rr],
            [long.d, long.r, long.dd, long.dr, long.rr], rtol=1e-12, atol=1e-12)
