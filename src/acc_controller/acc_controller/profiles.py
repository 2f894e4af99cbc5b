"""The controller's named profiles: one place that says what ``paper`` and ``safe`` are.

* ``paper``: the published formulation, unchanged: Prop. 2 as printed (two-point
  relative speed, the paper's variance recursion) and Prop. 3's L1 slack rho * delta.
  It reproduces the paper and is kept for that; every table labels it.
* ``safe`` (the default of the node and of every command): the same weights and
  limits, with three changes that make the chance constraint win when it matters:
  ``slack: priority`` (the constraint violation is minimised before anything else, so an
  unsafe gap is answered with as much braking as it takes, up to a_min),
  ``prediction: filter`` (the lead-state Kalman filter gives the gap and relative speed
  with their covariance from the first frame on, predicts through dropouts and gates
  outliers) and a tighter risk at the first step of the horizon, eps_1 =
  :data:`SAFE_FIRST_STEP_EPSILON` instead of the paper's 0.2 (the later steps keep 0.4
  and 0.6: they are predictions the next solves revisit). The first step is the gap
  the plan commits to; at 20 % risk a reading with a mean far off and a sigma of metres
  (out of distribution) can clear d_s with the true gap far below it, at 5 % it does
  not. In distribution sigma is a few decimetres and the margin moves little
  (docs/perception_range.md and the README have the measured cases).
* ``idm``: a baseline, not uncertainty-aware: the Intelligent Driver Model
  (:mod:`acc_controller.idm`) on the lead-state filter's mean gap and relative speed,
  with the same stopping distance and acceleration limits.

A profile only chooses defaults: any parameter set explicitly (a node parameter, a
``params`` override) still wins.
"""

from __future__ import annotations

from dataclasses import replace

from acc_controller.errors import ParameterError
from acc_controller.params import MpcParams
from acc_msgs_py import contract

SAFE_FIRST_STEP_EPSILON = 0.05
"""The ``safe`` profile's chance-constraint risk eps_1 at the first step of the horizon."""

SAFE_APPROACH_DECEL_MPS2 = 1.0
"""The ``safe`` profile's comfortable-approach deceleration (``approach_decel_mps2``)."""

PROFILES: dict[str, dict[str, str]] = {
    'paper': {'slack': 'paper', 'prediction': 'paper', 'planner': 'mpc', 'safety': 'paper'},
    'safe': {'slack': 'priority', 'prediction': 'filter', 'planner': 'mpc', 'safety': 'safe'},
    'idm': {'slack': 'paper', 'prediction': 'filter', 'planner': 'idm', 'safety': 'paper'},
}
DEFAULT_PROFILE = contract.DEFAULT_CONTROLLER_PROFILE
if set(PROFILES) != set(contract.CONTROLLER_PROFILES):  # pragma: no cover - a coding error
    raise ImportError('acc_controller.profiles and contract.CONTROLLER_PROFILES disagree')
PROFILE_DOC = ('controller profile: safe (safety-priority slack, the lead-state '
               'filter and a 5 % risk at the first step; the default), paper (the '
               'published formulation, unchanged) or idm (the Intelligent Driver Model '
               'on the filter\'s mean, a baseline)')


def check_profile(name: str) -> str:
    """Return ``name`` if it is a known profile.

    Raises:
        ParameterError: naming the known profiles otherwise.
    """
    if name not in PROFILES:
        raise ParameterError(f'unknown controller profile {name!r}; known: '
                             f'{", ".join(sorted(PROFILES))}')
    return name


def profile_params(name: str, base: MpcParams | None = None) -> MpcParams:
    """``base`` (default: the paper's parameters) with the profile's choices applied.

    Raises:
        ParameterError: for an unknown profile.
    """
    choice = PROFILES[check_profile(name)]
    base = base or MpcParams()
    epsilon, approach = base.epsilon, base.approach_decel_mps2
    if choice['safety'] == 'safe':
        epsilon = (SAFE_FIRST_STEP_EPSILON,) + base.epsilon[1:]
        approach = SAFE_APPROACH_DECEL_MPS2
    return replace(base, slack=choice['slack'], prediction=choice['prediction'],
                   planner=choice['planner'], epsilon=epsilon, approach_decel_mps2=approach)
