"""The node parameters that put the graph in lockstep or real time, in one place.

``acc run`` and the launch file both take them from here, so the two start the same
graph. Lockstep (simulation, replay): lossless sensor subscriptions, one command per
control tick (the controller waits, up to the deadline, for the tick's estimate and
odometry), everything on the simulator's clock. Real time: the drop-in defaults of each
node (best-effort sensor subscriptions, commands streamed at 20 Hz).
"""

from __future__ import annotations

from typing import Any

DEFAULT_DEADLINE_S = 30.0
"""Lockstep wall-clock wait for an estimate or a command [s]."""


def graph_parameters(mode: str, deadline_s: float = DEFAULT_DEADLINE_S,
                     executor: str | None = None) -> dict[str, dict[str, Any]]:
    """Per-node parameter overrides for ``mode`` (lockstep | realtime), and every
    node's ``executor`` where one is named (``node_util.EXECUTORS``; None: each node's
    default).

    Raises:
        ValueError: for another mode, a deadline that is not > 0 or an unknown executor.
    """
    from acc_msgs_py.node_util import EXECUTORS

    if executor is not None and executor not in EXECUTORS:
        raise ValueError(f'executor must be one of {", ".join(EXECUTORS)}, got {executor!r}')
    if mode not in ('lockstep', 'realtime'):
        raise ValueError(f'mode must be lockstep or realtime, got {mode!r}')
    if not deadline_s > 0:
        raise ValueError(f'deadline_s must be > 0, got {deadline_s}')
    lockstep = mode == 'lockstep'
    qos = 'reliable' if lockstep else 'sensor_data'
    controller: dict[str, Any] = {'use_sim_time': True, 'odom_qos': qos,
                                  'lockstep_await_s': deadline_s if lockstep else 0.0}
    if lockstep:
        controller['command_rate_hz'] = 0.0
    nodes: dict[str, dict[str, Any]] = {
        'perception_node': {'image_qos': qos},
        'controller_node': controller,
        'sim_node': {'mode': mode, 'deadline_s': deadline_s},
        'recorder_node': {'use_sim_time': True}}
    if executor is not None:
        for params in nodes.values():
            params['executor'] = executor
    return nodes


def ros_args(params: dict[str, Any]) -> list[str]:
    """``-p name:=value`` arguments for a parameter mapping."""
    out: list[str] = []
    for name, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        out += ['-p', f'{name}:={text}']
    return out
