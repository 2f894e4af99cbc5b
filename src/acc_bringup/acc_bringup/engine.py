"""The in-process closed loop: plant, renderer, ensemble and MPC without DDS.

It runs the same core objects with the same timing as the three nodes in lockstep
(100 Hz plant, a frame every camera period, an estimate per frame, a control tick every
0.5 s using the supervisor's estimate selection) and writes the same messages into a
bag of the same layout, so ``acc report`` treats both alike and a test can require the
same acceleration commands from both.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from acc_bringup.errors import RunError
from acc_controller.diagnostics import command_messages, lead_message, tick_diagnostics
from acc_controller.lead_filter import LeadFilterParams
from acc_controller.params import MpcParams
from acc_controller.profiles import profile_params
from acc_controller.supervisor import Supervisor, SupervisorParams
from acc_msgs_py import contract
from acc_msgs_py.bag import BagWriter
from acc_msgs_py.validate import HEADWAY_MAX_M
from acc_perception.diagnostics import PairStats, estimate_messages
from acc_perception.inference import HeadwayEstimator, ModelRange, PairEstimate
from acc_sim import messages
from acc_sim.loop import run_loop
from acc_sim.scenario import Scenario
from acc_sim.simcore import Frame, SimCore, SimParams


@dataclass
class EngineResult:
    """What an in-process run produced."""

    bag: Path
    commands: list[tuple[int, float]]
    collision_time_s: float | None
    wall_s: float
    sim_s: float


class EnsemblePerception:
    """The deep ensemble on the rendered pair (``variance_scale = 0`` gives the
    certainty-equivalent baseline that trusts the mean and ignores the variance)."""

    def __init__(self, estimator: HeadwayEstimator, variance_scale: float = 1.0) -> None:
        """Wrap a loaded estimator."""
        self.estimator = estimator
        self.names = estimator.names
        self.range = estimator.range
        self.path = str(estimator.path)
        self.variance_scale = variance_scale
        self.needs_images = True

    def __call__(self, frame: Frame) -> PairEstimate:
        """Estimate the headway of a frame."""
        est = self.estimator.estimate(frame.left, frame.right)
        if self.variance_scale == 1.0:
            return est
        k = self.variance_scale
        return est._replace(var_m2=est.var_m2 * k, aleatoric_m2=est.aleatoric_m2 * k,
                            epistemic_m2=est.epistemic_m2 * k,
                            member_vars_m2=tuple(v * k for v in est.member_vars_m2))


class OraclePerception:
    """Perfect perception: the true headway with zero variance (an upper-bound baseline)."""

    names = ('ground_truth',)
    needs_images = False
    # the truth has no range: a lead is in range at any distance a consumer accepts
    range: ModelRange | None = ModelRange(0.0, HEADWAY_MAX_M, 3.0 * HEADWAY_MAX_M, False)
    path = 'ground truth, no inference'

    def __call__(self, frame: Frame) -> PairEstimate:
        """Return the truth."""
        return PairEstimate(frame.headway_m, 0.0, 0.0, 0.0, (frame.headway_m,), (0.0,), 0.0)


Perception = EnsemblePerception | OraclePerception


def _given(value: float | None, default: float) -> float:
    return default if value is None else value


class _EngineHooks:
    """:class:`~acc_sim.loop.LoopHooks` in one process: perception and the supervisor
    are called directly, and every message goes into the bag (never a missed deadline)."""

    def __init__(self, bag: BagWriter, core: SimCore, perception: Perception,
                 supervisor: Supervisor, commands: list[tuple[int, float]], images: bool,
                 progress: Callable[[float, float], None] | None, wall0: float,
                 outage_s: tuple[float, float] | None = None) -> None:
        self.bag, self.core, self.perception, self.supervisor = bag, core, perception, supervisor
        self.outage_s = outage_s
        self.commands, self.images, self.progress, self.wall0 = commands, images, progress, wall0
        self.stats = PairStats(perception.range, perception.path)
        self.fallbacks = self.ticks = 0

    def frame(self, frame: Frame) -> None:
        for topic, msg in messages.frame_messages(frame, self.core.rig,
                                                  images=self.images):
            self.bag.write_message(topic.name, frame.stamp_ns, msg)

    def clock(self, stamp_ns: int) -> None:
        self.bag.write_message(contract.CLOCK.name, stamp_ns, messages.clock(stamp_ns))

    def estimate(self, frame: Frame) -> bool:
        s, sup = frame.stamp_ns, self.supervisor
        t = (s - self.core.stamp_ns_at(0.0)) / 1e9
        if self.outage_s is None or not self.outage_s[0] <= t < self.outage_s[1]:
            est = self.perception(frame)
            self.stats.add(est)
            headway, members = estimate_messages(s, est, self.perception.names)
            self.bag.write_message(contract.HEADWAY.name, s, headway)
            self.bag.write_message(contract.HEADWAY_MEMBERS.name, s, members)
            self.bag.write_message(contract.DIAGNOSTICS.name, s, self.stats.diagnostics(
                s, est, skipped=0, unpaired=0, rejected=0))
            sup.add_estimate(s, est.mean_m, est.var_m2)
        sup.set_speed(s, frame.ego.speed_mps)
        for report in sup.fuse_ready():
            self.bag.write_message(contract.LEAD_STATE.name, report.state.stamp_ns,
                                   lead_message(report))
        return True

    def command(self, frame: Frame) -> float | None:
        s, sup = frame.stamp_ns, self.supervisor
        result = sup.tick(s)
        self.ticks += 1
        self.fallbacks += result.status.fallback
        self.commands.append((s, result.accel_mps2))
        accel_msg, speed_msg = command_messages(s, result.accel_mps2, sup.target_speed(result))
        self.bag.write_message(contract.ACCEL_CMD.name, s, accel_msg)
        self.bag.write_message(contract.SPEED_CMD.name, s, speed_msg)
        self.bag.write_message(contract.DIAGNOSTICS.name, s, tick_diagnostics(
            result, set_speed_mps=sup.set_speed_mps, fallbacks=self.fallbacks,
            rejected=sup.rejected_inputs, ticks=self.ticks, supervisor=sup))
        return float(result.accel_mps2)

    def latest_command(self, frame: Frame) -> float | None:
        raise AssertionError('the in-process loop is lockstep only')

    def status(self, frame: Frame) -> None:
        s = frame.stamp_ns
        self.bag.write_message(contract.DIAGNOSTICS.name, s, messages.sim_diagnostics(
            self.core, s, 'running', missed_estimates=0, missed_commands=0, rejected=0))
        if self.progress:
            self.progress(s / 1e9, time.perf_counter() - self.wall0)

    def finished(self, outcome: str) -> None:
        s = self.core.stamp_ns
        self.bag.write_message(contract.DIAGNOSTICS.name, s, messages.sim_diagnostics(
            self.core, s, outcome, missed_estimates=0, missed_commands=0, rejected=0,
            level=0 if outcome == 'finished' else 1))


def run_in_process(scenario: Scenario, bag_path: Path | str, *,
                   estimator: HeadwayEstimator | None = None,
                   perception: Perception | None = None, mpc_params: MpcParams | None = None,
                   sup_params: SupervisorParams | None = None,
                   filter_params: LeadFilterParams | None = None,
                   sim_params: SimParams | None = None,
                   progress: Callable[[float, float], None] | None = None,
                   record_images: bool = True,
                   outage_s: tuple[float, float] | None = None) -> EngineResult:
    """Run ``scenario`` closed loop in this process and record it to ``bag_path``.

    The controller is the scenario's profile (``controller.profile``) unless
    ``mpc_params`` is given, and reads the estimates against the perception's range
    (``lead_range_max_m``, ``no_lead_min_m`` from the checkpoint; the oracle has none);
    the scenario's spacing keys (``controller.stop_distance_m``,
    ``controller.time_headway_s``) apply to either. ``outage_s`` = (start, end) in
    scenario time silences perception for frames in [start, end): no estimate is
    published, as when perception dies, while odometry goes on."""
    if perception is None:
        if estimator is None:
            raise ValueError('give an estimator or a perception')
        perception = EnsemblePerception(estimator)
    sup_params = sup_params or SupervisorParams(set_speed_mps=scenario.set_speed_mps)
    if perception.range is not None:
        # the controller reads estimates against the range of the perception it gets
        sup_params = replace(sup_params, lead_range_max_m=perception.range.range_m,
                             no_lead_min_m=perception.range.no_lead_m)
    core = SimCore(scenario, sim_params, render=perception.needs_images)
    if abs(sup_params.control_period_s - core.params.control_period_s) > 1e-9:
        raise RunError(f'the controller ticks every {sup_params.control_period_s:g} s but the '
                       f'simulator every {core.params.control_period_s:g} s')
    base = mpc_params or profile_params(scenario.controller_profile)
    mpc = replace(base, stop_distance_m=_given(scenario.stop_distance_m, base.stop_distance_m),
                  time_headway_s=_given(scenario.time_headway_s, base.time_headway_s))
    supervisor = Supervisor(mpc, sup_params, filter_params)
    supervisor.set_set_speed(scenario.set_speed_mps)
    commands: list[tuple[int, float]] = []
    wall0 = time.perf_counter()
    with BagWriter(bag_path) as bag:
        bag.write_message(contract.SET_SPEED.name, 0, messages.set_speed(scenario.set_speed_mps))
        hooks = _EngineHooks(bag, core, perception, supervisor, commands,
                             record_images and perception.needs_images, progress, wall0,
                             outage_s)
        run_loop(core, hooks, lockstep=True, strict=True)
    return EngineResult(Path(bag_path), commands,
                        core.collision.time_s if core.collision else None,
                        time.perf_counter() - wall0, core.stamp_ns / 1e9)
