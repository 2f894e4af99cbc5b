"""The plant against closed-form motion, the actuator lag and collision detection."""

from __future__ import annotations

import math

import pytest

from acc_sim.errors import SimError
from acc_sim.plant import CarFollowingPlant, PlantParams, VehicleState, kinematic_step


def test_kinematic_step_is_the_papers_equation() -> None:
    """x += v dt + a dt^2 / 2, v += a dt."""
    s = kinematic_step(VehicleState(1.0, 10.0, 0.0), 2.0, 0.5)
    assert s.position_m == pytest.approx(1.0 + 5.0 + 0.25)
    assert s.speed_mps == pytest.approx(11.0)


def test_stops_at_zero_speed() -> None:
    """Braking never reverses: the vehicle stops where v reaches 0."""
    s = kinematic_step(VehicleState(0.0, 1.0, 0.0), -4.0, 1.0)
    assert s.speed_mps == 0.0
    assert s.position_m == pytest.approx(1.0 * 0.25 - 0.5 * 4.0 * 0.25 ** 2)


def test_constant_speed_motion_closed_form() -> None:
    """With no command and a constant lead, the gap changes linearly."""
    plant = CarFollowingPlant(PlantParams(), headway_m=30.0, ego_speed_mps=20.0,
                              lead_speed_mps=15.0)
    for _ in range(300):
        plant.step(15.0)
    assert plant.time_s == pytest.approx(3.0)
    assert plant.headway_m == pytest.approx(30.0 - 5.0 * 3.0, abs=1e-9)


def test_actuator_lag_step_response() -> None:
    """A command step reaches 1 - e^{-t/tau} of its value after t (tau = 0.5 s)."""
    plant = CarFollowingPlant(PlantParams(), headway_m=100.0, ego_speed_mps=10.0,
                              lead_speed_mps=10.0)
    plant.set_command(2.0)
    for _ in range(50):
        plant.step(10.0)
    assert plant.ego.accel_mps2 == pytest.approx(2.0 * (1 - math.exp(-1.0)), rel=1e-9)
    for _ in range(250):
        plant.step(10.0)
    assert plant.ego.accel_mps2 == pytest.approx(2.0 * (1 - math.exp(-6.0)), rel=1e-9)


def test_acceleration_limits() -> None:
    """The achieved acceleration stays inside [a_min, a_max]."""
    plant = CarFollowingPlant(PlantParams(actuator_tau_s=0.0), headway_m=100.0,
                              ego_speed_mps=10.0, lead_speed_mps=10.0)
    plant.set_command(-50.0)
    plant.step(10.0)
    assert plant.ego.accel_mps2 == -6.0


def test_collision_is_recorded_and_ends_motion() -> None:
    """d <= 0 records time and speeds; later steps do nothing."""
    plant = CarFollowingPlant(PlantParams(), headway_m=1.0, ego_speed_mps=10.0,
                              lead_speed_mps=0.0)
    for _ in range(100):
        plant.step(0.0)
    assert plant.collision is not None
    assert plant.collision.time_s == pytest.approx(0.1, abs=0.011)
    assert plant.collision.ego_speed_mps == pytest.approx(10.0)
    t = plant.time_s
    plant.step(0.0)
    assert plant.time_s == t


def test_invalid_parameters() -> None:
    """Named errors for impossible plants and NaN commands."""
    with pytest.raises(SimError):
        PlantParams(step_s=0.0)
    with pytest.raises(SimError):
        CarFollowingPlant(PlantParams(), headway_m=-1.0, ego_speed_mps=1.0, lead_speed_mps=1.0)
    plant = CarFollowingPlant(PlantParams(), headway_m=1.0, ego_speed_mps=1.0, lead_speed_mps=1.0)
    with pytest.raises(SimError):
        plant.set_command(math.nan)
