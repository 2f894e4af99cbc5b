"""Node start-up: unknown parameters are named, start-up errors are one line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.parameter import Parameter

from acc_msgs_py.node_util import UnknownParameterError, check_parameters, unknown_parameters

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
