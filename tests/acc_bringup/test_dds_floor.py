"""The DDS floor baseline's processes (``acc_bringup.benchmarks.dds_floor``): a bad role
is a named start-up error, a ping stops promptly on SIGINT while it waits for peers, and
a baseline whose echo dies is a named ``RunError``, not a hang. (Its figures are run by
``acc bench --quick`` in test_benchmarks.)"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from acc_bringup.benchmarks import dds_floor
from acc_bringup.errors import RunError

FLOOR = [sys.executable, '-m', 'acc_bringup.benchmarks.dds_floor', '--ros-args']


@pytest.mark.usefixtures('ros_domain')
def test_an_unknown_role_is_a_named_error() -> None:
    proc = subprocess.run([*FLOOR, '-p', 'role:=bogus'], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 1
    assert 'role must be one of ping, echo, listen' in proc.stderr
    assert 'RunError' in proc.stderr


@pytest.mark.usefixtures('ros_domain')
def test_a_waiting_ping_stops_on_sigint(tmp_path: Path) -> None:
    """No echo on the domain: the ping waits for it (up to DISCOVERY_TIMEOUT_S); a
    SIGINT ends that wait and the process within a second, with no result written."""
    out = tmp_path / 'ping.json'
    proc = subprocess.Popen([*FLOOR, '-p', 'role:=ping', '-p', f'out:={out}'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        time.sleep(3.0)
        assert proc.poll() is None         # still waiting for its peers
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10.0)
        assert time.monotonic() - t0 < 1.0
        assert proc.returncode == 0 and not out.exists()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.usefixtures('ros_domain')
def test_a_dead_echo_is_a_named_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """The echo is started with a role that cannot start: the baseline reports the dead
    process at once instead of waiting out the ping's discovery timeout."""
    from acc_bringup.launcher import Graph

    start = Graph.start_module

    def broken_echo(self: Graph, name: str, module: str, args: list[str]):  # type: ignore[no-untyped-def]
        if name == 'echo':
            args = [a.replace('role:=echo', 'role:=bogus') for a in args]
        return start(self, name, module, args)

    monkeypatch.setattr(Graph, 'start_module', broken_echo)
    t0 = time.monotonic()
    with pytest.raises(RunError, match='echo exited with status 1'):
        dds_floor.bench_dds_floor('single_threaded', 5)
    assert time.monotonic() - t0 < dds_floor.DISCOVERY_TIMEOUT_S
