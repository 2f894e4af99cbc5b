"""The node processes tests look for (tests/helpers is on the path: pytest.ini's
pythonpath)."""

from __future__ import annotations

from pathlib import Path

NODE_NAMES = ('sim_node', 'perception_node', 'controller_node', 'recorder_node', 'replay_node')


def domain_processes(domain: int) -> list[int]:
    """The pids of this project's nodes running with ``ROS_DOMAIN_ID=domain``."""
    pids = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / 'cmdline').read_bytes().decode(errors='replace')
            env = (entry / 'environ').read_bytes().split(b'\0')
        except OSError:
            continue
        if any(n in cmd for n in NODE_NAMES) and f'ROS_DOMAIN_ID={domain}'.encode() in env:
            pids.append(int(entry.name))
    return pids
