"""The lockstep and real-time node parameters, shared by acc run and the launch file."""

from __future__ import annotations

import pytest

from acc_bringup.modes import graph_parameters, ros_args


def test_lockstep_and_realtime_parameters() -> None:
    """Lockstep: reliable sensor subscriptions, commands only per tick, the deadline as
    the controller's wait; real time: the drop-in defaults."""
    lock = graph_parameters('lockstep', 12.0)
    assert lock['perception_node'] == {'image_qos': 'reliable'}
    assert lock['controller_node'] == {'use_sim_time': True, 'odom_qos': 'reliable',
                                       'lockstep_await_s': 12.0, 'command_rate_hz': 0.0}
    assert lock['sim_node'] == {'mode': 'lockstep', 'deadline_s': 12.0}
    real = graph_parameters('realtime')
    assert real['perception_node'] == {'image_qos': 'sensor_data'}
    assert real['controller_node']['lockstep_await_s'] == 0.0
    assert 'command_rate_hz' not in real['controller_node']
    assert ros_args({'use_sim_time': True, 'deadline_s': 3.0}) == [
        '-p', 'use_sim_time:=true', '-p', 'deadline_s:=3.0']
    with pytest.raises(ValueError, match='mode'):
        graph_parameters('fast')
    with pytest.raises(ValueError, match='deadline_s'):
        graph_parameters('lockstep', 0.0)


def test_executor_reaches_every_node() -> None:
    """``acc run --executor``: every node gets the parameter; none by default; an unknown
    executor is a named error before anything starts."""
    events = graph_parameters('lockstep', executor='events')
    assert {p.get('executor') for p in events.values()} == {'events'}
    assert all('executor' not in p for p in graph_parameters('realtime').values())
    with pytest.raises(ValueError, match='executor'):
        graph_parameters('lockstep', executor='fastest')
