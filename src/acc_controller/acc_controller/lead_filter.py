"""Lead-state estimation: a Kalman filter over the ensemble's headway estimates (not in
the paper; the ``safe`` profile's ``prediction: filter``).

Lead state (d, r): the bumper-to-bumper gap d [m] and the relative speed r = v_lead -
v_ego [m/s]. Over an interval T with ego acceleration a_e (a known input, from the
odometry speeds at both ends) and lead acceleration w (unknown, white, standard deviation
``lead_accel_std_mps2``, constant over the interval):

    d+ = d + T r + T^2/2 (w - a_e),   r+ = r + T (w - a_e)

so the process noise of (d, r) is s_w^2 [[T^4/4, T^3/2], [T^3/2, T^2]].

The ensemble's errors are not white: the same scene fools consecutive frames the same
way, so an error persists while the gap changes little (measured with the paper-label
model: far leads read as a near-constant 26 m, a firetruck in rain as 15-25 m while it is
1-5 m away and closing; the censored models read that truck at 24-43 m).
A filter that took them as independent would average them away and read their drift
as relative speed. So the measurement error is a state of its own, b, a first-order
Gauss-Markov process with correlation time ``measurement_correlation_s`` (tau_b) whose
marginal variance is the estimate's own sigma_k^2: z_k = d_k + b_k + v_k with a small
white part v_k (``white_measurement_var_m2``). Between two estimates
b+ = a b + u with a = exp(-T / tau_b) * min(1, sigma_new / sigma_old) and
Var u = sigma_new^2 - a^2 sigma_old^2, which keeps Var b equal to the newest sigma^2.
The filter cannot know the gap better than the ensemble's error allows over tau_b, and a
trend in the estimates no faster than the error itself drifts is not taken as motion.

Out of distribution the error is often systematic rather than Gauss-Markov (a firetruck
in rain reads about 15 m whatever its distance), and over many correlation times the
filter would average it down. So the state the controller plans from
(:meth:`LeadFilter.state_at`) never takes the gap as better known than the newest
estimate says: its gap variance is at least that estimate's sigma^2
(``gap_variance_floor``). In distribution the floor hardly binds (sigma about 0.3 m);
out of distribution it keeps the chance constraint as wide as the ensemble's own doubt.
The same argument bounds the relative speed: an error of sigma_k that drifts over a
window W fakes a relative speed of sigma_k / W, so the planning state's relative-speed
variance is at least sigma_k^2 / W^2 (``rel_speed_floor_window_s`` = 2 s: 0.15 m/s for an
in-distribution sigma of 0.3 m, 5.5 m/s for the 11 m of a firetruck in rain as the
paper-label model reads it, near 15 m while the truth closes at 7 m/s; 4.5-12 m/s for
the censored models' 9-24 m). And where the filter's gap
lies above the newest estimate it fused, the filter explains the difference as an error
that makes the camera read short; planning on that would trust the error in the unsafe
direction, so the planning gap is lowered by the difference (``gap_not_above_reading``,
one-sided as the outlier gate is: a reading closer than the filter believes is never
explained away). Out of distribution the filter's gap drifted to 23-24 m over readings
of 15 m; in distribution the difference is the readings' noise, centimetres. The
published ``/acc/lead`` is the filter's own state.

The filter starts from the first estimate (gap z_0, the error b with variance
sigma_0^2; relative speed 0 with the wide ``initial_rel_speed_std_mps`` prior), predicts
through dropouts with the covariance growing, and gates outliers by the normalised
innovation squared (NIS). The gate is one-sided where safety needs it: an estimate much
further than predicted is rejected (the prediction stands), and after
``reinit_after_rejections`` consecutive rejections the filter restarts from the newest
estimate (a lead that really changed would otherwise be rejected for ever); an estimate
much closer than predicted (a lead coming into range, a cut-in) restarts the gap and
the error state from it at once, keeping the relative speed's mean with the prior's
variance added, since dismissing it would delay the braking it calls for. Both are
counted. Variances above ``max_measurement_var_m2`` are taken as that bound: no
information, without the rounding trouble of a 1e16 m^2 input.

An estimate that reads as beyond the camera's range (or as no lead,
:mod:`acc_msgs_py.lead_status`) is no distance measurement: all it says is d > R. It is
fused as that censored observation (:meth:`LeadFilter.update_beyond`): the track is
predicted to its stamp, and where the prediction puts mass below R, the gap's marginal
is replaced by the moments of the prediction truncated at R (the truncated-Gaussian
update of constrained Kalman filtering), the other states following through their
covariance with the gap. A track that sees only such readings for
``beyond_range_drop_s`` is dropped: the lead has left the range. Without a track a
beyond-range reading starts none.

A single motion model has to choose between a quiet lead (a small
``lead_accel_std_mps2``: a steady relative speed, but a lag of seconds when the lead
brakes or pulls away) and a nervous one. With ``manoeuvre_accel_std_mps2`` set, the
filter is an interacting multiple model (IMM) of two such filters that differ only in
their process noise: a quiet one and a manoeuvring one, with a two-state Markov chain
between them (a quiet lead starts manoeuvring at the rate ``manoeuvre_onset_per_s``, a
manoeuvre ends at ``manoeuvre_end_per_s``). At each estimate each model starts from the
mixture of both weighted by how likely each was to turn into it over the interval,
predicts with its own noise and fuses the estimate; the innovations' likelihoods update
the models' probabilities, and the filter's state is the moment-matched mixture. The
outlier gate, the restarts and the beyond-range update act on that mixture as they act
on the single filter. The horizon's process noise (:func:`horizon_variances`, the MPC's
chance constraint) stays the quiet model's: the manoeuvring model changes the lead
state the controller starts from, not how uncertain the lead's future is taken to be.
``manoeuvre_accel_std_mps2: 0`` is the single quiet filter exactly.

Everything is scalar Python: the 3 x 3 symmetric algebra is written out, which is
several times faster than NumPy for matrices this small.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from acc_controller.errors import InputError, ParameterError

NS = 1_000_000_000


@dataclass(frozen=True)
class LeadFilterParams:
    """Settings of the lead-state filter (SI units)."""

    lead_accel_std_mps2: float = 1.0
    initial_rel_speed_std_mps: float = 10.0
    measurement_correlation_s: float = 0.4
    white_measurement_var_m2: float = 1e-3
    max_measurement_var_m2: float = 1e4
    gate_nis: float = 25.0
    reinit_after_rejections: int = 3
    delay_compensation_s: float = 0.5
    gap_variance_floor: bool = True
    rel_speed_floor_window_s: float = 2.0
    gap_not_above_reading: bool = True
    beyond_range_drop_s: float = 2.0
    manoeuvre_accel_std_mps2: float = 4.0
    manoeuvre_onset_per_s: float = 0.1
    manoeuvre_end_per_s: float = 0.5

    def __post_init__(self) -> None:
        """Validate; raise :class:`ParameterError` naming the first bad value."""
        for name in ('lead_accel_std_mps2', 'initial_rel_speed_std_mps', 'gate_nis',
                     'white_measurement_var_m2', 'measurement_correlation_s',
                     'max_measurement_var_m2'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ParameterError(f'{name} must be finite and > 0, got {val}')
        if isinstance(self.reinit_after_rejections, bool) or not isinstance(
                self.reinit_after_rejections, int) or self.reinit_after_rejections < 1:
            raise ParameterError(f'reinit_after_rejections must be an integer >= 1, got '
                                 f'{self.reinit_after_rejections}')
        d = self.delay_compensation_s
        if not (isinstance(d, (int, float)) and math.isfinite(d) and 0 <= d <= 2.0):
            raise ParameterError(f'delay_compensation_s must be in [0, 2], got {d}')
        for name in ('rel_speed_floor_window_s', 'beyond_range_drop_s'):
            w = getattr(self, name)
            if not (isinstance(w, (int, float)) and math.isfinite(w) and w >= 0):
                raise ParameterError(f'{name} must be >= 0, got {w}')
        m = self.manoeuvre_accel_std_mps2
        if not (isinstance(m, (int, float)) and math.isfinite(m)
                and (m == 0 or m > self.lead_accel_std_mps2)):
            raise ParameterError(f'manoeuvre_accel_std_mps2 must be 0 (off) or above '
                                 f'lead_accel_std_mps2 ({self.lead_accel_std_mps2}), got {m}')
        for name in ('manoeuvre_onset_per_s', 'manoeuvre_end_per_s'):
            rate = getattr(self, name)
            if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
                raise ParameterError(f'{name} must be finite and > 0, got {rate}')

    @property
    def accel_vars(self) -> tuple[float, ...]:
        """The lead-acceleration variance of each motion model: the quiet one and, where
        ``manoeuvre_accel_std_mps2`` is set, the manoeuvring one [m^2/s^4]."""
        quiet = self.lead_accel_std_mps2 ** 2
        if self.manoeuvre_accel_std_mps2 == 0:
            return (quiet,)
        return (quiet, self.manoeuvre_accel_std_mps2 ** 2)

    def model_prior(self) -> tuple[float, ...]:
        """The models' probabilities at a track's start: the stationary distribution
        of the switching process (onset / (onset + end) manoeuvring)."""
        if len(self.accel_vars) == 1:
            return (1.0,)
        man = self.manoeuvre_onset_per_s / (self.manoeuvre_onset_per_s
                                            + self.manoeuvre_end_per_s)
        return (1.0 - man, man)

    def transition(self, dt_s: float) -> tuple[tuple[float, ...], ...]:
        """p[i][j], the probability that model i at the start of an interval of
        ``dt_s`` is model j at its end (the two-state continuous-time Markov chain,
        exact for any interval)."""
        if len(self.accel_vars) == 1:
            return ((1.0,),)
        total = self.manoeuvre_onset_per_s + self.manoeuvre_end_per_s
        moved = 1.0 - math.exp(-total * dt_s)
        to_man = self.manoeuvre_onset_per_s / total * moved
        to_quiet = self.manoeuvre_end_per_s / total * moved
        return ((1.0 - to_man, to_man), (to_quiet, 1.0 - to_quiet))


FILTER_DOCS: dict[str, str] = {
    'lead_accel_std_mps2': 'lead acceleration standard deviation, the filter\'s and the '
                           'horizon\'s process noise [m/s^2]',
    'initial_rel_speed_std_mps': 'prior standard deviation of the relative speed at the '
                                 'first estimate (mean 0) [m/s]',
    'measurement_correlation_s': 'correlation time of the ensemble\'s error, modelled as '
                                 'a Gauss-Markov state of the filter [s]',
    'white_measurement_var_m2': 'variance of the uncorrelated part of an estimate\'s '
                                'error (keeps a zero-variance input such as the oracle '
                                'usable) [m^2]',
    'max_measurement_var_m2': 'an estimate\'s variance above this is taken as this: no '
                              'information about the gap, and no numerical trouble [m^2]',
    'delay_compensation_s': 'plan from the state predicted this far ahead, where the '
                            'command starts to act (the actuator lag; 0 = off) [s]',
    'gap_variance_floor': 'the controller never takes the gap as better known than the '
                          'newest estimate says (its variance at least sigma_k^2)',
    'gap_not_above_reading': 'the controller never plans from a gap larger than the newest '
                             'fused estimate: where the filter\'s gap lies above it, the '
                             'planning gap is lowered by the difference',
    'rel_speed_floor_window_s': 'the controller never takes the relative speed as better '
                                'known than sigma_k / this window: the speed an error of '
                                'sigma_k can fake by drifting over it (0 = off) [s]',
    'gate_nis': 'an estimate whose normalised innovation squared exceeds this is rejected '
                'as an outlier (25 = 5 sigma)',
    'reinit_after_rejections': 'restart the filter from the newest estimate after this '
                               'many consecutive outliers',
    'beyond_range_drop_s': 'drop the track after this long with only beyond-range or '
                           'no-lead estimates (the lead has left the range) [s]',
    'manoeuvre_accel_std_mps2': 'lead acceleration standard deviation of the second, '
                                'manoeuvring motion model of the interacting-multiple-model '
                                'filter (0 = one model, the quiet one) [m/s^2]',
    'manoeuvre_onset_per_s': 'rate at which a quiet lead starts to manoeuvre (its mean '
                             'quiet time is the inverse) [1/s]',
    'manoeuvre_end_per_s': 'rate at which a manoeuvre ends (its mean duration is the '
                           'inverse) [1/s]',
}


def truncate_below(mean: float, var: float, bound: float) -> tuple[float, float]:
    """Mean and variance of N(mean, var) conditioned on x > ``bound``.

    With a = (bound - mean) / sigma and the inverse Mills ratio l = phi(a) / (1 - Phi(a)):
    mean + sigma l and var (1 + a l - l^2). Far in the tail (a > 30) the limit is used:
    the mass sits just above the bound (mean bound, variance (sigma / a)^2)."""
    if var <= 0.0:
        return max(mean, bound), 0.0
    sd = math.sqrt(var)
    a = (bound - mean) / sd
    if a > 30.0:
        return bound + sd / a, (sd / a) ** 2
    tail = 0.5 * math.erfc(a / math.sqrt(2.0))
    lam = math.exp(-0.5 * a * a) / math.sqrt(2.0 * math.pi) / tail
    return mean + sd * lam, var * max(1.0 + a * lam - lam * lam, 0.0)


class LeadState(NamedTuple):
    """Gaussian lead state at ``stamp_ns``: means and the 2 x 2 covariance
    [[p_dd, p_dr], [p_dr, p_rr]] of (gap [m], relative speed [m/s])."""

    stamp_ns: int
    gap_m: float
    rel_speed_mps: float
    p_dd: float
    p_dr: float
    p_rr: float


def predict_state(s: LeadState, dt_s: float, ego_accel_mps2: float, accel_std_mps2: float
                  ) -> tuple[float, float, float, float, float]:
    """One prediction step of length ``dt_s``: (gap, rel, p_dd, p_dr, p_rr)."""
    t = dt_s
    d = s.gap_m + t * s.rel_speed_mps - 0.5 * t * t * ego_accel_mps2
    r = s.rel_speed_mps - t * ego_accel_mps2
    return (d, r) + _propagate_covariance(s.p_dd, s.p_dr, s.p_rr, t, accel_std_mps2)


def _propagate_covariance(p_dd: float, p_dr: float, p_rr: float, t: float,
                          accel_std_mps2: float) -> tuple[float, float, float]:
    """The covariance half of :func:`predict_state`: P+ = F P F^T + Q over ``t`` [s],
    F = [[1, t], [0, 1]], Q the lead's white acceleration noise (std ``accel_std_mps2``)."""
    q = accel_std_mps2 * accel_std_mps2
    return (p_dd + 2.0 * t * p_dr + t * t * p_rr + q * t ** 4 / 4.0,
            p_dr + t * p_rr + q * t ** 3 / 2.0,
            p_rr + q * t * t)


def horizon_variances(s: LeadState, steps: int, step_s: float, accel_std_mps2: float
                      ) -> tuple[list[float], list[float]]:
    """Exact marginal variances of (gap, relative speed) at the N horizon steps.

    The plan's ego accelerations are deterministic, so they move only the means; the
    covariance follows P+ = F P F^T + Q with the correlations kept. Returns
    (var_gap_1..N, var_rel_1..N)."""
    var_p, var_rel = [], []
    p_dd, p_dr, p_rr = s.p_dd, s.p_dr, s.p_rr
    for _ in range(steps):
        p_dd, p_dr, p_rr = _propagate_covariance(p_dd, p_dr, p_rr, step_s, accel_std_mps2)
        var_p.append(p_dd)
        var_rel.append(p_rr)
    return var_p, var_rel


class _Full:
    """The filter's own state at ``stamp_ns``: (d, r, b) [m, m/s, m] and the 6 entries of
    its symmetric covariance, with ``var_b`` the sigma^2 the error process currently has.

    A plain class rather than a NamedTuple: compiled (:mod:`acc_controller.native`) its
    fields are read as C doubles, where a NamedTuple's went through Python attribute
    lookups and its constructor through Python code, a large part of each update.
    Never changed after construction: the models and the mixture share instances."""

    __slots__ = ('stamp_ns', 'd', 'r', 'b', 'dd', 'dr', 'db', 'rr', 'rb', 'bb', 'var_b')

    def __init__(self, stamp_ns: int, d: float, r: float, b: float, dd: float, dr: float,
                 db: float, rr: float, rb: float, bb: float, var_b: float) -> None:
        self.stamp_ns = stamp_ns
        self.d = d
        self.r = r
        self.b = b
        self.dd = dd
        self.dr = dr
        self.db = db
        self.rr = rr
        self.rb = rb
        self.bb = bb
        self.var_b = var_b

    def values(self) -> tuple[int, float, float, float, float, float, float, float, float,
                              float, float]:
        """Every field, in the constructor's order."""
        return (self.stamp_ns, self.d, self.r, self.b, self.dd, self.dr, self.db, self.rr,
                self.rb, self.bb, self.var_b)

    def __repr__(self) -> str:
        return f'_Full{self.values()}'


def _joseph(f: _Full, stamp_ns: int, innov: float, k: tuple[float, float, float],
            w: float) -> _Full:
    """The update of ``f`` with gain ``k`` for the measurement z = d + b + v (Var v = w)
    in Joseph form, P+ = (I - K H) P (I - K H)^T + w K K^T, which stays symmetric and
    positive semi-definite under rounding (the short form lost that after a very
    uncertain estimate)."""
    # The products written out with scalar locals (a generator per entry, and later
    # tuples and a nested function, cost most of an update): each entry summed left to
    # right from 0, as CPython 3.11's sum() did, with the zeros of A = I - K H kept, so
    # on 3.11 the result is the generator form's to the bit (3.12's sum() compensates;
    # this form gives every Python the same value). Rows of A: (a00, 0, a02),
    # (a10, 1, a12), (a20, 0, a22); ap = A P row by row.
    dd, dr, db, rr, rb, bb = f.dd, f.dr, f.db, f.rr, f.rb, f.bb
    k0, k1, k2 = k
    a00, a02 = 1.0 - k0, -k0
    a10, a12 = -k1, -k1
    a20, a22 = -k2, 1.0 - k2
    p00 = 0.0 + a00 * dd + 0.0 * dr + a02 * db
    p01 = 0.0 + a00 * dr + 0.0 * rr + a02 * rb
    p02 = 0.0 + a00 * db + 0.0 * rb + a02 * bb
    p10 = 0.0 + a10 * dd + 1.0 * dr + a12 * db
    p11 = 0.0 + a10 * dr + 1.0 * rr + a12 * rb
    p12 = 0.0 + a10 * db + 1.0 * rb + a12 * bb
    p20 = 0.0 + a20 * dd + 0.0 * dr + a22 * db
    p21 = 0.0 + a20 * dr + 0.0 * rr + a22 * rb
    p22 = 0.0 + a20 * db + 0.0 * rb + a22 * bb
    # entry (i, j) = ap_i . a_j + w k_i k_j
    e00 = 0.0 + p00 * a00 + p01 * 0.0 + p02 * a02 + w * k0 * k0
    e01 = 0.0 + p00 * a10 + p01 * 1.0 + p02 * a12 + w * k0 * k1
    e02 = 0.0 + p00 * a20 + p01 * 0.0 + p02 * a22 + w * k0 * k2
    e11 = 0.0 + p10 * a10 + p11 * 1.0 + p12 * a12 + w * k1 * k1
    e12 = 0.0 + p10 * a20 + p11 * 0.0 + p12 * a22 + w * k1 * k2
    e22 = 0.0 + p20 * a20 + p21 * 0.0 + p22 * a22 + w * k2 * k2
    return _Full(stamp_ns, f.d + k0 * innov, f.r + k1 * innov, f.b + k2 * innov,
                 e00, e01, e02, e11, e12, e22, f.var_b)


def _moments(states: Sequence[_Full], weights: Sequence[float]) -> _Full:
    """The single Gaussian with the mean and covariance of the mixture of one or two
    states (weights summing to 1; the states share their stamp and error model):
    x = sum w_i x_i, P = sum w_i (P_i + (x_i - x)(x_i - x)^T), written out for two.

    Raises:
        ValueError: for more than two states (the filter has at most two models).
    """
    if len(states) == 1:
        return states[0]
    if len(states) != 2:
        raise ValueError(f'mixture of {len(states)} states: the filter has one or two')
    f, g = states
    wf, wg = weights
    d = wf * f.d + wg * g.d
    r = wf * f.r + wg * g.r
    b = wf * f.b + wg * g.b
    fd, fr, fb = f.d - d, f.r - r, f.b - b
    gd, gr, gb = g.d - d, g.r - r, g.b - b
    return _Full(f.stamp_ns, d, r, b,
                 wf * (f.dd + fd * fd) + wg * (g.dd + gd * gd),
                 wf * (f.dr + fd * fr) + wg * (g.dr + gd * gr),
                 wf * (f.db + fd * fb) + wg * (g.db + gd * gb),
                 wf * (f.rr + fr * fr) + wg * (g.rr + gr * gr),
                 wf * (f.rb + fr * fb) + wg * (g.rb + gr * gb),
                 wf * (f.bb + fb * fb) + wg * (g.bb + gb * gb), f.var_b)


def _truncate_gap(g: _Full, range_m: float) -> _Full:
    """``g`` conditioned on a gap above ``range_m``: the gap's marginal truncated
    (:func:`truncate_below`), the other states moving with it through their covariance,
    x += K (d+ - d) with K = P[:, d] / P_dd, and P -= K K^T (P_dd - P_dd+)."""
    mean, var = truncate_below(g.d, g.dd, range_m)
    if g.dd <= 0.0:
        return _Full(g.stamp_ns, mean, g.r, g.b, g.dd, g.dr, g.db, g.rr, g.rb, g.bb, g.var_b)
    kr, kb = g.dr / g.dd, g.db / g.dd
    shift, shrink = mean - g.d, g.dd - var
    return _Full(g.stamp_ns, mean, g.r + kr * shift, g.b + kb * shift, var,
                 g.dr - kr * shrink, g.db - kb * shrink, g.rr - kr * kr * shrink,
                 g.rb - kr * kb * shrink, g.bb - kb * kb * shrink, g.var_b)


def _normalised(weights: Sequence[float], fallback: Sequence[float]) -> tuple[float, ...]:
    """``weights`` scaled to sum to 1, or ``fallback`` where they cannot be (all zero
    or not finite: every model found the reading impossible)."""
    total = sum(weights)
    if not (math.isfinite(total) and total > 0.0):
        return tuple(fallback)
    return tuple(w / total for w in weights)


class LeadFilter:
    """The Kalman filter described in the module docstring.

    ``full`` is the filter's state; with a manoeuvring model it is the moment-matched
    mixture of the models' states (``_models``, probabilities ``model_probabilities``).

    Counters: ``updates`` (estimates fused), ``outliers`` (gated), ``reinits`` (restarts
    after repeated outliers), ``late`` (estimates older than the filter's time, which a
    filter cannot fuse and which are counted, not used)."""

    def __init__(self, params: LeadFilterParams | None = None) -> None:
        """Create an empty filter (no state until the first estimate)."""
        self.params = params or LeadFilterParams()
        self.full: _Full | None = None
        self._models: tuple[_Full, ...] = ()
        self.model_probabilities: tuple[float, ...] = self.params.model_prior()
        self.last_nis = math.nan
        self.updates = 0
        self.outliers = 0
        self.reinits = 0
        self.late = 0
        self._consecutive_outliers = 0
        self._excess_m = 0.0     # how far the filter's gap lies above the newest reading
        self.beyond_updates = 0
        self.drops = 0
        self._beyond_since_ns: int | None = None

    @property
    def state(self) -> LeadState | None:
        """The (gap, relative speed) marginal at the last estimate, or None."""
        f = self.full
        return None if f is None else LeadState(f.stamp_ns, f.d, f.r, f.dd, f.dr, f.rr)

    @property
    def manoeuvre_probability(self) -> float:
        """The probability that the lead manoeuvres (0 with one model) [-]."""
        return self.model_probabilities[1] if len(self.model_probabilities) > 1 else 0.0

    def _set(self, models: Sequence[_Full], probabilities: Sequence[float]) -> None:
        """Store the models' states and probabilities, and their mixture as ``full``."""
        self._models = tuple(models)
        self.model_probabilities = tuple(probabilities)
        self.full = _moments(self._models, self.model_probabilities)

    def _set_single(self, state: _Full) -> None:
        """Every model restarted from one state, with the prior probabilities."""
        prior = self.params.model_prior()
        self._set([state] * len(prior), prior)

    def reset(self) -> None:
        """Forget the state (counters are kept)."""
        self.full = None
        self._models = ()
        self.model_probabilities = self.params.model_prior()
        self._consecutive_outliers = 0
        self._beyond_since_ns = None

    def _start(self, stamp_ns: int, mean_m: float, var_m2: float) -> None:
        sr = self.params.initial_rel_speed_std_mps
        w = self.params.white_measurement_var_m2
        # z = d + b + v: d = z - b - v, so d and b are perfectly anti-correlated at first
        self._set_single(_Full(stamp_ns, mean_m, 0.0, 0.0, var_m2 + w, 0.0, -var_m2, sr * sr,
                               0.0, var_m2, var_m2))
        self._consecutive_outliers = 0
        self._excess_m = 0.0

    def _predict(self, f: _Full, stamp_ns: int, ego_accel_mps2: float, var_b_new: float,
                 q: float) -> _Full:
        """One model's state ``f`` predicted to ``stamp_ns`` with lead-acceleration
        variance ``q`` and the error process moved to variance ``var_b_new``."""
        t = (stamp_ns - f.stamp_ns) / NS
        if t == 0 and var_b_new == f.var_b:
            return f
        phi = math.exp(-t / self.params.measurement_correlation_s)
        if var_b_new < f.var_b:
            phi *= math.sqrt(var_b_new / f.var_b)
        u = max(var_b_new - phi * phi * f.var_b, 0.0)
        return _Full(
            stamp_ns, f.d + t * f.r - 0.5 * t * t * ego_accel_mps2, f.r - t * ego_accel_mps2,
            phi * f.b,
            f.dd + 2.0 * t * f.dr + t * t * f.rr + q * t ** 4 / 4.0,
            f.dr + t * f.rr + q * t ** 3 / 2.0,
            phi * (f.db + t * f.rb),
            f.rr + q * t * t,
            phi * f.rb,
            phi * phi * f.bb + u, var_b_new)

    def _predicted_probabilities(self, dt_s: float) -> tuple[float, ...]:
        """The models' probabilities ``dt_s`` after the last estimate, before fusing
        one: c_j = sum_i p_ij mu_i."""
        mu = self.model_probabilities
        if len(mu) == 1:
            return mu
        p = self.params.transition(dt_s)
        return (p[0][0] * mu[0] + p[1][0] * mu[1], p[0][1] * mu[0] + p[1][1] * mu[1])

    def _predict_combined(self, stamp_ns: int, ego_accel_mps2: float, var_b_new: float
                          ) -> _Full:
        """The moment-matched mixture of the models' predictions, computed as one
        prediction: the models share the transition and differ only in the process noise,
        which is linear in the acceleration variance, so mixing, predicting and combining
        equals predicting the combined state with the expected variance sum_j c_j q_j
        (exact; :meth:`_predict_models` is needed only to fuse an estimate)."""
        assert self.full is not None
        f = self.full
        c = self._predicted_probabilities((stamp_ns - f.stamp_ns) / NS)
        q = sum(cj * qj for cj, qj in zip(c, self.params.accel_vars, strict=True))
        return self._predict(f, stamp_ns, ego_accel_mps2, var_b_new, q)

    def _predict_models(self, stamp_ns: int, ego_accel_mps2: float, var_b_new: float
                        ) -> tuple[list[_Full], tuple[float, ...]]:
        """The interacting-multiple-model prediction: each model starts from the mixture
        of the models' states weighted by the chance that it is the one at
        ``stamp_ns`` (mixing), and is predicted with its own process noise. Returns the
        predicted states and the models' predicted probabilities. With one model this is
        the plain Kalman prediction."""
        qs = self.params.accel_vars
        if len(qs) == 1:
            assert self.full is not None
            return ([self._predict(self.full, stamp_ns, ego_accel_mps2, var_b_new, qs[0])],
                    (1.0,))
        t = (stamp_ns - self._models[0].stamp_ns) / NS
        p = self.params.transition(t)
        mu = self.model_probabilities
        predicted = self._predicted_probabilities(t)
        out = []
        for j in range(2):
            # the chance that model 0 was the one, given model j now
            w0 = p[0][j] * mu[0] / predicted[j] if predicted[j] > 0 else mu[0]
            mixed = _moments(self._models, (w0, 1.0 - w0))
            out.append(self._predict(mixed, stamp_ns, ego_accel_mps2, var_b_new, qs[j]))
        return out, predicted

    def predicted(self, stamp_ns: int, ego_accel_mps2: float) -> LeadState:
        """The (gap, relative speed) state predicted to ``stamp_ns`` (not stored).

        Raises:
            InputError: before the first estimate, or for a stamp before the state's.
        """
        f = self.full
        if f is None:
            raise InputError('the lead filter has no estimate yet')
        if stamp_ns < f.stamp_ns:
            raise InputError(f'cannot predict {(f.stamp_ns - stamp_ns) / NS:.3f} s backwards')
        g = self._predict_combined(stamp_ns, ego_accel_mps2, f.var_b)
        return LeadState(stamp_ns, g.d, g.r, g.dd, g.dr, g.rr)

    def update(self, stamp_ns: int, mean_m: float, var_m2: float, ego_accel_mps2: float) -> bool:
        """Predict to ``stamp_ns`` with the ego acceleration since the last estimate,
        then fuse the estimate. Returns False when it was not fused (late or outlier).

        Raises:
            InputError: for a non-finite estimate or ego acceleration, or a negative
                variance.
        """
        if not (math.isfinite(mean_m) and math.isfinite(var_m2) and var_m2 >= 0
                and math.isfinite(ego_accel_mps2)):
            raise InputError(f'lead filter: bad input ({mean_m}, {var_m2}, '
                             f'{ego_accel_mps2})')
        if self.full is None:
            self._start(stamp_ns, mean_m, min(var_m2, self.params.max_measurement_var_m2))
            self.updates += 1
            return True
        if stamp_ns <= self.full.stamp_ns:
            self.late += 1
            return False
        var_m2 = min(var_m2, self.params.max_measurement_var_m2)
        models, predicted = self._predict_models(stamp_ns, ego_accel_mps2, var_m2)
        f = _moments(models, predicted)
        w = self.params.white_measurement_var_m2
        innov = mean_m - f.d - f.b
        h_d, h_r, h_b = f.dd + f.db, f.dr + f.rb, f.db + f.bb     # P H^T, H = (1, 0, 1)
        s_var = h_d + h_b + w
        self.last_nis = innov * innov / s_var
        if self.last_nis > self.params.gate_nis:
            self.outliers += 1
            self._consecutive_outliers += 1
            if innov < 0:
                # a lead much closer than predicted is never dismissed: it may be a lead
                # that came into range or cut in, and rejecting it would delay braking.
                # Gap and error restart from it; the relative speed keeps its mean with
                # the prior's variance added (a closing lead stays closing)
                self.reinits += 1
                self._restart_keeping_speed(stamp_ns, mean_m, var_m2, f)
                return True
            if self._consecutive_outliers >= self.params.reinit_after_rejections:
                self.reinits += 1
                self._start(stamp_ns, mean_m, var_m2)
                return True
            # the prediction stands, with the error model of the estimates it trusts
            self._set(*self._predict_models(stamp_ns, ego_accel_mps2, self.full.var_b))
            return False
        self._consecutive_outliers = 0
        if len(models) == 1:
            self._set([_joseph(f, stamp_ns, innov, (h_d / s_var, h_r / s_var, h_b / s_var),
                               w)], (1.0,))
        else:
            updated, likelihood = [], []
            for g, prob in zip(models, predicted, strict=True):
                g_innov = mean_m - g.d - g.b
                gd, gr, gb = g.dd + g.db, g.dr + g.rb, g.db + g.bb
                g_var = gd + gb + w
                updated.append(_joseph(g, stamp_ns, g_innov, (gd / g_var, gr / g_var,
                                                              gb / g_var), w))
                likelihood.append(prob * math.exp(-0.5 * g_innov * g_innov / g_var)
                                  / math.sqrt(g_var))
            self._set(updated, _normalised(likelihood, predicted))
        assert self.full is not None
        self._excess_m = max(0.0, self.full.d - mean_m)
        self._beyond_since_ns = None
        self.updates += 1
        return True

    def update_beyond(self, stamp_ns: int, range_m: float, ego_accel_mps2: float) -> bool:
        """Fuse a reading that says only "gap > ``range_m``" (module docstring): predict
        the track to ``stamp_ns`` and truncate its gap at the range. Returns True when a
        track took it; False without a track, for a late reading, or when the track was
        dropped because it saw only such readings for ``beyond_range_drop_s``.

        Raises:
            InputError: for a non-finite range or ego acceleration.
        """
        if not (math.isfinite(range_m) and math.isfinite(ego_accel_mps2)):
            raise InputError(f'lead filter: bad beyond-range input ({range_m}, '
                             f'{ego_accel_mps2})')
        f = self.full
        if f is None:
            return False
        if stamp_ns <= f.stamp_ns:
            self.late += 1
            return False
        if self._beyond_since_ns is None:
            self._beyond_since_ns = stamp_ns
        elif stamp_ns - self._beyond_since_ns >= self.params.beyond_range_drop_s * NS:
            self.drops += 1
            self.reset()
            return False
        models, predicted = self._predict_models(stamp_ns, ego_accel_mps2, f.var_b)
        # each model's chance of a gap above the range weighs it (its likelihood)
        above = [prob * (0.5 * math.erfc((range_m - g.d) / math.sqrt(2.0 * g.dd))
                         if g.dd > 0.0 else float(g.d > range_m))
                 for g, prob in zip(models, predicted, strict=True)]
        probabilities = (1.0,) if len(models) == 1 else _normalised(above, predicted)
        self._set([_truncate_gap(g, range_m) for g in models], probabilities)
        self._excess_m = 0.0
        self.beyond_updates += 1
        return True

    def _restart_keeping_speed(self, stamp_ns: int, mean_m: float, var_m2: float,
                               f: _Full) -> None:
        sr2 = self.params.initial_rel_speed_std_mps ** 2
        w = self.params.white_measurement_var_m2
        self._set_single(_Full(stamp_ns, mean_m, f.r, 0.0, var_m2 + w, 0.0, -var_m2,
                               f.rr + sr2, 0.0, var_m2, var_m2))
        self._consecutive_outliers = 0
        self._excess_m = 0.0

    def predict_state(self, s: LeadState, dt_s: float, ego_accel_mps2: float) -> LeadState:
        """A (gap, relative speed) state ``s`` predicted ``dt_s`` ahead with the ego at
        ``ego_accel_mps2``."""
        d, r, p_dd, p_dr, p_rr = predict_state(s, dt_s, ego_accel_mps2,
                                               self.params.lead_accel_std_mps2)
        return LeadState(s.stamp_ns + int(round(dt_s * NS)), d, r, p_dd, p_dr, p_rr)

    def state_at(self, stamp_ns: int, ego_accel_mps2: float) -> LeadState:
        """The state the controller uses at ``stamp_ns``: predicted there, with
        ``gap_variance_floor`` its gap variance raised to the newest estimate's sigma^2
        where it is smaller, and its relative-speed variance raised to sigma^2 / W^2
        (W = ``rel_speed_floor_window_s``) where that is larger (raising a diagonal entry
        keeps P positive semi-definite), and with ``gap_not_above_reading`` its gap
        lowered by how far the filter's gap lay above the newest fused estimate.

        Raises:
            InputError: before the first estimate, or for a stamp before the state's.
        """
        s = self.predicted(stamp_ns, ego_accel_mps2)
        f = self.full
        gap, p_dd, p_rr = s.gap_m, s.p_dd, s.p_rr
        if self.params.gap_variance_floor and f is not None and p_dd < f.var_b:
            p_dd = f.var_b
        window = self.params.rel_speed_floor_window_s
        if window > 0 and f is not None and p_rr < f.var_b / (window * window):
            p_rr = f.var_b / (window * window)
        if self.params.gap_not_above_reading and self._excess_m > 0:
            gap = gap - self._excess_m
        return LeadState(s.stamp_ns, gap, s.rel_speed_mps, p_dd, s.p_dr, p_rr)
