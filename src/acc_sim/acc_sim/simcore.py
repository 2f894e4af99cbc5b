"""The simulation time line shared by ``sim_node`` and the in-process engine.

The plant steps at 100 Hz; a camera frame is rendered every ``1 / camera_rate_hz`` s
(10 Hz by default) from a seeded generator, so the same scenario gives the same frames
in every mode. The controller ticks every 0.5 s from the scenario's first frame on: the
ACC is already running when a scenario starts. A ROS timer created at time 0 first fires
one period later, so simulated time (``/clock`` and every stamp) starts at
``time_offset_s`` = one control period; scenario time t maps to stamp t + offset.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from acc_msgs_py import contract
from acc_sim.camera import StereoRig, rig_by_name
from acc_sim.errors import SimError
from acc_sim.plant import CarFollowingPlant, Collision, PlantParams, VehicleState
from acc_sim.render import SceneState, StereoRenderer
from acc_sim.scenario import Scenario

NS = 1_000_000_000


@dataclass(frozen=True)
class SimParams:
    """Rates and models of a run."""

    camera_rate_hz: float = 10.0
    control_period_s: float = contract.CONTROL_PERIOD_S
    time_offset_s: float = 0.5        # stamp of scenario time 0 (= one control period)
    plant: PlantParams = PlantParams()
    rig: StereoRig | None = None      # None: the scenario's camera.rig

    def __post_init__(self) -> None:
        """Check that frames and ticks fall on plant steps."""
        steps_per_frame = 1.0 / (self.camera_rate_hz * self.plant.step_s)
        if abs(steps_per_frame - round(steps_per_frame)) > 1e-9 or steps_per_frame < 1:
            raise SimError('camera period must be a whole number of plant steps')
        frames_per_tick = self.control_period_s * self.camera_rate_hz
        if abs(frames_per_tick - round(frames_per_tick)) > 1e-9 or frames_per_tick < 1:
            raise SimError('control period must be a whole number of camera periods')

    @property
    def steps_per_frame(self) -> int:
        """Plant steps between two camera frames."""
        return int(round(1.0 / (self.camera_rate_hz * self.plant.step_s)))

    @property
    def frames_per_tick(self) -> int:
        """Camera frames between two control ticks."""
        return int(round(self.control_period_s * self.camera_rate_hz))


class Frame(NamedTuple):
    """One camera frame and the ground truth at its stamp."""

    index: int   # type: ignore[assignment]  # the frame number; shadows tuple.index
    stamp_ns: int
    left: np.ndarray
    right: np.ndarray
    headway_m: float
    ego: VehicleState
    lead: VehicleState
    is_control_tick: bool


class SimCore:
    """Plant + renderer stepping frame by frame."""

    def __init__(self, scenario: Scenario, params: SimParams | None = None, *,
                 render: bool = True) -> None:
        """Place the vehicles as the scenario says and seed the frame noise
        (``render=False`` skips the images, for baselines that do not look at them)."""
        self.scenario = scenario
        self.params = params or SimParams()
        self.plant = CarFollowingPlant(self.params.plant, headway_m=scenario.initial_headway_m,
                                       ego_speed_mps=scenario.initial_ego_speed_mps,
                                       lead_speed_mps=scenario.initial_lead_speed_mps)
        self.rig = self.params.rig or rig_by_name(scenario.rig)
        self.renderer = StereoRenderer(self.rig, vehicle=scenario.vehicle,
                                       weather=scenario.weather)
        self.rng = np.random.default_rng(scenario.seed)
        self.frame_index = 0
        self.render = render

    @property
    def stamp_ns(self) -> int:
        """Simulated time of the current frame [ns] (exact, integer)."""
        return (self.plant.steps * int(round(self.params.plant.step_s * NS))
                + int(round(self.params.time_offset_s * NS)))

    def stamp_ns_at(self, scenario_time_s: float) -> int:
        """The stamp of scenario time ``scenario_time_s`` [ns]."""
        return int(round((scenario_time_s + self.params.time_offset_s) * NS))

    @property
    def collision(self) -> Collision | None:
        """The collision, if one happened."""
        return self.plant.collision

    @property
    def done(self) -> bool:
        """True once the scenario's duration has passed or the vehicles collided."""
        return (self.plant.collision is not None
                or self.plant.time_s >= self.scenario.duration_s - 1e-9)

    def frame(self) -> Frame:
        """Render the current state (consumes the frame-noise generator once)."""
        d = self.plant.headway_m
        state = SceneState(headway_m=d, ego_position_m=self.plant.ego.position_m)
        if self.render:
            left, right = self.renderer.render(state, self.rng)
        else:
            left = right = np.zeros((0, 0, 3), np.uint8)
        tick = self.frame_index % self.params.frames_per_tick == 0
        return Frame(self.frame_index, self.stamp_ns, left, right, d, self.plant.ego,
                     self.plant.lead, tick)

    def set_command(self, accel_mps2: float) -> None:
        """Apply a new commanded acceleration (held until the next)."""
        self.plant.set_command(accel_mps2)

    def advance(self) -> None:
        """Step the plant to the next camera frame (stops early on a collision)."""
        dt = self.params.plant.step_s
        for _ in range(self.params.steps_per_frame):
            if self.plant.collision is not None:
                break
            self.plant.step(self.scenario.profile.speed_at(self.plant.time_s + dt))
        self.frame_index += 1
