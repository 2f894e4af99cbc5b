"""The Intelligent Driver Model baseline (profile ``idm``)."""

from __future__ import annotations

import math

import pytest

from acc_controller.errors import ParameterError
from acc_controller.idm import IdmPlanner, idm_accel
from acc_controller.lead_filter import LeadState
from acc_controller.params import MpcParams
from acc_controller.profiles import profile_params
from acc_controller.supervisor import Supervisor, SupervisorParams, TickStatus

P = profile_params('idm')


def test_idm_by_hand() -> None:
    """a = a_max (1 - (v/v0)^4 - (s*/s)^2) with s* = s0 + v T + v dv / (2 sqrt(a b)):
    s0 = d_s = 15 m, T = 1 s, a = 1.5, b = 2 (the profile's values)."""
    assert (P.stop_distance_m, P.idm_time_headway_s, P.idm_accel_mps2, P.idm_decel_mps2) == \
        (15.0, 1.0, 1.5, 2.0)
    # 20 m/s behind a lead at the same speed, 50 m, v0 = 25 m/s
    want = 1.5 * (1 - (20 / 25) ** 4 - ((15 + 20) / 50) ** 2)
    assert idm_accel(50.0, 20.0, 0.0, 25.0, P) == pytest.approx(want)
    # closing at 5 m/s: the dynamic term adds v dv / (2 sqrt(3))
    star = 15 + 20 + 20 * 5 / (2 * math.sqrt(3.0))
    want = 1.5 * (1 - (20 / 25) ** 4 - (star / 80) ** 2)
    assert idm_accel(80.0, 20.0, -5.0, 25.0, P) == pytest.approx(want)
    # free road: the gap term vanishes
    assert idm_accel(1e9, 10.0, 0.0, 20.0, P) == pytest.approx(1.5 * (1 - 0.5 ** 4))
    # a receding lead never pulls the desired gap below s0
    assert idm_accel(30.0, 10.0, 20.0, 20.0, P) == pytest.approx(
        1.5 * (1 - 0.5 ** 4 - 0.5 ** 2))


def test_idm_limits() -> None:
    """Clipped to [a_min, a_max]; no gap or a set speed of 0 brakes at a_min."""
    assert idm_accel(2.0, 20.0, -5.0, 25.0, P) == P.accel_min_mps2
    assert idm_accel(0.0, 0.0, 0.0, 25.0, P) == P.accel_min_mps2
    assert idm_accel(100.0, 5.0, 0.0, 0.0, P) == P.accel_min_mps2
    assert idm_accel(1e9, 0.0, 0.0, 30.0, P) == pytest.approx(P.idm_accel_mps2)


def test_planner_rolls_the_model_forward() -> None:
    """The plan re-evaluates the IDM at each predicted step with the lead speed held."""
    planner = IdmPlanner(P)
    res = planner.solve_state(LeadState(0, 40.0, -2.0, 0.1, 0.0, 0.1), 1.0, 0.0, 20.0, 22.0)
    a0 = idm_accel(40.0, 20.0, -2.0, 22.0, P)
    assert res.ok and res.command_mps2 == pytest.approx(a0)
    v1 = 20.0 + a0
    assert res.speed_mps[0] == pytest.approx(v1)
    gap1 = 40.0 + (18.0 - 0.5 * (20.0 + v1))
    assert res.headway_mean_m[0] == pytest.approx(gap1)
    assert res.accel_mps2[1] == pytest.approx(idm_accel(gap1, v1, 18.0 - v1, 22.0, P))


def test_idm_needs_the_filter_and_positive_parameters() -> None:
    """planner: idm with a two-point prediction, or a non-positive IDM parameter, is a
    named parameter error."""
    with pytest.raises(ParameterError, match='prediction: filter'):
        MpcParams(planner='idm', prediction='paper')
    with pytest.raises(ParameterError, match='planner must be'):
        MpcParams(planner='pid')
    with pytest.raises(ParameterError, match='idm_decel_mps2'):
        MpcParams(planner='idm', prediction='filter', idm_decel_mps2=0.0)


def test_supervisor_drives_the_idm_from_the_filter() -> None:
    """In the supervisor the profile idm solves from the first estimate (the filter's
    state) and its diagnostics-facing result is the IDM's command."""
    sup = Supervisor(P, SupervisorParams(set_speed_mps=25.0))
    assert isinstance(sup.mpc, IdmPlanner)
    ns = 1_000_000_000
    for k in range(6):
        sup.set_speed(k * ns // 10, 20.0)
        sup.add_estimate(k * ns // 10, 30.0 - 0.2 * k, 0.04)
    res = sup.tick(5 * ns // 10)
    assert res.status is TickStatus.SOLVED and res.lead is not None
    assert res.accel_mps2 < 0        # 29 m at 20 m/s is closer than s0 + v T = 35 m
