"""What a headway estimate says about the lead: in range, beyond range, or no lead.

The contract's headway message carries a Gaussian N(p, sigma^2) and nothing else. A
camera ensemble trained with censored labels (acc_perception.train) answers a far lead
with a mean at or past its range R and a large variance, and an empty road with a mean
past the farthest lead its training set held. The same three-way reading of such an
estimate is needed by the perception's diagnostics, the controller's lead filter and
the ``/acc/lead`` output, so it is written once here:

* ``no_lead`` when the mean lies at or beyond ``no_lead_m`` (more likely than not,
  there is nothing within the farthest distance the camera was taught);
* else ``beyond_range`` when P(d > R) = 1 - Phi((R - p) / sigma) >= 0.9 (the estimate
  says "farther than the range" rather than giving a distance);
* else ``in_range``.

The threshold is asymmetric on purpose. Reading an estimate as beyond the range makes the
controller drop it as a distance; reading it as in range keeps it, with its variance,
which the chance constraint then answers with caution. An ambiguous estimate (a mean
near R, or an out-of-distribution scene with a wide sigma) therefore stays in range.
"""

from __future__ import annotations

import math
from enum import Enum


class LeadStatus(Enum):
    """The three readings of a headway estimate."""

    IN_RANGE = 'in_range'
    BEYOND_RANGE = 'beyond_range'
    NO_LEAD = 'no_lead'


BEYOND_RANGE_PROBABILITY = 0.9
"""P(d > R) at or above which an estimate is read as beyond the range."""


def prob_beyond(mean_m: float, var_m2: float, range_m: float) -> float:
    """P(d > range_m) under N(mean, var): 1 - Phi((range - mean) / sigma); for a zero
    variance, 1 when the mean lies beyond the range and 0 otherwise."""
    if var_m2 <= 0.0:
        return 1.0 if mean_m > range_m else 0.0
    return 0.5 * math.erfc((range_m - mean_m) / math.sqrt(2.0 * var_m2))


def lead_status(mean_m: float, var_m2: float, range_m: float, no_lead_m: float) -> LeadStatus:
    """Read an estimate (p [m], sigma^2 [m^2]) against a camera's range R = ``range_m``
    and its no-lead distance ``no_lead_m`` (> R); see the module docstring."""
    if mean_m >= no_lead_m:
        return LeadStatus.NO_LEAD
    if prob_beyond(mean_m, var_m2, range_m) >= BEYOND_RANGE_PROBABILITY:
        return LeadStatus.BEYOND_RANGE
    return LeadStatus.IN_RANGE
