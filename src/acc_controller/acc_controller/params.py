"""MPC parameters, validated in one place; the dataclass defaults are the paper's
(Section IV-B), and :mod:`acc_controller.profiles` names the presets built on them."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from acc_controller.errors import ParameterError

SLACK_MODES = ('paper', 'priority')
"""``paper``: the L1 slack rho * delta in the cost (Prop. 3). ``priority``: the total
slack is minimised first, the cost only among the plans that reach that minimum."""
PLANNERS = ('mpc', 'idm')
"""``mpc``: the chance-constrained QP of Prop. 3; ``idm``: the Intelligent Driver Model
(:mod:`acc_controller.idm`), a baseline that ignores the variance."""
PREDICTION_MODES = ('paper', 'exact', 'filter')
"""``paper``: Prop. 2 as printed; ``exact``: the two-point estimator with its exact
variance; ``filter``: the lead-state Kalman filter (:mod:`acc_controller.lead_filter`)."""


@dataclass(frozen=True)
class MpcParams:
    """Stochastic MPC settings (Prop. 3). Units are in the names."""

    horizon_steps: int = 3
    step_s: float = 1.0
    stop_distance_m: float = 15.0
    time_headway_s: float = 0.0
    r1: float = 1.0
    r2: float = 5.0
    q1: float = 5.0
    q2: float = 1.0
    rho: float = 50.0
    epsilon: tuple[float, ...] = (0.2, 0.4, 0.6)
    speed_min_mps: float = 0.0
    speed_max_mps: float = 34.0
    accel_min_mps2: float = -6.0
    accel_max_mps2: float = 6.0
    fallback_accel_mps2: float = -2.0
    solver_eps: float = 1e-6
    solver_max_iter: int = 20000
    slack: str = 'paper'
    prediction: str = 'paper'
    priority_tolerance_m: float = 1e-3
    planner: str = 'mpc'
    idm_accel_mps2: float = 1.5
    idm_decel_mps2: float = 2.0
    idm_time_headway_s: float = 1.0
    idm_exponent: float = 4.0
    approach_decel_mps2: float = 0.0

    def __post_init__(self) -> None:
        """Check every parameter; raise :class:`ParameterError` naming the first bad one."""
        if not isinstance(self.horizon_steps, int) or self.horizon_steps < 1:
            raise ParameterError(f'horizon_steps must be an integer >= 1, got {self.horizon_steps}')
        object.__setattr__(self, 'epsilon', tuple(float(e) for e in self.epsilon))
        for name in ('step_s', 'stop_distance_m', 'time_headway_s', 'r1', 'r2', 'q1', 'q2',
                     'rho', 'speed_min_mps', 'speed_max_mps', 'accel_min_mps2',
                     'accel_max_mps2', 'fallback_accel_mps2', 'solver_eps'):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f'{name} must be finite, got {getattr(self, name)}')
        if self.step_s <= 0:
            raise ParameterError(f'step_s must be > 0, got {self.step_s}')
        for name in ('r1', 'r2', 'q1', 'q2', 'rho'):
            if getattr(self, name) <= 0:
                raise ParameterError(f'{name} must be > 0, got {getattr(self, name)}')
        if self.stop_distance_m < 0 or self.time_headway_s < 0:
            raise ParameterError('stop_distance_m and time_headway_s must be >= 0')
        if len(self.epsilon) != self.horizon_steps:
            raise ParameterError(f'epsilon needs {self.horizon_steps} values (one per step), '
                                 f'got {len(self.epsilon)}')
        for i, e in enumerate(self.epsilon):
            if not 0.0 < e <= 1.0:
                raise ParameterError(f'epsilon[{i}] must be in (0, 1], got {e}')
        if not self.accel_min_mps2 < 0 < self.accel_max_mps2:
            raise ParameterError(f'need accel_min_mps2 < 0 < accel_max_mps2, got '
                                 f'{self.accel_min_mps2}, {self.accel_max_mps2}')
        if not self.speed_min_mps < self.speed_max_mps:
            raise ParameterError(f'need speed_min_mps < speed_max_mps, got '
                                 f'{self.speed_min_mps}, {self.speed_max_mps}')
        if not self.accel_min_mps2 <= self.fallback_accel_mps2 <= 0:
            raise ParameterError('fallback_accel_mps2 must be in [accel_min_mps2, 0]')
        if self.solver_eps <= 0 or self.solver_max_iter < 1:
            raise ParameterError('solver_eps must be > 0 and solver_max_iter >= 1')
        if self.slack not in SLACK_MODES:
            raise ParameterError(f'slack must be one of {", ".join(SLACK_MODES)}, got '
                                 f'{self.slack!r}')
        if self.prediction not in PREDICTION_MODES:
            raise ParameterError(f'prediction must be one of {", ".join(PREDICTION_MODES)}, '
                                 f'got {self.prediction!r}')
        if self.planner not in PLANNERS:
            raise ParameterError(f'planner must be one of {", ".join(PLANNERS)}, got '
                                 f'{self.planner!r}')
        if self.planner == 'idm' and self.prediction != 'filter':
            raise ParameterError('planner: idm needs prediction: filter (it follows the '
                                 'lead-state filter\'s gap and relative speed)')
        for name in ('idm_accel_mps2', 'idm_decel_mps2', 'idm_exponent'):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ParameterError(f'{name} must be > 0, got {getattr(self, name)}')
        if not (math.isfinite(self.approach_decel_mps2) and self.approach_decel_mps2 >= 0):
            raise ParameterError(f'approach_decel_mps2 must be >= 0 (0: off), got '
                                 f'{self.approach_decel_mps2}')
        if not (math.isfinite(self.idm_time_headway_s) and self.idm_time_headway_s >= 0):
            raise ParameterError(f'idm_time_headway_s must be >= 0, got '
                                 f'{self.idm_time_headway_s}')
        if not (math.isfinite(self.priority_tolerance_m) and self.priority_tolerance_m > 0):
            raise ParameterError(f'priority_tolerance_m must be > 0, got '
                                 f'{self.priority_tolerance_m}')

    @classmethod
    def from_mapping(cls, values: dict[str, Any], base: MpcParams | None = None) -> MpcParams:
        """Override ``base`` (default: the paper's) with ``values``.

        Raises:
            ParameterError: on an unknown key or a bad value.
        """
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ParameterError(f'unknown parameter(s): {", ".join(sorted(unknown))}')
        conv: dict[str, Any] = {}
        for k, v in values.items():
            if k == 'epsilon':
                conv[k] = tuple(float(x) for x in v)
            elif k in ('slack', 'prediction', 'planner'):
                if not isinstance(v, str):
                    raise ParameterError(f'{k} must be a string, got {v!r}')
                conv[k] = v
            elif k in ('horizon_steps', 'solver_max_iter'):
                if isinstance(v, bool) or not float(v).is_integer():
                    raise ParameterError(f'{k} must be an integer, got {v!r}')
                conv[k] = int(v)
            else:
                try:
                    conv[k] = float(v)
                except (TypeError, ValueError) as exc:
                    raise ParameterError(f'{k} must be a number, got {v!r}') from exc
        base = base or cls()
        if 'horizon_steps' in conv and 'epsilon' not in conv \
                and conv['horizon_steps'] != base.horizon_steps:
            raise ParameterError('changing horizon_steps needs an epsilon list of that length')
        return replace(base, **conv)



def typed_settings(cls: type[Any], values: dict[str, Any]) -> dict[str, Any]:
    """``values`` checked against the types of the frozen dataclass ``cls``'s defaults
    and converted to them (an int for a float field becomes a float), so a settings
    dataclass gets the same named error for a wrong type whether its module runs
    compiled, which checks types before ``__post_init__``, or interpreted.

    Raises:
        ParameterError: for an unknown key or a value of the wrong type.
    """
    defaults = {f.name: f.default for f in fields(cls)}
    out: dict[str, Any] = {}
    for key, value in values.items():
        if key not in defaults:
            raise ParameterError(f'unknown setting {key!r} of {cls.__name__}')
        default = defaults[key]
        if isinstance(default, bool):
            ok = isinstance(value, bool)
        elif isinstance(default, int):
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif isinstance(default, float):
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            value = float(value) if ok else value
        elif isinstance(default, str):
            ok = isinstance(value, str)
        else:
            ok = True       # no default to compare with: the dataclass checks it
        if not ok:
            raise ParameterError(f'{key} must be a {type(default).__name__}, got {value!r}')
        out[key] = value
    return out

PARAM_DOCS: dict[str, str] = {
    'horizon_steps': 'prediction horizon N [steps]',
    'step_s': 'prediction step Dt [s] (also the gap between the two estimates of Prop. 2)',
    'stop_distance_m': 'ACC stopping distance d_s [m]',
    'time_headway_s': 'constant time headway T_s [s]',
    'r1': 'weight of a^2 (effort)',
    'r2': 'weight of (a_i - a_{i-1})^2 (comfort)',
    'q1': 'weight of (v - v_s)^2 (speed tracking)',
    'q2': 'weight of the mean relative speed squared (following)',
    'rho': 'weight of the safety slack delta',
    'epsilon': 'chance-constraint risk per step eps_i in (0, 1]',
    'speed_min_mps': 'v_min [m/s]',
    'speed_max_mps': 'v_max [m/s]',
    'accel_min_mps2': 'a_min [m/s^2]',
    'accel_max_mps2': 'a_max [m/s^2]',
    'fallback_accel_mps2': 'command used when the QP cannot be solved [m/s^2]',
    'solver_eps': 'OSQP absolute and relative tolerance (the solution is then polished)',
    'solver_max_iter': 'OSQP iteration limit',
    'slack': 'paper: L1 slack rho*delta in the cost (Prop. 3); priority: minimise the '
             'total constraint violation first, the cost only among plans that reach it',
    'prediction': 'paper: Prop. 2 as printed; exact: two-point estimator with its exact '
                  'variance; filter: lead-state Kalman filter (needs a history: not in '
                  'the stateless acc mpc solve)',
    'priority_tolerance_m': 'slack: priority: how far above the minimal total slack the '
                            'second solve may go [m]',
    'planner': 'mpc: the chance-constrained QP (Prop. 3); idm: the Intelligent Driver '
               'Model on the lead-state filter\'s mean gap and relative speed (a baseline '
               'that ignores the variance; the profile idm)',
    'idm_accel_mps2': 'planner: idm: maximum acceleration a [m/s^2]',
    'idm_decel_mps2': 'planner: idm: comfortable deceleration b [m/s^2]',
    'idm_time_headway_s': 'planner: idm: desired time gap T [s] (its minimum gap s0 is '
                          'stop_distance_m)',
    'idm_exponent': 'planner: idm: free-road exponent delta',
    'approach_decel_mps2': 'comfortable approach (prediction: filter, the safe profile): '
                           'the speed reference is capped at the speed from which the ego '
                           'comes down to the lead\'s at this deceleration before the gap\'s '
                           'first-step quantile reaches d_s [m/s^2]; 0 = off (the paper)',
}
