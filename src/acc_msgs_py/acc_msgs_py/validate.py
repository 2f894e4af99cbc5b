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
