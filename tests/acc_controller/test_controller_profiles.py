"""The named profiles: what each one chooses, that the paper's stays as published, and
that the ``safe`` profile's first-step risk is what makes it brake on a wide, far-off
reading."""

from __future__ import annotations

from dataclasses import replace

import pytest

from acc_controller.errors import ParameterError
from acc_controller.lead_filter import LeadState
from acc_controller.mpc import StochasticMpc
from acc_controller.params import MpcParams
from acc_controller.profiles import (
    SAFE_APPROACH_DECEL_MPS2,
    SAFE_FIRST_STEP_EPSILON,
    check_profile,
    profile_params,
)


def test_paper_profile_is_the_published_parameter_set() -> None:
    paper = profile_params('paper')
    assert paper == replace(MpcParams(), slack='paper', prediction='paper', planner='mpc')
    assert paper.epsilon == (0.2, 0.4, 0.6) and paper.approach_decel_mps2 == 0.0


def test_safe_profile_choices() -> None:
    """The first step's risk tightened, a comfortable approach, the rest the paper's."""
    safe = profile_params('safe')
    assert (safe.slack, safe.prediction, safe.planner) == ('priority', 'filter', 'mpc')
    assert SAFE_FIRST_STEP_EPSILON == 0.05 and SAFE_APPROACH_DECEL_MPS2 == 1.0
    assert safe.epsilon == (0.05, 0.4, 0.6) and safe.approach_decel_mps2 == 1.0
    idm = profile_params('idm')
    assert idm.epsilon == (0.2, 0.4, 0.6) and idm.approach_decel_mps2 == 0.0
    assert replace(safe, slack='paper', prediction='paper', epsilon=(0.2, 0.4, 0.6),
                   approach_decel_mps2=0.0) == profile_params('paper')


def test_explicit_parameters_win_over_the_profile() -> None:
    safe = MpcParams.from_mapping({'epsilon': [0.2, 0.4, 0.6]}, base=profile_params('safe'))
    assert safe.epsilon == (0.2, 0.4, 0.6) and safe.slack == 'priority'
    five = profile_params('safe', MpcParams(horizon_steps=5, epsilon=(0.3,) * 5))
    assert five.epsilon == (0.05, 0.3, 0.3, 0.3, 0.3)


def test_unknown_profile_is_named() -> None:
    with pytest.raises(ParameterError, match='known: idm, paper, safe'):
        check_profile('fast')


@pytest.mark.parametrize('first_eps, brakes', [(0.2, False), (SAFE_FIRST_STEP_EPSILON, True)])
def test_first_step_risk_decides_on_a_wide_far_reading(first_eps: float, brakes: bool) -> None:
    """The out-of-distribution reading that motivated the change: mean 33 m, sigma 18 m
    (a censored-label ensemble on a firetruck in rain 1-5 m ahead) that closes at 2 m/s,
    ego at 17 m/s. Its 20 % quantile one step ahead clears d_s = 15 m, its 5 % quantile
    does not: the plan speeds up at the paper's risk and brakes at a_min at the safe
    profile's."""
    params = replace(profile_params('safe'), epsilon=(first_eps, 0.4, 0.6))
    state = LeadState(0, 33.0, -2.0, 18.0 ** 2, 0.0, 1.0)
    res = StochasticMpc(params).solve_state(state, 1.0, 0.0, 17.0, 19.0)
    assert res.ok
    if brakes:
        assert res.command_mps2 == pytest.approx(-6.0)
    else:
        assert res.command_mps2 > 0.0
