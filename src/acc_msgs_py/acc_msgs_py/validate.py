"""Validity checks of the quantities that cross package boundaries, written once.

Each returns the reason a value is invalid, or None; the caller raises its own named
error (the contract's converters, the controller's prediction and supervisor) with it,
so every boundary refuses the same inputs for the same reasons.
"""

from __future__ import annotations

import math


def gaussian_problem(mean: float, var: float) -> str | None:
    """Why (mean, var) is not a Gaussian estimate, or None: both finite, var >= 0."""
    if not math.isfinite(mean):
        return f'mean {mean} is not finite'
    if not math.isfinite(var):
        return f'variance {var} is not finite'
    if var < 0.0:
        return f'variance {var} is negative'
    return None


HEADWAY_MAX_M = 1000.0
"""The farthest headway estimate a consumer accepts [m]; farther is a unit or sensor
error (no camera ranges a car at a kilometre)."""


def headway_problem(mean_m: float, var_m2: float) -> str | None:
    """Why (mean, var) is not a headway estimate, or None: a Gaussian (see
    :func:`gaussian_problem`) with its mean in [0, :data:`HEADWAY_MAX_M`] m."""
    problem = gaussian_problem(mean_m, var_m2)
    if problem is not None:
        return problem
    if not 0.0 <= mean_m <= HEADWAY_MAX_M:
        return f'headway mean {mean_m} m outside [0, {HEADWAY_MAX_M:g}] m'
    return None


ACCEL_MAX_ABS_MPS2 = 20.0
"""The largest acceleration command a consumer accepts, either sign [m/s^2] (2 g: no
road vehicle brakes or accelerates harder; a larger value is a unit or sign error)."""


def accel_problem(accel_mps2: float) -> str | None:
    """Why ``accel_mps2`` is not an acceleration command, or None: finite, and within
    +-:data:`ACCEL_MAX_ABS_MPS2`."""
    if not math.isfinite(accel_mps2):
        return f'acceleration {accel_mps2} is not finite'
    if abs(accel_mps2) > ACCEL_MAX_ABS_MPS2:
        return (f'acceleration {accel_mps2} m/s^2 outside +-{ACCEL_MAX_ABS_MPS2:g} m/s^2')
    return None
