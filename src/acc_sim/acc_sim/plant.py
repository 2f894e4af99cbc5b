"""Longitudinal car-following plant: lead and ego kinematics with an actuator lag.

Both vehicles follow the paper's kinematics (Eq. 1),
x_{k+1} = x_k + v_k dt + a_k dt^2 / 2 and v_{k+1} = v_k + a_k dt, at ``step_s``
(100 Hz by default). The ego's acceleration follows the command through a first-order
lag of time constant ``actuator_tau_s`` (the classic ACC plant 1 / (s (tau s + 1))),
discretised exactly, then limited to [accel_min, accel_max]. Speeds never go below 0.
Positions are those of the ego's front bumper and the lead's rear bumper, so the headway
d = x_lead - x_ego is bumper to bumper; d <= 0 is a collision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from acc_sim.errors import SimError


@dataclass(frozen=True)
class PlantParams:
    """Plant constants (SI units)."""

    step_s: float = 0.01
    actuator_tau_s: float = 0.5
    accel_min_mps2: float = -6.0
    accel_max_mps2: float = 6.0
    speed_max_mps: float = 40.0

    def __post_init__(self) -> None:
        """Validate the constants."""
        if not self.step_s > 0:
            raise SimError(f'step_s must be > 0, got {self.step_s}')
        if self.actuator_tau_s < 0:
            raise SimError(f'actuator_tau_s must be >= 0, got {self.actuator_tau_s}')
        if not self.accel_min_mps2 < 0 < self.accel_max_mps2:
            raise SimError('need accel_min_mps2 < 0 < accel_max_mps2')


class VehicleState(NamedTuple):
    """Longitudinal state of one vehicle."""

    position_m: float
    speed_mps: float
    accel_mps2: float


class Collision(NamedTuple):
    """When and how the ego hit the lead."""

    time_s: float
    ego_speed_mps: float
    lead_speed_mps: float


def kinematic_step(state: VehicleState, accel_mps2: float, dt: float) -> VehicleState:
    """Advance one vehicle by dt with constant acceleration, stopping at zero speed."""
    v, x = state.speed_mps, state.position_m
    if v + accel_mps2 * dt < 0.0:
        # brakes to a standstill within the step: move only until v = 0
        t_stop = -v / accel_mps2 if accel_mps2 < 0 else 0.0
        return VehicleState(x + v * t_stop + 0.5 * accel_mps2 * t_stop ** 2, 0.0, accel_mps2)
    return VehicleState(x + v * dt + 0.5 * accel_mps2 * dt * dt, v + accel_mps2 * dt,
                        accel_mps2)


class CarFollowingPlant:
    """The ego and the lead on one lane; the lead's speed comes from a profile."""

    def __init__(self, params: PlantParams, *, headway_m: float, ego_speed_mps: float,
                 lead_speed_mps: float) -> None:
        """Start at t = 0 with the given gap and speeds and zero accelerations."""
        if headway_m <= 0:
            raise SimError(f'initial headway must be > 0, got {headway_m}')
        if ego_speed_mps < 0 or lead_speed_mps < 0:
            raise SimError('initial speeds must be >= 0')
        self.params = params
        self.time_s = 0.0
        self.steps = 0
        self.ego = VehicleState(0.0, ego_speed_mps, 0.0)
        self.lead = VehicleState(headway_m, lead_speed_mps, 0.0)
        self.command_mps2 = 0.0
        self.collision: Collision | None = None
        self._lag = math.exp(-params.step_s / params.actuator_tau_s) \
            if params.actuator_tau_s > 0 else 0.0

    @property
    def headway_m(self) -> float:
        """Bumper-to-bumper gap d [m]."""
        return self.lead.position_m - self.ego.position_m

    def set_command(self, accel_mps2: float) -> None:
        """Hold a new commanded acceleration (zero-order hold until the next)."""
        if not math.isfinite(accel_mps2):
            raise SimError(f'command {accel_mps2} is not finite')
        self.command_mps2 = accel_mps2

    def step(self, lead_speed_next_mps: float) -> None:
        """Advance one step; the lead reaches ``lead_speed_next_mps`` at its end."""
        if self.collision is not None:
            return
        p = self.params
        dt = p.step_s
        a_ego = self.command_mps2 + (self.ego.accel_mps2 - self.command_mps2) * self._lag
        a_ego = min(max(a_ego, p.accel_min_mps2), p.accel_max_mps2)
        if self.ego.speed_mps + a_ego * dt > p.speed_max_mps:
            a_ego = (p.speed_max_mps - self.ego.speed_mps) / dt
        a_lead = (max(lead_speed_next_mps, 0.0) - self.lead.speed_mps) / dt
        self.ego = kinematic_step(self.ego, a_ego, dt)
        self.lead = kinematic_step(self.lead, a_lead, dt)
        self.steps += 1
        self.time_s = self.steps * dt
        if self.headway_m <= 0.0:
            self.collision = Collision(self.time_s, self.ego.speed_mps, self.lead.speed_mps)
