"""acc stress: every node stops in every state; the camera faster than perception.

The shutdown test runs each node in each state once, the signals taken in turn (16
cycles, about 70 s): every node and every state meets SIGINT and SIGTERM. The full
check, three cycles of every node, state and signal (96 cycles, about seven minutes,
issue #15), is ``acc stress shutdown`` (three cycles by default), which writes
results/reliability/shutdown.json; ``ACC_STRESS_FULL=1`` makes this test run it. The
load test runs 30 s of the 60 s that ``acc stress load`` runs.
"""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from acc_bringup import stress
from acc_bringup.cli import main as acc_main
from acc_bringup.errors import BringupError

FULL = os.environ.get('ACC_STRESS_FULL', '') == '1'


def test_every_node_stops_in_every_state(ros_domain: int, tmp_path: Path) -> None:
    """perception, controller, simulator and recorder, each idle, busy, after a burst of
    bad input and under load, stopped with SIGINT or SIGTERM (each node and each state
    meets both; every combination with ACC_STRESS_FULL=1): each exits within 5 s with
    status 0 and no traceback, and the recorder's bag is closed."""
    plan = stress.full_plan(cycles=3) if FULL else stress.sampled_plan()
    results = stress.check_shutdown(tmp_path / 'logs', plan)
    assert [(r.node, r.cycle, r.state, r.signal) for r in results] == plan
    failed = [r for r in results if not r.ok]
    assert not failed, failed
    summary = stress.summarize(results)
    assert all(s['max_stop_s'] <= stress.STOP_LIMIT_S for s in summary.values())
    stress.write_results(tmp_path / 'shutdown.json', results)
    assert json.loads((tmp_path / 'shutdown.json').read_text())['summary'] == summary


def test_the_sampled_plan_meets_every_signal_in_every_node_and_state() -> None:
    """The tests' share of the shutdown check leaves no node, state or signal out, and no
    node without both signals, nor any state; the full plan is every combination."""
    plan = stress.sampled_plan()
    assert len(plan) == len(stress.NODES) * len(stress.STATES)
    for node in stress.NODES:
        assert {p[3] for p in plan if p[0] == node} == set(stress.SIGNALS)
        assert {p[2] for p in plan if p[0] == node} == set(stress.STATES)
    for state in stress.STATES:
        assert {p[3] for p in plan if p[2] == state} == set(stress.SIGNALS)
    full = stress.full_plan(cycles=3)
    assert len(set(full)) == len(full) == 3 * len(plan) * len(stress.SIGNALS)
    assert set(plan) <= set(full)


def test_a_result_fails_on_each_bound() -> None:
    """The pass rule reads every field: slow, non-zero, traceback, truncated bag."""
    good = stress.StopResult('sim_node', 'idle', 'SIGINT', 0, 0.3, 0, False)
    assert good.ok
    for change in ({'stop_s': 6.0}, {'returncode': 1}, {'returncode': None},
                   {'traceback': True}, {'bag_complete': False}):
        assert not replace(good, **change).ok
    assert replace(good, bag_complete=True).ok


def _diagnostics(stamp_ns: int, status: str | None, detail: str) -> Any:
    """A /diagnostics array holding another node's status, then a controller tick."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from acc_msgs_py import contract, convert

    other = DiagnosticStatus(name='acc/other', values=[KeyValue(key='status', value='broken')])
    values = [KeyValue(key='rejected_inputs', value=str(stamp_ns % 7))]
    if status is not None:
        values.append(KeyValue(key='status', value=status))
    mine = DiagnosticStatus(name=contract.DIAG_CONTROLLER, message=detail, values=values)
    msg = DiagnosticArray(status=[other, mine])
    convert.set_stamp(msg.header, stamp_ns)
    return msg


def test_a_tick_that_does_not_solve_is_named() -> None:
    """The stress checks' diagnostics watcher counts the window's ticks (those stamped
    from its reset on, however late they arrive), groups the unsolved ones by status
    with the first one's detail, counts a tick without a status as unsolved, and keeps
    the newest values; a flood or load result with unsolved ticks fails, naming them."""
    import time

    watch = stress._TickWatch()
    watch.on_diagnostics(_diagnostics(1, 'stale_estimate', 'old, before the window'))
    watch.reset()
    now = time.time_ns()
    assert watch.snapshot() == ([], {}) and watch.values['rejected_inputs'] == '1'
    watch.on_diagnostics(_diagnostics(now - 10**9, 'stale_estimate', 'late, from before'))
    for k, (status, detail) in enumerate([
            ('solved', 'solved'), ('stale_estimate', 'newest estimate is 1.01 s old'),
            ('solved', 'solved'), ('stale_estimate', 'newest estimate is 1.48 s old'),
            ('no_odometry', 'no recent ego speed'), (None, 'a tick without a status')]):
        watch.on_diagnostics(_diagnostics(now + 10**9 + k, status, detail))
    times, unsolved = watch.snapshot()
    assert len(times) == 6 and watch.values['rejected_inputs'] == str((now + 10**9 + 5) % 7)
    assert unsolved == {
        'no status value': {'ticks': 1, 'first': 'a tick without a status'},
        'no_odometry': {'ticks': 1, 'first': 'no recent ego speed'},
        'stale_estimate': {'ticks': 2, 'first': 'newest estimate is 1.01 s old'}}
    good = stress.FloodResult(10.0, 1000.0, 10000, 1000, 739, 730, 21, 0.52, {}, 80.0, 81.0)
    assert good.problems == []
    assert replace(good, unsolved_ticks=unsolved).problems == [
        '4 ticks did not solve (1 x no status value, the first: a tick without a status; '
        '1 x no_odometry, the first: no recent ego speed; '
        '2 x stale_estimate, the first: newest estimate is 1.01 s old)']
    load = stress.LoadResult(30.0, 100.0, 2990, 2000, 66.7, 0.02, 0.04, 0.1,
                             {'perception_node': 800.0}, {'perception_node': 801.0}, 60, 0.51,
                             600, 0.1, {})
    assert load.problems == []
    assert replace(load, unsolved_ticks=unsolved).problems[0].startswith('4 ticks did not')


def test_a_flood_result_fails_on_each_bound() -> None:
    """The flood's pass rule: enough sent, no growth, ticks on time and every one
    solved, and refusals only among the estimates that must be refused."""
    good = stress.FloodResult(10.0, 1000.0, 10000, 1000, 739, 730, 21, 0.52, {}, 80.0, 81.0)
    for change in ({'sent': 8000}, {'rss_end_mb': 140.0}, {'max_tick_interval_s': 0.8},
                   {'ticks': 17}, {'rejected': 0}, {'rejected': 740}):
        assert len(replace(good, **change).problems) == 1, change
    assert replace(good, rejected=739).problems == []


def test_a_stream_that_dies_fails_the_check() -> None:
    """An input stream whose send raises stops, and the block it ran in then fails with
    the error named (the check's figures would otherwise blame the node)."""
    import time

    calls = [0]

    def send() -> None:
        calls[0] += 1
        if calls[0] == 3:
            raise ValueError('sec out of range')

    with pytest.raises(BringupError, match='200 Hz input stream stopped: ValueError: sec'):
        with stress._streaming(send, 200.0):
            time.sleep(0.1)
    assert calls[0] == 3
    with stress._streaming(lambda: None, 200.0):
        time.sleep(0.02)


def test_the_fuzz_cases_that_must_be_refused() -> None:
    """must_refuse against the fuzz's own choices: of its bad floats, 0 and 5e-324 pass
    as a mean and 0, 5e-324, 1e6, 1e12 and 1e300 as a variance; of its stamps, only the
    one a few ns back passes; drawn many times, 73.9 % must be refused."""
    import numpy as np

    from acc_msgs_py import fuzz

    rng = np.random.default_rng(0)
    now = 10**18
    seen: dict[str, set[bool]] = {}
    refused = 0
    for _ in range(6000):
        case = fuzz.bad_headway(rng, now)
        refuse = stress.must_refuse(case)
        seen.setdefault(case.kind, set()).add(refuse)
        refused += refuse
    passing = {k for k, v in seen.items() if v == {False}}
    assert passing == {'mean=0.0', 'mean=5e-324', 'variance=0.0', 'variance=5e-324',
                       'variance=1000000.0', 'variance=1000000000000.0', 'variance=1e+300',
                       'backwards_stamp'}
    assert all(len(v) == 1 for v in seen.values())
    assert abs(refused / 6000 - (10 / 12 + 7 / 12 + 4 / 5) / 3) < 0.02


def test_load_camera_faster_than_perception(ros_domain: int, tmp_path: Path) -> None:
    """Camera at 100 Hz for 30 s (60 s with ACC_STRESS_FULL=1), 320x240 images,
    perception on one thread: perception takes fewer pairs than arrive (it skips, it
    does not queue), its resident memory grows by less than 50 MB, the stamp-to-estimate
    delay stays below 0.5 s, and the controller ticks every period without a fallback."""
    seconds = 60.0 if FULL else 30.0
    result = stress.check_load(tmp_path / 'logs', seconds=seconds, camera_hz=100.0)
    assert result.problems == [], result
    assert result.image_pairs_sent > 0.9 * seconds * 100
    assert 0 < result.estimate_hz < 100.0


def test_estimate_flood(ros_domain: int, tmp_path: Path) -> None:
    """controller_node under 1 kHz estimates for 10 s, every tenth a fuzzed bad one:
    it ticks every period without a fallback, refuses bad ones but no valid one, and
    does not grow (the flood that passed when issue #15 was filed, kept as a test; the
    old-stamped estimates in it reset the controller's histories before this test)."""
    result = stress.check_flood(tmp_path / 'logs', seconds=10.0)
    assert result.problems == [], result
    assert result.sent > 0.9 * 10 * 1000


def test_flood_window_opens_on_fresh_input(ros_domain: int, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """The flood starting 0.6 s late still finds every tick solved: the warm-up keeps
    the controller's input fresh up to the flood. (With one warm-up estimate and a 1 s
    wait, as before 2026-12-24, a late flood made a tick stale every time; a one-off CI
    failure of test_estimate_flood was most likely that.)"""
    import contextlib
    import time
    from collections.abc import Callable, Iterator

    streaming = stress._streaming

    @contextlib.contextmanager
    def late_flood(send: Callable[[], object], rate_hz: float) -> Iterator[None]:
        if rate_hz > 100.0:
            time.sleep(0.6)
        with streaming(send, rate_hz):
            yield

    monkeypatch.setattr(stress, '_streaming', late_flood)
    result = stress.check_flood(tmp_path / 'logs', seconds=3.0)
    assert result.unsolved_ticks == {}, result
    assert result.ticks >= 5 and result.max_tick_interval_s < stress.LOAD_TICK_LIMIT_S


def test_cli_rejects_unknown_names(capsys: pytest.CaptureFixture[str]) -> None:
    assert acc_main(['stress', 'shutdown', '--nodes', 'teleop_node']) == 2
    assert 'choose from' in capsys.readouterr().err
    with pytest.raises(BringupError, match='--cycles'):
        stress.stress_cli(_Args(check='shutdown', cycles=0))


class _Args:
    def __init__(self, **kw: Any) -> None:
        defaults = dict(out=Path('unused'), nodes='sim_node', states='idle', signals='SIGINT',
                        seconds=1.0, camera_hz=10.0)
        self.__dict__.update({**defaults, **kw})
