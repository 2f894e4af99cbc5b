"""Seeded property test: 1,000 bad inputs per profile to the supervisor, each
followed by valid input. A bad input is refused with InputError (counted) or absorbed,
never another exception, and the next ticks on valid input solve again."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acc_controller.errors import ControllerError
from acc_controller.profiles import profile_params
from acc_controller.supervisor import Supervisor, SupervisorParams, TickStatus

NS = 1_000_000_000
BAD_FLOATS = (math.nan, math.inf, -math.inf, 1e300, -1e300, 1e12, -1e12, -5.0, 0.0, 1e-300)


def _bad_input(sup: Supervisor, rng: np.random.Generator, now_ns: int) -> None:
    kind = int(rng.integers(6))
    val = float(rng.choice(BAD_FLOATS))
    stamp = now_ns + int(rng.choice([0, -3600 * NS, 3600 * NS, -now_ns, 10 ** 18]))
    try:
        if kind == 0:
            sup.add_estimate(stamp, val, 1.0, now_ns=now_ns)
        elif kind == 1:
            sup.add_estimate(stamp, 20.0, val, now_ns=now_ns)
        elif kind == 2:
            sup.set_speed(stamp, val)
        elif kind == 3:
            sup.set_set_speed(val)
        elif kind == 4:
            sup.add_estimate(stamp, val, val, now_ns=now_ns)
        else:
            sup.set_speed(now_ns, val)
    except ControllerError:
        pass   # refused with a named error: fine (anything else fails the test)


@pytest.mark.parametrize('profile', ['safe', 'paper'])
def test_bad_inputs_never_break_the_supervisor(profile: str) -> None:
    rng = np.random.default_rng(1234)
    sup = Supervisor(profile_params(profile), SupervisorParams(set_speed_mps=20.0))
    t = 10 * NS
    dt = NS // 10
    failures = []
    for case in range(1000):
        _bad_input(sup, rng, t)
        # then 2 s of valid input at 10 Hz (estimates and odometry), ticking every 0.5 s
        sup.set_set_speed(20.0)
        statuses = []
        for k in range(20):
            t += dt
            sup.add_estimate(t, 30.0, 0.5, now_ns=t)
            sup.set_speed(t, 15.0)
            sup.fuse_ready(t)
            if k % 5 == 4:
                res = sup.tick(t)
                assert math.isfinite(res.accel_mps2)
                statuses.append(res.status)
        if statuses[-1] not in (TickStatus.SOLVED, TickStatus.HISTORY_GAP):
            failures.append((case, statuses))
    assert not failures, failures[:5]


@pytest.mark.parametrize('seed', [1, 4])
def test_fuzz_at_millisecond_spacing_keeps_the_qp_solvable(seed: int) -> None:
    """The node's property test in simulated time: acc_msgs_py.fuzz's messages (odd but
    valid values included: a 0 m/s speed, a 0 m gap) 3 ms apart, each followed by
    valid input (40 m, 20 m/s) and a tick. A tick may brake hard at a_min on an alarming
    reading, but the QP never fails (it did, after a 0 -> 20 m/s odometry jump, before
    the ego acceleration was limited; seeds 1 and 4 reproduced it)."""
    from acc_msgs_py import convert, fuzz

    sup = Supervisor(profile_params('safe'))
    rng = np.random.default_rng(seed)
    now, dt = 10**12, 3_000_000
    for i in range(1000):
        now += dt
        which = i % 3
        msg = (fuzz.bad_headway(rng, now) if which == 0 else
               fuzz.bad_odometry(rng, now) if which == 1 else fuzz.bad_set_speed(rng)).messages[0]
        try:
            if which == 0:
                sup.add_estimate(convert.stamp_to_ns(msg.header.stamp),
                                 msg.pose.pose.position.x, msg.pose.covariance[0], now_ns=now)
            elif which == 1:
                sup.set_speed(convert.stamp_to_ns(msg.header.stamp), msg.twist.twist.linear.x,
                              now_ns=now)
            else:
                sup.set_set_speed(msg.data)
        except ControllerError:
            pass
        now += dt
        sup.add_estimate(now, 40.0, 1.0, now_ns=now)
        sup.set_speed(now, 20.0, now_ns=now)
        r = sup.tick(now)
        assert r.status is not TickStatus.SOLVER_FALLBACK or r.accel_mps2 == -6.0, \
            (i, r.detail, r.lead)
