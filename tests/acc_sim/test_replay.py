"""A bag as frames (acc_sim.replay.BagFrames), and through the loop's schedule."""

from __future__ import annotations

from rclpy.serialization import serialize_message

from acc_msgs_py import contract, convert
from acc_sim.loop import run_loop
from acc_sim.replay import BagFrames, ReplayFrame

L, R, ODOM = contract.LEFT_IMAGE.name, contract.RIGHT_IMAGE.name, contract.EGO_ODOM.name


def _image(stamp_ns: int) -> bytes:
    import numpy as np
    msg = convert.rgb_to_image(np.zeros((2, 2, 3), np.uint8), stamp_ns=stamp_ns, frame_id='c')
    return bytes(serialize_message(msg))


def _bag() -> list[tuple[str, int, bytes]]:
    # odometry, a pair, a pair with the right image first, and a left image left over
    return [(ODOM, 1, b'odom'), (L, 2, _image(100)), (R, 3, _image(100)),
            (R, 4, _image(200)), (ODOM, 5, b'odom2'), (L, 6, _image(200)),
            (L, 7, _image(300))]


def test_frames_end_at_each_complete_pair() -> None:
    src = BagFrames(_bag())
    frames: list[ReplayFrame] = []
    while not src.done:
        frames.append(src.frame())
        src.advance()
    assert [(f.index, f.stamp_ns, f.complete, len(f.messages)) for f in frames] == [
        (0, 100, True, 3), (1, 200, True, 3), (2, 7, False, 1)]
    assert [t for t, _s, _d in frames[1].messages] == [R, ODOM, L]
    assert not any(f.is_control_tick for f in frames) and src.collision is None
    assert BagFrames([]).done


class Hooks:
    def __init__(self, source: BagFrames) -> None:
        self.source, self.calls = source, []  # type: list[Any]

    def frame(self, frame: ReplayFrame) -> None:
        self.calls.append(('frame', frame.index))

    def clock(self, stamp_ns: int) -> None:
        self.calls.append(('clock', stamp_ns))

    def estimate(self, frame: ReplayFrame) -> bool:
        self.calls.append(('estimate', frame.index))
        return True   # the node counts a miss only for a complete pair

    def command(self, frame: ReplayFrame) -> float | None:
        raise AssertionError('a replay has no control ticks')

    def latest_command(self, frame: ReplayFrame) -> float | None:
        return None

    def status(self, frame: ReplayFrame) -> None:
        pass

    def finished(self, outcome: str) -> None:
        self.calls.append(('finished', outcome))


def test_a_bag_runs_through_the_lockstep_schedule() -> None:
    """Frame, estimate, clock per pair; no control tick; finished at the end."""
    src = BagFrames(_bag())
    hooks = Hooks(src)
    assert run_loop(src, hooks, strict=True) == 'finished'
    assert hooks.calls == [('frame', 0), ('estimate', 0), ('clock', 100), ('frame', 1),
                           ('estimate', 1), ('clock', 200), ('frame', 2), ('estimate', 2),
                           ('clock', 7), ('finished', 'finished')]
