"""The shared time line: frame stamps, control ticks and collisions."""

from __future__ import annotations

from acc_sim.scenario import scenario_from_dict
from acc_sim.simcore import SimCore

SCEN = {'name': 't', 'duration_s': 2.0, 'set_speed_mps': 20.0, 'initial_headway_m': 20.0,
        'initial_relative_speed_mps': 0.0, 'lead': {'profile': 'constant', 'speed_mps': 10.0}}


def test_frames_at_10hz_ticks_every_half_second() -> None:
    """Frames every 100 ms from the 0.5 s offset; ticks from the first frame on."""
    core = SimCore(scenario_from_dict(SCEN))
    stamps, ticks = [], []
    while not core.done:
        frame = core.frame()
        stamps.append(frame.stamp_ns)
        if frame.is_control_tick:
            ticks.append(frame.stamp_ns)
        core.advance()
    assert stamps == [500_000_000 + k * 100_000_000 for k in range(20)]
    assert ticks == [500_000_000, 1_000_000_000, 1_500_000_000, 2_000_000_000]


def test_collision_ends_the_episode() -> None:
    """A stopped lead a few metres ahead is hit and the run ends."""
    core = SimCore(scenario_from_dict({**SCEN, 'initial_headway_m': 2.0,
                                       'lead': {'profile': 'constant', 'speed_mps': 0.0},
                                       'initial_relative_speed_mps': -15.0}))
    while not core.done:
        core.frame()
        core.advance()
    assert core.collision is not None and core.collision.time_s < 0.2
