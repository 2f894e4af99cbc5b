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


def test_a_tick_that_does_not_solve_is_named() -> None:
    """The stress checks' diagnostics watcher keeps why each unsolved tick did not solve,
    and a flood result with one fails, naming the status and its detail."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from acc_msgs_py import contract

    def tick(status: str, detail: str) -> DiagnosticArray:
        other = DiagnosticStatus(name='acc/other', values=[KeyValue(key='status',
                                                                    value='broken')])
        mine = DiagnosticStatus(name=contract.DIAG_CONTROLLER, message=detail,
                                values=[KeyValue(key='status', value=status),
                                        KeyValue(key='rejected_inputs', value='3')])
        return DiagnosticArray(status=[other, mine])

    watch = stress._TickWatch()
    for status, detail in (('solved', 'solved'), ('stale_estimate', 'newest estimate is '
                           '0.90 s old'), ('solved', 'solved'),
                           ('stale_estimate', 'newest estimate is 0.90 s old')):
        watch.on_diagnostics(tick(status, detail))
    assert len(watch.times) == 4 and watch.values['rejected_inputs'] == '3'
    assert watch.unsolved == {'stale_estimate: newest estimate is 0.90 s old': 2}
    good = stress.FloodResult(10.0, 1000.0, 10000, 1000, 300, 21, 0.52, {}, 80.0, 81.0)
    assert good.problems == []
    bad = replace(good, unsolved_ticks=dict(watch.unsolved))
    assert bad.problems == ['2 ticks did not solve (2 x stale_estimate: newest estimate '
                            'is 0.90 s old)']
    watch.reset()
    assert watch.times == [] and watch.unsolved == {} and watch.values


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
