"""Stop every node in every state: the shutdown check of ``acc stress shutdown``.

Each cycle starts one node as its own process (the way ``acc run`` does), puts it in a
state with traffic from a driver node in this process, sends SIGINT or SIGTERM, and
measures how long the process takes to exit, its status, and whether its log has a
traceback. The states:

- ``idle``: started and ready, no input;
- ``busy``: valid input at its normal rate while the signal arrives (perception
  mid-inference, the controller solving, the simulator running);
- ``bad_input``: a burst of malformed input (the burst of the issue that once left
  perception_node deaf to SIGTERM), then valid input;
- ``load``: input at 100 Hz (images) or 1 kHz (estimates, commands) during the stop.

A node passes a cycle when it exits within :data:`STOP_LIMIT_S` with status 0 and no
traceback.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acc_bringup.errors import BringupError
from acc_bringup.launcher import Graph

STATES = ('idle', 'busy', 'bad_input', 'load')
SIGNALS = ('SIGINT', 'SIGTERM')
STOP_LIMIT_S = 5.0
"""What issue #15 asks of every node: exit within 5 s of SIGINT or SIGTERM."""

NODES = {'perception_node': 'acc_perception', 'controller_node': 'acc_controller',
         'sim_node': 'acc_sim', 'recorder_node': 'acc_msgs_py'}
NODE_ARGS = {
    # 64 px images keep the cycles short; the model resizes them to its input anyway
    'perception_node': ['-p', 'warmup_image_size:=64'],
    'controller_node': [],
    # real time, never finishing on its own, no peers to wait for
    'sim_node': ['-p', 'mode:=realtime', '-p', 'exit_on_finish:=false'],
    'recorder_node': [],     # and output:=<the cycle's bag>
}
READY_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class StopResult:
    """One start/stop cycle."""

    node: str
    state: str
    signal: str
    cycle: int
    stop_s: float           # signal sent -> process gone (inf: killed after the wait)
    returncode: int | None
    traceback: bool         # a Python traceback in the node's log
    bag_complete: bool | None = None   # recorder_node: its bag was closed, not truncated

    @property
    def ok(self) -> bool:
        """Exited in time, with status 0, without a traceback (and a closed bag)."""
        return (self.stop_s <= STOP_LIMIT_S and self.returncode == 0 and not self.traceback
                and self.bag_complete is not False)


def must_refuse(case: Any) -> bool:
    """Whether a fuzzed headway estimate (``acc_msgs_py.fuzz.bad_headway``) must be
    refused: a mean or variance the contract's check refuses, or a stamp an hour off,
    at 0 or at the far end of the time range. The fuzz's odd but valid ones pass: a
    zero mean or variance, a huge variance, a stamp a few ns behind the newest."""
    from acc_msgs_py.validate import headway_problem

    if case.kind.endswith('_stamp'):
        return bool(case.kind != 'backwards_stamp')
    msg = case.messages[0]
    return headway_problem(float(msg.pose.pose.position.x),
                           float(msg.pose.covariance[0])) is not None


class _Driver:
    """The test's side of the graph: publishers for every input of the three nodes."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context

        from acc_msgs_py import contract

        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node('acc_stress_driver', context=self.ctx)
        self.pubs = {t.name: self.node.create_publisher(t.python_type(), t.name,
                                                        t.qos.to_rclpy())
                     for t in (contract.LEFT_IMAGE, contract.RIGHT_IMAGE, contract.HEADWAY,
                               contract.EGO_ODOM, contract.ACCEL_CMD, contract.SET_SPEED)}
        self._stamp = time.time_ns()
        self._stamp_lock = threading.Lock()     # the input streams' threads share it
        self.rng = np.random.default_rng(domain_id)

    def close(self) -> None:
        from rclpy.utilities import try_shutdown

        self.node.destroy_node()
        try_shutdown(context=self.ctx)

    def wait_matched(self, topics: tuple[str, ...], timeout_s: float) -> bool:
        """Wait until the node under test subscribes to each of ``topics``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(self.pubs[t].get_subscription_count() > 0 for t in topics):
                return True
            time.sleep(0.05)
        return False

    def next_stamp(self) -> int:
        """Wall-clock stamps, strictly increasing across every thread."""
        with self._stamp_lock:
            self._stamp = max(self._stamp + 1, time.time_ns())
            return self._stamp

    # -- one message of each kind, valid or bad (acc_msgs_py.fuzz) --------------------
    def image_pair(self, bad: bool = False) -> None:
        """A valid 64x64 pair stamped now, or a bad one."""
        from acc_msgs_py import contract, convert, fuzz

        img = np.full((64, 64, 3), 90, np.uint8)
        stamp = self.next_stamp()
        if bad:
            pair = fuzz.bad_image_pair(self.rng, img, stamp, newest_ns=stamp - 1).messages
        else:
            pair = (convert.rgb_to_image(img, stamp_ns=stamp, frame_id='l'),
                    convert.rgb_to_image(img, stamp_ns=stamp, frame_id='r'))
        for topic, msg in zip((contract.LEFT_IMAGE, contract.RIGHT_IMAGE), pair, strict=True):
            if msg is not None:
                self.pubs[topic.name].publish(msg)

    def estimate(self, bad: bool = False) -> bool:
        """Publish a valid headway estimate (30 m, 1 m^2) stamped now, or a bad one;
        return whether the controller must refuse it (:func:`must_refuse`)."""
        from acc_msgs_py import contract, convert, fuzz

        stamp = self.next_stamp()
        if bad:
            case = fuzz.bad_headway(self.rng, stamp)
            msg, refuse = case.messages[0], must_refuse(case)
        else:
            msg = convert.headway_to_msg(convert.HeadwayEstimate(stamp, 30.0, 1.0))
            refuse = False
        self.pubs[contract.HEADWAY.name].publish(msg)
        return refuse

    def odometry(self, bad: bool = False) -> None:
        """A valid ego odometry (20 m/s) stamped now, or a bad one."""
        from nav_msgs.msg import Odometry

        from acc_msgs_py import contract, convert, fuzz

        stamp = self.next_stamp()
        if bad:
            msg = fuzz.bad_odometry(self.rng, stamp).messages[0]
        else:
            msg = Odometry()
            convert.set_stamp(msg.header, stamp)
            msg.header.frame_id = contract.FRAME_MAP
            msg.twist.twist.linear.x = 20.0
        self.pubs[contract.EGO_ODOM.name].publish(msg)

    def command(self, bad: bool = False) -> None:
        """A valid command (0.5 m/s^2) stamped now, or a bad one. The simulator refuses
        wall-clock stamps far ahead of its own time: traffic all the same."""
        from acc_msgs_py import contract, convert, fuzz

        stamp = self.next_stamp()
        msg = (fuzz.bad_command(self.rng, stamp).messages[0] if bad else
               convert.accel_to_msg(convert.AccelCommand(stamp, 0.5)))
        self.pubs[contract.ACCEL_CMD.name].publish(msg)

    def set_speed(self, value: float) -> None:
        """Publish a set speed [m/s] (any value: the controller validates it)."""
        from std_msgs.msg import Float64

        from acc_msgs_py import contract

        self.pubs[contract.SET_SPEED.name].publish(Float64(data=value))

    def bad_set_speed(self) -> None:
        """A set speed out of any range (acc_msgs_py.fuzz)."""
        from acc_msgs_py import contract, fuzz

        self.pubs[contract.SET_SPEED.name].publish(fuzz.bad_set_speed(self.rng).messages[0])


# what each node consumes: (topics it must have matched, one valid input, rate in Hz
# for busy and load, one bad input)
def _inputs(driver: _Driver, node: str) -> tuple[tuple[str, ...], Callable[[], None],
                                                  float, float, Callable[[int], None]]:
    from acc_msgs_py import contract

    images = (contract.LEFT_IMAGE.name, contract.RIGHT_IMAGE.name)
    if node in ('perception_node', 'recorder_node'):   # the recorder: images and all
        return images, driver.image_pair, 30.0, 100.0, lambda _k: driver.image_pair(bad=True)
    if node == 'controller_node':
        def valid() -> None:
            driver.estimate()
            driver.odometry()

        def bad(k: int) -> None:
            (driver.estimate, driver.odometry, driver.estimate)[k % 3](bad=True)
            if k % 50 == 0:
                driver.bad_set_speed()
        return ((contract.HEADWAY.name, contract.EGO_ODOM.name), valid, 20.0, 1000.0, bad)
    return ((contract.ACCEL_CMD.name,), driver.command, 10.0, 1000.0,
            lambda _k: driver.command(bad=True))


@contextmanager
def _streaming(send: Callable[[], object], rate_hz: float) -> Iterator[None]:
    """Call ``send`` at ``rate_hz`` from a thread while the block runs.

    Raises:
        BringupError: at the block's end, if ``send`` raised while the block ran (the
            stream stopped there, and the check's figures would blame the node).
    """
    stop = threading.Event()
    failed: list[Exception] = []

    def loop() -> None:
        period, nxt = 1.0 / rate_hz, time.monotonic()
        while not stop.is_set():
            try:
                send()
            except Exception as exc:   # noqa: BLE001 - reported when the block ends
                if not stop.is_set():
                    failed.append(exc)
                return
            nxt += period
            stop.wait(max(0.0, nxt - time.monotonic()))

    thread = threading.Thread(target=loop, name='acc-stress-stream', daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=2.0)
    if failed:
        raise BringupError(f'the {rate_hz:g} Hz input stream stopped: '
                           f'{type(failed[0]).__name__}: {failed[0]}') from failed[0]


def _has_traceback(path: Path) -> bool:
    try:
        text = path.read_text(errors='replace')
    except OSError:
        return False
    return 'Traceback (most recent call last)' in text


def stop_cycle(graph: Graph, driver: _Driver, node: str, state: str, sig: str,
               cycle: int) -> StopResult:
    """Start ``node``, bring it to ``state``, send ``sig`` and measure its exit.

    Raises:
        BringupError: if the node does not come up, or dies before the signal.
    """
    if state not in STATES or sig not in SIGNALS or node not in NODES:
        raise BringupError(f'unknown node, state or signal: {node}, {state}, {sig}')
    topics, valid, busy_hz, load_hz, bad = _inputs(driver, node)
    name = f'{node}-{state}-{sig}-{cycle}'
    bag = graph.log_dir / f'{name}.bag'
    args = NODE_ARGS[node] + (['-p', f'output:={bag}'] if node == 'recorder_node' else [])
    proc = graph.start(name, NODES[node], node, args)
    try:
        if not driver.wait_matched(topics, READY_TIMEOUT_S):
            raise BringupError(f'{node} did not subscribe within {READY_TIMEOUT_S:.0f} s:\n'
                               f'{proc.tail()}')
        time.sleep(0.3)   # the node's own publishers match the driver's probe
        rate = {'busy': busy_hz, 'load': load_hz}.get(state)
        if state == 'bad_input':
            for k in range(300):
                bad(k)
            for _ in range(20):
                valid()
                time.sleep(0.01)
            time.sleep(0.3)
        with _streaming(valid, rate) if rate is not None else nullcontext():
            if rate is not None:
                time.sleep(1.0)
            if proc.popen.poll() is not None:
                raise BringupError(f'{node} exited before the signal '
                                   f'(status {proc.popen.returncode}):\n{proc.tail()}')
            start = time.monotonic()
            os.kill(proc.popen.pid, getattr(signal, sig))
            try:
                proc.popen.wait(timeout=STOP_LIMIT_S + 10.0)
                stop_s = time.monotonic() - start
            except subprocess.TimeoutExpired:     # recorded as a failed cycle
                stop_s = math.inf
    finally:
        graph.stop([name], timeout_s=1.0)
        graph.procs.remove(proc)
    return StopResult(node, state, sig, cycle, round(stop_s, 3), proc.popen.returncode,
                      _has_traceback(proc.log_path),
                      _bag_complete(bag) if node == 'recorder_node' else None)


def _bag_complete(path: Path) -> bool:
    """The recorder closed its bag: it opens without a truncation."""
    from acc_msgs_py.bag import BagReader
    from acc_msgs_py.errors import ContractError

    try:
        return not BagReader(path).truncated
    except (ContractError, OSError):
        return False


def full_plan(nodes: tuple[str, ...] = tuple(NODES), states: tuple[str, ...] = STATES,
              signals: tuple[str, ...] = SIGNALS, cycles: int = 1
              ) -> list[tuple[str, int, str, str]]:
    """Every (node, cycle, state, signal): what ``acc stress shutdown`` runs."""
    return [(node, cycle, state, sig) for node in nodes for cycle in range(cycles)
            for state in states for sig in signals]


def sampled_plan(nodes: tuple[str, ...] = tuple(NODES), states: tuple[str, ...] = STATES,
                 signals: tuple[str, ...] = SIGNALS) -> list[tuple[str, int, str, str]]:
    """Each node in each state once, the signal taken in turn along both: with at least
    as many states and as many nodes as signals, every node meets every signal and so
    does every state, in ``len(signals)`` times fewer cycles than :func:`full_plan` (the
    tests' share of the full check, which stays a command)."""
    return [(node, 0, state, signals[(i + j) % len(signals)])
            for i, node in enumerate(nodes) for j, state in enumerate(states)]


def check_shutdown(log_dir: Path, plan: list[tuple[str, int, str, str]] | None = None,
                   progress: Callable[[StopResult], None] | None = None) -> list[StopResult]:
    """Run one start/stop cycle per (node, cycle, state, signal) of ``plan`` (default:
    :func:`full_plan`, one cycle)."""
    graph = Graph(log_dir)
    driver = _Driver(graph.domain_id)
    results: list[StopResult] = []
    try:
        for node, cycle, state, sig in full_plan() if plan is None else plan:
            result = stop_cycle(graph, driver, node, state, sig, cycle)
            results.append(result)
            if progress is not None:
                progress(result)
    finally:
        driver.close()
        graph.stop()
    return results


def summarize(results: list[StopResult]) -> dict[str, Any]:
    """Per node: cycles, failures, and the slowest exit."""
    out: dict[str, Any] = {}
    for node in dict.fromkeys(r.node for r in results):
        mine = [r for r in results if r.node == node]
        out[node] = {'cycles': len(mine), 'failed': sum(not r.ok for r in mine),
                     'max_stop_s': max(r.stop_s for r in mine),
                     'median_stop_s': sorted(r.stop_s for r in mine)[len(mine) // 2]}
    return out


def write_results(path: Path, results: list[StopResult]) -> None:
    """Write every cycle and the summary as JSON."""
    from acc_perception.inference import cpu_description

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({'limit_s': STOP_LIMIT_S, 'cpu': cpu_description(),
                                'summary': summarize(results),
                                'cycles': [asdict(r) for r in results]}, indent=1) + '\n')


# -- load: the camera faster than perception ----------------------------------------
LOAD_MEMORY_GROWTH_MB = 50.0
"""Issue #15's bound on resident-memory growth under load."""
LOAD_DELAY_LIMIT_S = 0.5
"""Stamp-to-estimate delay that counts as a backlog (perception takes the newest pair,
so a delay near one inference is expected, and one that grows is a queue)."""
LOAD_TICK_LIMIT_S = 1.5 * 0.5
"""A controller tick later than 1.5 control periods after the previous one is missed."""


def _max_gap(times: list[float]) -> float:
    """The longest interval between two of ``times`` [s] (inf with fewer than two)."""
    return float(np.diff(times).max()) if len(times) > 1 else math.inf


class _TickWatch:
    """The controller's ``/diagnostics`` seen by a stress check: when each tick of the
    measured window came, the newest values, and why any tick did not solve (a failing
    check names it). The window holds the ticks stamped at or after :meth:`reset` (the
    controller stamps a tick's diagnostics with the tick's time, on the same host
    clock), so a tick from before it that is delivered late does not count."""

    def __init__(self) -> None:
        self._lock = threading.Lock()      # the executor's thread and the check's
        self._since_ns = 0
        self._times: list[float] = []
        self._values: dict[str, str] = {}
        self._unsolved: dict[str, int] = {}    # status -> ticks
        self._first: dict[str, str] = {}       # status -> the first such tick's detail

    def on_diagnostics(self, msg: Any) -> None:
        from acc_msgs_py import contract, convert

        stamp_ns = convert.stamp_to_ns(msg.header.stamp)
        for st in msg.status:
            if st.name != contract.DIAG_CONTROLLER:
                continue
            values = {kv.key: kv.value for kv in st.values}
            with self._lock:
                self._values = values
                if stamp_ns < self._since_ns:
                    continue
                self._times.append(time.monotonic())
                status = values.get('status', 'no status value')
                if status != 'solved':
                    self._unsolved[status] = self._unsolved.get(status, 0) + 1
                    self._first.setdefault(status, st.message)

    def reset(self) -> None:
        """Open the measured window now (the newest values are kept)."""
        with self._lock:
            self._since_ns = time.time_ns()
            self._times, self._unsolved, self._first = [], {}, {}

    @property
    def values(self) -> dict[str, str]:
        """The newest controller diagnostics' values (key -> text)."""
        with self._lock:
            return dict(self._values)

    def snapshot(self) -> tuple[list[float], dict[str, dict[str, Any]]]:
        """The window's tick arrival times [s, monotonic] and its unsolved ticks as
        ``{status: {'ticks': n, 'first': detail}}``."""
        with self._lock:
            return list(self._times), {k: {'ticks': n, 'first': self._first[k]}
                                       for k, n in sorted(self._unsolved.items())}


def _stream_problems(sent: int, what: str, seconds: float, rate_hz: float, ticks: int,
                     max_tick_interval_s: float, unsolved: dict[str, dict[str, Any]]
                     ) -> list[str]:
    """The bounds both checks share, in words (empty: all met): the input stream kept
    its rate, and the controller ticked every period and solved every tick (the
    unsolved ones as :meth:`_TickWatch.snapshot` gives them)."""
    out = []
    if sent < 0.9 * seconds * rate_hz:
        out.append(f'{sent} {what} sent in {seconds:.0f} s at {rate_hz:g} Hz')
    if not max_tick_interval_s < LOAD_TICK_LIMIT_S:
        out.append(f'a controller tick came {max_tick_interval_s:.2f} s after the last')
    if ticks < 0.9 * seconds / 0.5:
        out.append(f'{ticks} controller ticks in {seconds:.0f} s')
    if unsolved:
        total = sum(int(u['ticks']) for u in unsolved.values())
        reasons = '; '.join(f'{u["ticks"]} x {status}, the first: {u["first"]}'
                            for status, u in sorted(unsolved.items()))
        out.append(f'{total} ticks did not solve ({reasons})')
    return out


@dataclass(frozen=True)
class LoadResult:
    """What ``acc stress load`` measured."""

    seconds: float
    camera_hz: float
    image_pairs_sent: int
    estimates: int
    estimate_hz: float
    delay_median_s: float
    delay_p99_s: float
    delay_max_s: float
    rss_start_mb: dict[str, float]     # per node, after the first estimate
    rss_end_mb: dict[str, float]
    ticks: int
    max_tick_interval_s: float
    commands: int
    max_command_gap_s: float
    unsolved_ticks: dict[str, dict[str, Any]]   # status -> {'ticks': n, 'first': detail}

    @property
    def problems(self) -> list[str]:
        """Each bound of issue #15 that this run broke, in words (empty: all met)."""
        out = []
        for node, end in self.rss_end_mb.items():
            if end - self.rss_start_mb[node] > LOAD_MEMORY_GROWTH_MB:
                out.append(f'{node} grew {end - self.rss_start_mb[node]:.0f} MB')
        if not self.estimate_hz < self.camera_hz:
            out.append('perception kept up with the camera: not a load case')
        if not self.delay_max_s < LOAD_DELAY_LIMIT_S:
            out.append(f'stamp-to-estimate delay reached {self.delay_max_s:.2f} s')
        return out + _stream_problems(self.image_pairs_sent, 'pairs', self.seconds,
                                      self.camera_hz, self.ticks, self.max_tick_interval_s,
                                      self.unsolved_ticks)


def _rss_mb(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return math.nan


def check_load(log_dir: Path, seconds: float = 60.0, camera_hz: float = 100.0,
               image_size: tuple[int, int] = (240, 320)) -> LoadResult:
    """Run perception_node and controller_node with the camera at ``camera_hz`` for
    ``seconds``: images of ``image_size`` (height, width), odometry at 50 Hz, wall-clock
    stamps; perception on one thread, so slower than the camera.

    Raises:
        BringupError: if a node does not come up or dies during the run.
    """
    from rclpy.executors import SingleThreadedExecutor

    from acc_msgs_py import contract, convert

    graph = Graph(log_dir)
    driver = _Driver(graph.domain_id)
    height, width = image_size
    procs = {'perception_node': graph.start('perception_node', 'acc_perception',
                                            'perception_node',
                                            ['-p', 'threads:=1',
                                             '-p', f'warmup_image_size:={height}',
                                             '-p', f'warmup_image_width:={width}']),
             'controller_node': graph.start('controller_node', 'acc_controller',
                                            'controller_node', [])}
    delays: list[float] = []
    watch = _TickWatch()
    commands: list[float] = []

    def on_headway(msg: Any) -> None:
        delays.append((time.time_ns() - convert.stamp_to_ns(msg.header.stamp)) / 1e9)

    sub_qos = contract.HEADWAY.qos.to_rclpy()
    driver.node.create_subscription(contract.HEADWAY.python_type(), contract.HEADWAY.name,
                                    on_headway, sub_qos)
    driver.node.create_subscription(contract.ACCEL_CMD.python_type(), contract.ACCEL_CMD.name,
                                    lambda _m: commands.append(time.monotonic()),
                                    contract.ACCEL_CMD.qos.to_rclpy())
    driver.node.create_subscription(contract.DIAGNOSTICS.python_type(),
                                    contract.DIAGNOSTICS.name, watch.on_diagnostics,
                                    contract.DIAGNOSTICS.qos.to_rclpy())
    exe = SingleThreadedExecutor(context=driver.ctx)
    exe.add_node(driver.node)
    spinner = threading.Thread(target=exe.spin, name='acc-stress-spin', daemon=True)
    spinner.start()
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    sent = [0]

    def pair() -> None:
        stamp = driver.next_stamp()
        driver.pubs[contract.LEFT_IMAGE.name].publish(
            convert.rgb_to_image(frame, stamp_ns=stamp, frame_id=contract.FRAME_LEFT_CAMERA))
        driver.pubs[contract.RIGHT_IMAGE.name].publish(
            convert.rgb_to_image(frame, stamp_ns=stamp, frame_id=contract.FRAME_RIGHT_CAMERA))
        sent[0] += 1

    def alive() -> None:
        for name, proc in procs.items():
            if proc.popen.poll() is not None:
                raise BringupError(f'{name} exited with status {proc.popen.returncode}:\n'
                                   f'{proc.tail()}')

    try:
        topics = (contract.LEFT_IMAGE.name, contract.RIGHT_IMAGE.name, contract.EGO_ODOM.name)
        if not driver.wait_matched(topics, READY_TIMEOUT_S):
            alive()
            raise BringupError(f'nodes not subscribed within {READY_TIMEOUT_S:.0f} s')
        time.sleep(1.0)
        driver.set_speed(25.0)
        with _streaming(driver.odometry, 50.0), _streaming(pair, camera_hz):
            deadline = time.monotonic() + 30.0
            while not delays and time.monotonic() < deadline:
                alive()
                time.sleep(0.1)
            # the baseline: both nodes running on traffic; then the measured window
            rss_start = {n: _rss_mb(p.popen.pid) for n, p in procs.items()}
            del delays[:], commands[:]
            watch.reset()
            sent[0] = 0
            t0 = time.monotonic()
            while time.monotonic() - t0 < seconds:
                alive()
                time.sleep(0.5)
            rss_end = {n: _rss_mb(p.popen.pid) for n, p in procs.items()}
            elapsed = time.monotonic() - t0
            got_delays, got_cmds = list(delays), list(commands)
            got_ticks, unsolved = watch.snapshot()
    finally:
        exe.shutdown()
        driver.close()
        graph.stop()
    d = np.array(got_delays) if got_delays else np.array([math.inf])

    return LoadResult(
        seconds=round(elapsed, 2), camera_hz=camera_hz, image_pairs_sent=sent[0],
        estimates=len(got_delays), estimate_hz=round(len(got_delays) / elapsed, 2),
        delay_median_s=round(float(np.median(d)), 4),
        delay_p99_s=round(float(np.percentile(d, 99)), 4), delay_max_s=round(float(d.max()), 4),
        rss_start_mb={k: round(v, 1) for k, v in rss_start.items()},
        rss_end_mb={k: round(v, 1) for k, v in rss_end.items()},
        ticks=len(got_ticks), max_tick_interval_s=round(_max_gap(got_ticks), 3),
        commands=len(got_cmds), max_command_gap_s=round(_max_gap(got_cmds), 3),
        unsolved_ticks=unsolved)


@dataclass(frozen=True)
class FloodResult:
    """What ``acc stress flood`` measured: controller_node under an estimate flood."""

    seconds: float
    rate_hz: float
    sent: int
    bad_sent: int
    bad_refusable: int       # the bad ones it must refuse (must_refuse)
    rejected: int            # the controller's rejected_inputs at the end
    ticks: int
    max_tick_interval_s: float
    unsolved_ticks: dict[str, dict[str, Any]]   # status -> {'ticks': n, 'first': detail}
    rss_start_mb: float
    rss_end_mb: float

    @property
    def problems(self) -> list[str]:
        """Each bound broken, in words (empty: all met)."""
        out = _stream_problems(self.sent, 'estimates', self.seconds, self.rate_hz,
                               self.ticks, self.max_tick_interval_s, self.unsolved_ticks)
        if self.rss_end_mb - self.rss_start_mb > LOAD_MEMORY_GROWTH_MB:
            out.append(f'the controller grew {self.rss_end_mb - self.rss_start_mb:.0f} MB')
        # every refusal must be of a refusable one; fewer refusals than those can only
        # be estimates the subscription's queue dropped under the flood
        if not 0 < self.rejected <= self.bad_refusable:
            out.append(f'{self.rejected} estimates refused, of {self.bad_refusable} that '
                       f'must be ({self.bad_sent} bad ones sent)')
        return out


def check_flood(log_dir: Path, seconds: float = 10.0, rate_hz: float = 1000.0,
                bad_every: int = 10) -> FloodResult:
    """controller_node with headway estimates at ``rate_hz`` (every ``bad_every``-th a
    fuzzed bad one) and odometry at 50 Hz for ``seconds``: it must keep ticking on time,
    solve every tick, refuse no estimate but the bad ones it must refuse, and not grow.

    Raises:
        BringupError: if the node does not come up or dies.
    """
    from rclpy.executors import SingleThreadedExecutor

    from acc_msgs_py import contract

    graph = Graph(log_dir)
    driver = _Driver(graph.domain_id)
    proc = graph.start('controller_node', 'acc_controller', 'controller_node', [])
    watch = _TickWatch()
    driver.node.create_subscription(contract.DIAGNOSTICS.python_type(),
                                    contract.DIAGNOSTICS.name, watch.on_diagnostics,
                                    contract.DIAGNOSTICS.qos.to_rclpy())
    exe = SingleThreadedExecutor(context=driver.ctx)
    exe.add_node(driver.node)
    threading.Thread(target=exe.spin, name='acc-stress-spin', daemon=True).start()
    counts = [0, 0, 0]      # sent, bad, bad that must be refused

    def estimate() -> None:
        bad = counts[0] % bad_every == bad_every - 1
        refuse = driver.estimate(bad=bad)
        counts[0] += 1
        counts[1] += bad
        counts[2] += refuse

    try:
        if not driver.wait_matched((contract.HEADWAY.name, contract.EGO_ODOM.name),
                                   READY_TIMEOUT_S):
            raise BringupError(f'controller_node did not subscribe:\n{proc.tail()}')
        time.sleep(0.5)
        with _streaming(driver.odometry, 50.0):
            # the first ticks on valid input at 20 Hz up to the flood: a single estimate
            # here would be a second old when the window opens, and a tick before the
            # flood's first estimate arrived found it stale
            with _streaming(driver.estimate, 20.0):
                time.sleep(1.0)
            rss_start = _rss_mb(proc.popen.pid)
            watch.reset()
            rejected_before = int(watch.values.get('rejected_inputs', '0'))
            t0 = time.monotonic()
            with _streaming(estimate, rate_hz):
                while time.monotonic() - t0 < seconds:
                    if proc.popen.poll() is not None:
                        raise BringupError(f'controller_node exited:\n{proc.tail()}')
                    time.sleep(0.2)
            elapsed = time.monotonic() - t0
            time.sleep(0.6)         # the last tick's diagnostics
            rss_end = _rss_mb(proc.popen.pid)
    finally:
        exe.shutdown()
        driver.close()
        graph.stop()
    times, unsolved = watch.snapshot()
    return FloodResult(round(elapsed, 2), rate_hz, counts[0], counts[1], counts[2],
                       int(watch.values.get('rejected_inputs', '0')) - rejected_before,
                       len(times), round(_max_gap(times), 3), unsolved,
                       round(rss_start, 1), round(rss_end, 1))


def _split(text: str, allowed: tuple[str, ...], what: str) -> tuple[str, ...]:
    items = tuple(x.strip() for x in text.split(',') if x.strip())
    unknown = [x for x in items if x not in allowed]
    if unknown or not items:
        raise BringupError(f'{what}: choose from {", ".join(allowed)} (got {text!r})')
    return items


def stress_cli(args: Any) -> int:
    """``acc stress``: run a check, write OUT/CHECK.json, exit 1 if it failed."""
    from acc_perception.inference import cpu_description

    out = Path(args.out)
    if args.check == 'shutdown':
        if args.cycles < 1:
            raise BringupError('--cycles must be >= 1')
        plan = full_plan(_split(args.nodes, tuple(NODES), '--nodes'),
                         _split(args.states, STATES, '--states'),
                         _split(args.signals, SIGNALS, '--signals'), args.cycles)
        results = check_shutdown(
            out / 'logs' / 'shutdown', plan,
            progress=lambda r: print(f'{r.node:16s} {r.state:10s} {r.signal:8s} '
                                     f'#{r.cycle}: {r.stop_s:6.2f} s, status '
                                     f'{r.returncode}{"" if r.ok else "  FAILED"}',
                                     flush=True))
        write_results(out / 'shutdown.json', results)
        summary = summarize(results)
        for node, s in summary.items():
            print(f'{node}: {s["cycles"]} cycles, {s["failed"]} failed, slowest exit '
                  f'{s["max_stop_s"]:.2f} s (limit {STOP_LIMIT_S:g} s)')
        return 1 if any(s['failed'] for s in summary.values()) else 0
    if not args.seconds > 0 or not args.camera_hz > 0:
        raise BringupError('--seconds and --camera-hz must be > 0')
    result: LoadResult | FloodResult
    if args.check == 'flood':
        result = check_flood(out / 'logs' / 'flood', args.seconds)
    else:
        result = check_load(out / 'logs' / 'load', args.seconds, args.camera_hz)
    out.mkdir(parents=True, exist_ok=True)
    (out / f'{args.check}.json').write_text(json.dumps(
        {**asdict(result), 'problems': result.problems,
         'bounds': {'memory_growth_mb': LOAD_MEMORY_GROWTH_MB,
                    'delay_limit_s': LOAD_DELAY_LIMIT_S, 'tick_limit_s': LOAD_TICK_LIMIT_S},
         'cpu': cpu_description()}, indent=1) + '\n')
    print(json.dumps(asdict(result), indent=1))
    for problem in result.problems:
        print(f'FAILED: {problem}')
    return 1 if result.problems else 0
