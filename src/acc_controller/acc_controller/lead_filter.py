"""Lead-state estimation: a Kalman filter over the ensemble's headway estimates (not in
the paper; the ``safe`` profile's ``prediction: filter``).

State x = (d, r): the bumper-to-bumper gap d [m] and the relative speed r = v_lead -
v_ego [m/s]. Over an interval T with ego acceleration a_e (a known input, from the
odometry speeds at both ends) and lead acceleration w (unknown, white, standard deviation
``lead_accel_std_mps2``, constant over the interval):

    d+ = d + T r + T^2/2 (w - a_e),   r+ = r + T (w - a_e)

so F = [[1, T], [0, 1]], the input enters through g = (-T^2/2, -T), and the process noise
is Q = s_w^2 [[T^4/4, T^3/2], [T^3/2, T^2]]. Each estimate (p_k, sigma_k^2) is a direct
measurement of d with variance sigma_k^2. The filter starts from the first estimate
(gap p_0, variance sigma_0^2; relative speed 0 with the wide ``initial_rel_speed_std_mps``
prior), predicts through dropouts with the covariance growing, and gates outliers by the
normalised innovation squared (NIS); after ``reinit_after_rejections`` consecutive
rejections it restarts from the newest estimate, since a lead that really changed (a cut
in, a new lead) would otherwise be rejected for ever.

The ensemble's errors are strongly correlated from one frame to the next (the same scene
fools every frame the same way), which a Kalman filter assumes they are not. So the state
the controller uses (:meth:`LeadFilter.state_at`) never claims to know the gap better
than the newest estimate does: its gap variance is raised to sigma_k^2 when the filter's
is smaller (``gap_variance_floor``). The filter's own recursion is left untouched, so its
covariance is exact for independent errors (``tests/acc_controller/test_lead_filter.py``
checks it against Monte Carlo).

Everything is scalar Python: the 2 x 2 algebra is written out, which is several times
faster than NumPy for matrices this small.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from acc_controller.errors import InputError, ParameterError

NS = 1_000_000_000


@dataclass(frozen=True)
class LeadFilterParams:
    """Settings of the lead-state filter (SI units)."""

    lead_accel_std_mps2: float = 1.5
    initial_rel_speed_std_mps: float = 5.0
    gate_nis: float = 25.0
    reinit_after_rejections: int = 3
    gap_variance_floor: bool = True
    min_measurement_var_m2: float = 1e-4

    def __post_init__(self) -> None:
        """Validate; raise :class:`ParameterError` naming the first bad value."""
        for name in ('lead_accel_std_mps2', 'initial_rel_speed_std_mps', 'gate_nis',
                     'min_measurement_var_m2'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ParameterError(f'{name} must be finite and > 0, got {val}')
        if isinstance(self.reinit_after_rejections, bool) or not isinstance(
                self.reinit_after_rejections, int) or self.reinit_after_rejections < 1:
            raise ParameterError(f'reinit_after_rejections must be an integer >= 1, got '
                                 f'{self.reinit_after_rejections}')


FILTER_DOCS: dict[str, str] = {
    'lead_accel_std_mps2': 'lead acceleration standard deviation, the filter\'s and the '
                           'horizon\'s process noise [m/s^2]',
    'initial_rel_speed_std_mps': 'prior standard deviation of the relative speed at the '
                                 'first estimate (mean 0) [m/s]',
    'gate_nis': 'an estimate whose normalised innovation squared exceeds this is rejected '
                'as an outlier (25 = 5 sigma)',
    'reinit_after_rejections': 'restart the filter from the newest estimate after this '
                               'many consecutive outliers',
    'gap_variance_floor': 'never report a gap variance below the newest estimate\'s '
                          '(the ensemble\'s errors are correlated between frames)',
    'min_measurement_var_m2': 'lower bound on an estimate\'s variance inside the filter '
                              '(a zero-variance input such as the oracle stays usable) [m^2]',
}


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
    q = accel_std_mps2 * accel_std_mps2
    p_dd = s.p_dd + 2.0 * t * s.p_dr + t * t * s.p_rr + q * t ** 4 / 4.0
    p_dr = s.p_dr + t * s.p_rr + q * t ** 3 / 2.0
    p_rr = s.p_rr + q * t * t
    return d, r, p_dd, p_dr, p_rr


def horizon_variances(s: LeadState, steps: int, step_s: float, accel_std_mps2: float
                      ) -> tuple[list[float], list[float]]:
    """Exact marginal variances of (gap, relative speed) at the N horizon steps.

    The plan's ego accelerations are deterministic, so they move only the means; the
    covariance follows P+ = F P F^T + Q with the correlations kept. Returns
    (var_gap_1..N, var_rel_1..N)."""
    var_p, var_rel = [], []
    for _ in range(steps):
        _, _, p_dd, p_dr, p_rr = predict_state(s, step_s, 0.0, accel_std_mps2)
        s = s._replace(p_dd=p_dd, p_dr=p_dr, p_rr=p_rr)
        var_p.append(p_dd)
        var_rel.append(p_rr)
    return var_p, var_rel


class LeadFilter:
    """The Kalman filter described in the module docstring.

    Counters: ``updates`` (estimates fused), ``outliers`` (gated), ``reinits`` (restarts
    after repeated outliers), ``late`` (estimates older than the filter's time, which a
    filter cannot fuse and which are counted, not used)."""

    def __init__(self, params: LeadFilterParams | None = None) -> None:
        """Create an empty filter (no state until the first estimate)."""
        self.params = params or LeadFilterParams()
        self.state: LeadState | None = None
        self.last_measurement_var_m2 = math.nan
        self.last_nis = math.nan
        self.updates = 0
        self.outliers = 0
        self.reinits = 0
        self.late = 0
        self._consecutive_outliers = 0

    def reset(self) -> None:
        """Forget the state (counters are kept)."""
        self.state = None
        self._consecutive_outliers = 0

    def _start(self, stamp_ns: int, mean_m: float, var_m2: float) -> None:
        sr = self.params.initial_rel_speed_std_mps
        self.state = LeadState(stamp_ns, mean_m, 0.0, var_m2, 0.0, sr * sr)
        self._consecutive_outliers = 0

    def predicted(self, stamp_ns: int, ego_accel_mps2: float) -> LeadState:
        """The state predicted to ``stamp_ns`` (not stored).

        Raises:
            InputError: before the first estimate, or for a stamp before the state's.
        """
        s = self.state
        if s is None:
            raise InputError('the lead filter has no estimate yet')
        dt = (stamp_ns - s.stamp_ns) / NS
        if dt < 0:
            raise InputError(f'cannot predict {-dt:.3f} s backwards')
        if dt == 0:
            return s
        d, r, p_dd, p_dr, p_rr = predict_state(s, dt, ego_accel_mps2,
                                               self.params.lead_accel_std_mps2)
        return LeadState(stamp_ns, d, r, p_dd, p_dr, p_rr)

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
        r_var = max(var_m2, self.params.min_measurement_var_m2)
        self.last_measurement_var_m2 = r_var
        if self.state is None:
            self._start(stamp_ns, mean_m, r_var)
            self.updates += 1
            return True
        if stamp_ns <= self.state.stamp_ns:
            self.late += 1
            return False
        s = self.predicted(stamp_ns, ego_accel_mps2)
        innov = mean_m - s.gap_m
        s_var = s.p_dd + r_var
        self.last_nis = innov * innov / s_var
        if self.last_nis > self.params.gate_nis:
            self.outliers += 1
            self._consecutive_outliers += 1
            if self._consecutive_outliers >= self.params.reinit_after_rejections:
                self.reinits += 1
                self._start(stamp_ns, mean_m, r_var)
                return True
            self.state = s      # the prediction stands; the covariance has grown
            return False
        self._consecutive_outliers = 0
        k_d, k_r = s.p_dd / s_var, s.p_dr / s_var
        # Joseph form, written out for the scalar measurement H = (1, 0): keeps P
        # symmetric and positive semi-definite under rounding
        p_dd = (1 - k_d) ** 2 * s.p_dd + k_d * k_d * r_var
        p_dr = (1 - k_d) * (s.p_dr - k_r * s.p_dd) + k_d * k_r * r_var
        p_rr = s.p_rr - 2 * k_r * s.p_dr + k_r * k_r * (s.p_dd + r_var)
        self.state = LeadState(stamp_ns, s.gap_m + k_d * innov, s.rel_speed_mps + k_r * innov,
                               p_dd, p_dr, p_rr)
        self.updates += 1
        return True

    def state_at(self, stamp_ns: int, ego_accel_mps2: float) -> LeadState:
        """The state the controller uses at ``stamp_ns``: predicted there, with the gap
        variance floored at the newest estimate's when ``gap_variance_floor`` is set.

        Raises:
            InputError: before the first estimate, or for a stamp before the state's.
        """
        s = self.predicted(stamp_ns, ego_accel_mps2)
        if self.params.gap_variance_floor and s.p_dd < self.last_measurement_var_m2:
            # adding to the gap's own variance keeps P positive semi-definite
            s = s._replace(p_dd=self.last_measurement_var_m2)
        return s
