"""The three-way reading of a headway estimate, against scipy's normal distribution."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from acc_msgs_py.lead_status import LeadStatus, lead_status, prob_beyond


@pytest.mark.parametrize(('mean', 'var'), [(10.0, 4.0), (25.0, 1.0), (40.0, 100.0),
                                           (24.0, 0.25), (80.0, 900.0)])
def test_prob_beyond_is_the_normal_survival_function(mean: float, var: float) -> None:
    """P(d > R) = 1 - Phi((R - p) / sigma), checked independently with scipy."""
    assert prob_beyond(mean, var, 25.0) == pytest.approx(
        float(norm.sf(25.0, loc=mean, scale=np.sqrt(var))), abs=1e-12)


def test_zero_variance_is_a_step() -> None:
    """A zero variance is a point estimate: beyond exactly when the mean is."""
    assert prob_beyond(25.1, 0.0, 25.0) == 1.0 and prob_beyond(24.9, 0.0, 25.0) == 0.0


def test_status_boundaries() -> None:
    """In range below R with a small sigma and wherever P(d > R) < 0.9 (the cautious
    side); beyond from P(d > R) = 0.9 on; no lead from the no-lead distance on,
    whatever the variance."""
    assert lead_status(20.0, 1.0, 25.0, 75.0) is LeadStatus.IN_RANGE
    assert lead_status(25.0, 1.0, 25.0, 75.0) is LeadStatus.IN_RANGE      # P = 0.5
    z90 = float(norm.ppf(0.9))
    assert lead_status(25.0 + z90 * 2.0 + 1e-6, 4.0, 25.0, 75.0) is LeadStatus.BEYOND_RANGE
    assert lead_status(25.0 + z90 * 2.0 - 1e-3, 4.0, 25.0, 75.0) is LeadStatus.IN_RANGE
    assert lead_status(40.0, 100.0, 25.0, 75.0) is LeadStatus.BEYOND_RANGE  # P = 0.93
    assert lead_status(40.0, 400.0, 25.0, 75.0) is LeadStatus.IN_RANGE      # P = 0.77
    assert lead_status(75.0, 1e4, 25.0, 75.0) is LeadStatus.NO_LEAD
    # a far mean with a huge sigma says little: it stays a (very uncertain) distance
    assert lead_status(30.0, 1e6, 25.0, 75.0) is LeadStatus.IN_RANGE
