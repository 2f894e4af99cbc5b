"""Node start-up and shutdown: unknown parameters are named, start-up errors are one line,
SIGTERM stops a node as SIGINT does, and a stuck clean-up cannot keep it alive."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.parameter import Parameter

from acc_msgs_py.node_util import (
    EXECUTORS,
    SHUTDOWN_DEADLINE_S,
    UnknownParameterError,
    check_parameters,
    unknown_parameters,
)

EXE = Path(sys.executable).parent


def test_unknown_parameters_are_warned_about_or_refused(rclpy_context: Any) -> None:
    node = rclpy.create_node('probe', context=rclpy_context, parameter_overrides=[
        Parameter('known', value=1), Parameter('no_such_param', value=2)])
    try:
        node.declare_parameter('known', 0)
        assert unknown_parameters(node) == ['no_such_param']
        assert check_parameters(node) == ['no_such_param']
    finally:
        node.destroy_node()
    strict = rclpy.create_node('probe2', context=rclpy_context, parameter_overrides=[
        Parameter('typo_param', value=2), Parameter('strict_parameters', value=True)])
    try:
        with pytest.raises(UnknownParameterError, match='typo_param'):
            check_parameters(strict)
    finally:
        strict.destroy_node()


def _start(args: list[str], env: dict[str, str], domain: int) -> subprocess.CompletedProcess[str]:
    env = dict(env, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.run([str(EXE / 'controller_node'), '--ros-args', *args], env=env,
                          capture_output=True, text=True, timeout=120, check=False)


def test_a_start_up_error_is_one_line_and_status_1() -> None:
    """A bad parameter: exit status 1, one error line naming it, no traceback unless
    ACC_DEBUG=1; an unknown parameter with strict_parameters is refused the same way."""
    env = {k: v for k, v in os.environ.items() if k != 'ACC_DEBUG'}
    bad = _start(['-p', 'profile:=fast'], env, 221)
    assert bad.returncode == 1
    assert "controller_node: error: unknown controller profile 'fast'" in bad.stderr
    assert 'Traceback' not in bad.stderr + bad.stdout
    debug = _start(['-p', 'profile:=fast'], dict(env, ACC_DEBUG='1'), 221)
    assert debug.returncode == 1 and 'Traceback' in debug.stderr
    strict = _start(['-p', 'no_such_param:=1', '-p', 'strict_parameters:=true'], env, 221)
    assert strict.returncode == 1
    assert 'unknown parameter(s) for controller_node: no_such_param' in strict.stderr
    executor = _start(['-p', 'executor:=fastest'], env, 221)
    assert executor.returncode == 1
    assert "controller_node: error: unknown executor 'fastest'" in executor.stderr
    assert 'ExecutorChoiceError' in executor.stderr


_STUCK_NODE = '''
import sys, threading
import rclpy.node
from acc_msgs_py.node_util import run_node

class Stuck(rclpy.node.Node):
    """A node whose clean-up waits on a lock its worker never releases."""
    def __init__(self):
        super().__init__('stuck_node')
        self.lock = threading.Lock()
        self.lock.acquire()
        self.create_timer(0.1, lambda: None)
        print('ready', flush=True)
    def close(self):
        self.lock.acquire()       # the deadlock a stuck worker thread would cause

sys.exit(run_node(Stuck, 'a node that cannot clean up', ['stuck_node']))
'''


def _started(code: str, domain: int) -> subprocess.Popen[str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    proc = subprocess.Popen([sys.executable, '-c', code], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stdout.readline().strip() == 'ready'
    return proc


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_node_stuck_in_its_clean_up_still_exits(sig: signal.Signals) -> None:
    """A node whose close() never returns (a worker thread holding a lock) exits within
    the shutdown deadline after SIGINT or SIGTERM, with status 1 and the stuck thread's
    stack on stderr, instead of running on (issue #15: perception_node once ignored
    SIGTERM for 14 minutes)."""
    proc = _started(_STUCK_NODE, 222)
    try:
        time.sleep(0.3)
        start = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=SHUTDOWN_DEADLINE_S + 10.0)
        took = time.monotonic() - start
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert took < SHUTDOWN_DEADLINE_S + 1.0 and proc.returncode == 1
    assert 'Timeout' in err and 'in close' in err     # faulthandler's dump names the frame


@pytest.mark.parametrize('executor', EXECUTORS)
def test_sigterm_stops_a_node_like_sigint(executor: str) -> None:
    """SIGTERM stops a node as SIGINT does (node_util.StopRequest), in either executor
    (its timer ran): the spin loop ends, the node's close() runs, status 0, no
    traceback."""
    code = _STUCK_NODE.replace('self.lock.acquire()       #', 'print("closed", flush=True)  #')
    code = code.replace("['stuck_node']", f"['stuck_node', '--ros-args', '-p', "
                                          f"'executor:={executor}']")
    code = code.replace('lambda: None', 'lambda: print("spun", flush=True)')   # it spins
    proc = _started(code, 223)
    try:
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0 and 'closed' in out and 'Traceback' not in err
    assert 'spun' in out
