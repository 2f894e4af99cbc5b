"""The one Gaussian check, and the three boundaries that use it refuse alike."""

from __future__ import annotations

import math

import pytest

from acc_controller.errors import InputError
from acc_controller.params import MpcParams
from acc_controller.prediction import Estimate, check_estimate
from acc_controller.supervisor import Supervisor, SupervisorParams
from acc_msgs_py import convert
from acc_msgs_py.errors import EstimateError
from acc_msgs_py.validate import gaussian_problem

BAD = [(math.nan, 1.0, 'mean nan is not finite'), (math.inf, 1.0, 'mean inf is not finite'),
       (10.0, math.nan, 'variance nan is not finite'),
       (10.0, -1e-9, 'variance -1e-09 is negative')]


def test_gaussian_problem() -> None:
    """Finite mean and variance >= 0 pass (zero variance too); anything else is named."""
    assert gaussian_problem(10.0, 0.0) is None and gaussian_problem(-3.0, 1e30) is None
    for mean, var, why in BAD:
        assert gaussian_problem(mean, var) == why


@pytest.mark.parametrize(('mean', 'var', 'why'), BAD)
def test_every_boundary_refuses_with_the_same_reason(mean: float, var: float,
                                                     why: str) -> None:
    """The converter, the prediction and the supervisor each raise their own named error
    with the shared reason."""
    with pytest.raises(EstimateError, match=why):
        convert.headway_to_msg(convert.HeadwayEstimate(1, mean, var))
    with pytest.raises(InputError, match=why):
        check_estimate(Estimate(mean, var), 'estimate')
    sup = Supervisor(MpcParams(), SupervisorParams())
    with pytest.raises(InputError, match=why):
        sup.add_estimate(1, mean, var)
    assert sup.rejected_inputs == 1
