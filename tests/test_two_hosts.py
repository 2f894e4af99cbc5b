"""Two hosts: the closed loop with perception on one computer and the rest on another.

Two network namespaces joined by a veth pair stand in for two computers on a LAN: each
has its own interfaces, addresses and loopback, so DDS can reach the other side only
through the veth link, by the multicast discovery of ``ROS_AUTOMATIC_DISCOVERY_RANGE=
SUBNET``. Host A runs ``acc run --external perception_node`` (simulator, controller,
recorder); host B runs the perception node with the command ``acc run`` prints.
Needs root and iproute2 (network namespaces); skipped with the reason elsewhere.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

EXE = Path(sys.executable).parent
SUBNET = '10.231.77'


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=False)


@pytest.fixture()
def two_hosts() -> Iterator[tuple[str, str]]:
    """Namespaces A (10.231.77.1) and B (.2) joined by a veth pair, multicast routed
    over it; removed afterwards."""
    if shutil.which('ip') is None:
        pytest.skip('iproute2 (ip) is not installed')
    tag = f'{os.getpid() % 100000}'
    a, b = f'acc_a{tag}', f'acc_b{tag}'
    made = _ip('netns', 'add', a)
    if made.returncode != 0:
        pytest.skip(f'cannot create network namespaces here: {made.stderr.strip()}')
    try:
        _ip('netns', 'add', b).check_returncode()
        _ip('link', 'add', f'va{tag}', 'netns', a, 'type', 'veth', 'peer', 'name',
            f'vb{tag}', 'netns', b).check_returncode()
        for ns, dev, host in ((a, f'va{tag}', 1), (b, f'vb{tag}', 2)):
            for cmd in (['link', 'set', 'lo', 'up'],
                        ['addr', 'add', f'{SUBNET}.{host}/24', 'dev', dev],
                        ['link', 'set', dev, 'up'],
                        ['route', 'add', '224.0.0.0/4', 'dev', dev]):
                _ip('-n', ns, *cmd).check_returncode()
        yield a, b
    finally:
        _ip('netns', 'del', a)
        _ip('netns', 'del', b)


def _env(domain: int) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith('ROS_')}
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', ACC_RUN_DOMAIN_ID=str(domain),
               ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    return env


def test_perception_on_another_host(two_hosts: tuple[str, str], tmp_path: Path) -> None:
    """The short scenario in lockstep with perception across the link: the run ends
    normally, every frame's estimate crossed the link (host A has no perception), and
    the loop stayed the in-process one (no missed deadline)."""
    a, b = two_hosts
    env = _env(171)
    out = tmp_path / 'run'
    run = subprocess.Popen(['ip', 'netns', 'exec', a, str(EXE / 'acc'), 'run', '--scenario',
                            'short', '--external', 'perception_node', '--out', str(out),
                            '--json'], env=env, text=True, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, start_new_session=True)
    perception: subprocess.Popen[str] | None = None
    lines: list[str] = []
    try:
        assert run.stdout is not None
        deadline = time.monotonic() + 120.0
        command = None
        while command is None and time.monotonic() < deadline:
            line = run.stdout.readline()
            if not line:
                break
            lines.append(line)
            if 'start perception_node yourself' in line:
                command = line.split('): ', 1)[1].strip()
        assert command, ''.join(lines)
        assert command.startswith('ROS_DOMAIN_ID=171 perception_node --ros-args')
        perception = subprocess.Popen(
            ['ip', 'netns', 'exec', b, 'bash', '-c', f'exec {EXE}/{command.split(" ", 1)[1]}'],
            env=dict(env, PATH=f'{EXE}:{env.get("PATH", "")}'), text=True,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
        rest, _ = run.communicate(timeout=300)
        lines.append(rest)
    finally:
        for proc in (run, perception):
            if proc is not None and proc.poll() is None:
                os.killpg(proc.pid, 2)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, 9)
                    proc.wait()
    text = ''.join(lines)
    assert run.returncode == 0, text[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['collision'] is False and summary['controller_fallback_ticks'] == 0
    assert summary['missed_deadlines'] == {'estimates': 0, 'commands': 0}
    # lockstep: the simulator waited for each frame's estimate from host B
    assert summary['estimation']['count'] >= summary['samples'] - 1 > 10
