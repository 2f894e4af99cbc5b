"""Start, watch and stop the ROS 2 graph as separate OS processes (``acc run``/``acc replay``).

Executables are found the way ``ros2 run`` finds them: ``<prefix>/lib/<pkg>/<exe>`` for
a package prefix from the ament index (``AMENT_PREFIX_PATH``), falling back to the
console scripts next to the running Python (the project's virtual environment).
Parameter files come from each package's ``share/<pkg>/config`` (or the source tree).
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from acc_bringup.errors import RunError


def find_executable(package: str, executable: str) -> Path:
    """Locate a node executable like ``ros2 run`` does.

    Raises:
        RunError: if neither the ament index nor this environment has it.
    """
    if os.environ.get('AMENT_PREFIX_PATH'):
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix

        try:
            candidate = Path(get_package_prefix(package)) / 'lib' / package / executable
            if candidate.is_file() and os.access(candidate, os.X_OK):
                return candidate
        except PackageNotFoundError:
            pass
    local = Path(sys.executable).parent / executable
    if local.is_file():
        return local
    found = shutil.which(executable)
    if found:
        return Path(found)
    raise RunError(f'executable {executable!r} of package {package!r} not found '
                   '(run `make setup`, or source a colcon install)')


FIFO_PRIORITY_MAX = 99
"""Linux's highest SCHED_FIFO priority (``sched_get_priority_max``)."""


def fifo_prefix(priority: int) -> tuple[str, ...]:
    """The command prefix that starts a process under Linux's SCHED_FIFO real-time policy
    at ``priority`` (util-linux ``chrt``, which execs the command: the pid is the
    node's, and every thread it starts inherits the policy); () for 0, the normal
    scheduler."""
    return () if priority == 0 else ('chrt', '--fifo', str(priority))


def check_fifo(priority: int) -> None:
    """Refuse a SCHED_FIFO priority this machine will not grant, before anything starts.

    Raises:
        RunError: for a priority outside 0-99, without ``chrt``, or where this user may
            not use the policy (it needs root, CAP_SYS_NICE or an ``rtprio`` limit).
    """
    if not 0 <= priority <= FIFO_PRIORITY_MAX:
        raise RunError(f'real-time priority must be 0 (off) to {FIFO_PRIORITY_MAX}, got '
                       f'{priority}')
    if priority == 0:
        return
    if shutil.which('chrt') is None:
        raise RunError('real-time priority: chrt (util-linux) not found on PATH')
    probe = subprocess.run([*fifo_prefix(priority), 'true'], capture_output=True, text=True,
                           check=False)
    if probe.returncode != 0:
        raise RunError(f'real-time priority {priority} refused here ({probe.stderr.strip()}):'
                       ' SCHED_FIFO needs root, CAP_SYS_NICE or an rtprio limit of at least '
                       'that priority (ulimit -r; limits.conf "rtprio")')


def config_file(package: str, name: str) -> Path | None:
    """The package's ``config/<name>`` from its share directory or source tree."""
    if os.environ.get('AMENT_PREFIX_PATH'):
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            path = Path(get_package_share_directory(package)) / 'config' / name
            if path.exists():
                return path
        except PackageNotFoundError:
            pass
    import importlib

    module = importlib.import_module(package)
    path = Path(module.__file__ or '').resolve().parent.parent / 'config' / name
    return path if path.exists() else None


def pick_domain_id() -> int:
    """A ROS domain for this run, away from the default 0 (override with ROS_DOMAIN_ID)."""
    env = os.environ.get('ACC_RUN_DOMAIN_ID')
    return int(env) if env else random.Random(os.getpid() ^ time.time_ns()).randint(120, 230)


@dataclass
class Proc:
    """One started node."""

    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path
    log: IO[bytes]
    cmd: tuple[str, ...] = ()

    def tail(self, lines: int = 15) -> str:
        """Last lines of the node's log."""
        self.log.flush()
        try:
            text = self.log_path.read_text(errors='replace')
        except OSError:
            return ''
        return '\n'.join(text.splitlines()[-lines:])


@dataclass
class Graph:
    """A set of node processes on one isolated ROS domain."""

    log_dir: Path
    domain_id: int = field(default_factory=pick_domain_id)
    procs: list[Proc] = field(default_factory=list)

    def env(self) -> dict[str, str]:
        """Environment of every child: the run's domain, localhost discovery."""
        env = dict(os.environ)
        env['ROS_DOMAIN_ID'] = str(self.domain_id)
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        env['PYTHONUNBUFFERED'] = '1'
        env['RCUTILS_LOGGING_BUFFERED_STREAM'] = '0'   # node logs reach the files at once
        env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
        return env

    def start(self, name: str, package: str, executable: str, ros_args: list[str], *,
              fifo_priority: int = 0) -> Proc:
        """Start ``executable`` with ``--ros-args ...`` (under SCHED_FIFO at
        ``fifo_priority``, :func:`fifo_prefix`; check it first with :func:`check_fifo`);
        output goes to ``<log_dir>/<name>.log``."""
        cmd = [*fifo_prefix(fifo_priority), str(find_executable(package, executable)),
               '--ros-args', *ros_args]
        return self._spawn_logged(name, tuple(cmd))

    def start_module(self, name: str, module: str, args: list[str]) -> Proc:
        """Start ``python -m module args`` (this interpreter) in the graph's environment
        (a benchmark's bare processes); output goes to ``<log_dir>/<name>.log``."""
        return self._spawn_logged(name, (sys.executable, '-m', module, *args))

    def _spawn_logged(self, name: str, cmd: tuple[str, ...]) -> Proc:
        """Start ``cmd`` with its output in a new ``<log_dir>/<name>.log``."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        path = self.log_dir / f'{name}.log'
        return self._spawn(name, cmd, path.open('wb'), path)

    def _spawn(self, name: str, cmd: tuple[str, ...], log: IO[bytes], path: Path) -> Proc:
        log.write((' '.join(cmd) + '\n').encode())
        log.flush()
        popen = subprocess.Popen(list(cmd), stdout=log, stderr=subprocess.STDOUT,
                                 env=self.env(), start_new_session=True)
        proc = Proc(name, popen, path, log, cmd)
        self.procs.append(proc)
        return proc

    def restart(self, name: str) -> Proc:
        """Start the process ``name`` again with its arguments (its log goes on in the
        same file); the old one must have exited.

        Raises:
            RunError: if there is no such process or it is still running.
        """
        old = next((p for p in reversed(self.procs) if p.name == name), None)
        if old is None or old.popen.poll() is None:
            raise RunError(f'cannot restart {name}: not started, or still running')
        old.log.flush()
        return self._spawn(name, old.cmd, old.log_path.open('ab'), old.log_path)

    def dead(self, exclude: tuple[str, ...] = ()) -> Proc | None:
        """A process (not named in ``exclude``) that exited, if any."""
        for proc in self.procs:
            if proc.name not in exclude and proc.popen.poll() is not None:
                return proc
        return None

    def stop(self, names: list[str] | None = None, timeout_s: float = 10.0) -> None:
        """SIGINT the named processes (all by default), then SIGTERM, then SIGKILL."""
        targets = [p for p in self.procs if names is None or p.name in names]
        for p in targets:     # a stopped (SIGSTOP) process must run to handle SIGINT
            if p.popen.poll() is None:
                try:
                    os.killpg(p.popen.pid, signal.SIGCONT)
                except ProcessLookupError:
                    pass
        for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 5.0),
                          (signal.SIGKILL, 5.0)):
            alive = [p for p in targets if p.popen.poll() is None]
            if not alive:
                break
            for p in alive:
                try:
                    os.killpg(p.popen.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(p.popen.poll() is None for p in alive):
                time.sleep(0.05)
        for p in targets:
            p.popen.wait(timeout=5.0) if p.popen.poll() is None else None
            p.log.close()

    def wait_for_nodes(self, names: list[str], timeout_s: float,
                       watch: tuple[str, ...] = ()) -> None:
        """Block until ``names`` appear in the ROS graph (checked by a probe node).

        Raises:
            RunError: on a timeout or if a watched process dies meanwhile.
        """
        import rclpy
        from rclpy.context import Context
        from rclpy.utilities import try_shutdown

        ctx = Context()
        rclpy.init(context=ctx, domain_id=self.domain_id)
        node = None
        try:
            node = rclpy.create_node('acc_run_probe', context=ctx)
            deadline = time.monotonic() + timeout_s
            while True:
                missing = set(names) - set(node.get_node_names())
                if not missing:
                    return
                dead = self.dead()
                if dead is not None and (not watch or dead.name in watch):
                    raise RunError(f'{dead.name} exited with status {dead.popen.returncode} '
                                   f'during start-up:\n{dead.tail()}')
                if time.monotonic() > deadline:
                    raise RunError(f'nodes not up after {timeout_s:.0f} s: '
                                   f'{", ".join(sorted(missing))}')
                time.sleep(0.1)
        finally:
            if node is not None:
                node.destroy_node()
            try_shutdown(context=ctx)
