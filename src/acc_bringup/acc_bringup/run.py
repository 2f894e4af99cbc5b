"""``acc run``: the closed loop as separate processes over DDS (or in process), recorded.

Over DDS it starts ``recorder_node``, ``perception_node``, ``controller_node`` and
``sim_node`` (the executables ``ros2 run`` would start) on an isolated domain with the
packages' ``config/*.yaml``, waits until every node is in the graph, runs the scenario,
and stops everything when the simulator finishes, on a collision (the simulator ends the
episode), on Ctrl-C, or when any node dies (reported with its exit status and log tail).
It writes ``DIR/scenario.yaml`` (the scenario as run, which the simulator node loads),
``DIR/bag`` (rosbag2, MCAP), ``DIR/summary.json``, ``DIR/run.png`` and ``DIR/logs/``.
"""

from __future__ import annotations

import json
import signal
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import yaml

from acc_bringup.errors import RunError
from acc_bringup.faults import FaultInjector, parse_fault
from acc_bringup.launcher import FIFO_PRIORITY_MAX, Graph, check_fifo, config_file, fifo_prefix
from acc_bringup.modes import graph_parameters, ros_args
from acc_bringup.report import human_summary, report
from acc_bringup.summary import RunSummary
from acc_sim.camera import rig_by_name
from acc_sim.scenario import Scenario, load_scenario


def resolve_checkpoint(name_or_path: str) -> Path:
    """acc_perception's checkpoint-name resolution, imported only when a run names a
    checkpoint (it brings torch along)."""
    from acc_perception.checkpoint import resolve_checkpoint as resolve

    return resolve(name_or_path)


def controller_range_args(checkpoint: str | None) -> list[str]:
    """The controller parameters that make it read estimates against the checkpoint's
    range (``lead_range_max_m``, ``no_lead_min_m``), as ``-p`` arguments; none when the
    manifest does not give its range.

    Raises:
        RunError: for a checkpoint that cannot be read.
    """
    from acc_perception.checkpoint import read_manifest
    from acc_perception.errors import CheckpointError
    from acc_perception.inference import model_range

    try:
        rng = model_range(read_manifest(resolve_checkpoint(checkpoint or '')))
    except CheckpointError as exc:
        raise RunError(str(exc)) from exc
    if rng is None:
        return []
    return ['-p', f'lead_range_max_m:={rng.range_m}', '-p', f'no_lead_min_m:={rng.no_lead_m}']

NODES = ('recorder_node', 'perception_node', 'controller_node')
EXTERNAL_NODES = ('perception_node', 'controller_node')
"""The nodes ``acc run --external`` lets the user start elsewhere (another host)."""
EXTERNAL_STARTUP_TIMEOUT_S = 600.0
"""How long ``acc run`` waits for external nodes to join [s]."""


REALTIME_LADDER = {'recorder_node': 0, 'sim_node': 0, 'perception_node': 1,
                   'controller_node': 2}
"""Each node's SCHED_FIFO priority above ``acc run --realtime-priority N``: rising
along the frame's path, so that a node woken by its input preempts the one that
published it instead of waiting for it to block (the recorder, with no deadline, at the
simulator's)."""


def realtime_priorities(base: int) -> dict[str, int]:
    """The node -> SCHED_FIFO priority map of ``--realtime-priority base`` (all 0 for 0,
    the normal scheduler).

    Raises:
        RunError: unless 0 <= base <= 99 minus the ladder's top step.
    """
    top = FIFO_PRIORITY_MAX - max(REALTIME_LADDER.values())
    if not 0 <= base <= top:
        raise RunError(f'real-time priority must be 0 (off) to {top} (the controller runs '
                       f'{max(REALTIME_LADDER.values())} above it), got {base}')
    return {name: base + step if base else 0 for name, step in REALTIME_LADDER.items()}


def check_realtime(base: int) -> dict[str, int]:
    """:func:`realtime_priorities` of ``base``, once this machine has granted the
    highest of them (:func:`~acc_bringup.launcher.check_fifo`).

    Raises:
        RunError: for a base out of range or a priority this machine refuses.
    """
    priority = realtime_priorities(base)
    check_fifo(max(priority.values()))
    return priority


def external_command(graph: Graph, name: str, ros_arguments: list[str],
                     fifo_priority: int = 0) -> str:
    """The shell command that starts node ``name`` on another host in ``graph``'s run:
    the run's domain, the node's parameters (under SCHED_FIFO at ``fifo_priority``, 0:
    not). Parameter files are inlined as ``-p`` (their paths need not exist there); a
    checkpoint path must."""
    import shlex

    args: list[str] = []
    it = iter(ros_arguments)
    for arg in it:
        if arg == '--params-file':
            path = Path(next(it))
            node_params = yaml.safe_load(path.read_text()) or {}
            for section in node_params.values():
                for key, value in (section.get('ros__parameters') or {}).items():
                    args += ['-p', f'{key}:={_yaml_value(value)}']
        else:
            args.append(arg)
    return (f'ROS_DOMAIN_ID={graph.domain_id} '
            + ''.join(f'{a} ' for a in fifo_prefix(fifo_priority))
            + f'{name} --ros-args ' + ' '.join(shlex.quote(a) for a in args))


def _yaml_value(value: Any) -> str:
    """A parameter value as ``-p key:=VALUE`` reads it (YAML)."""
    return str(yaml.safe_dump(value, default_flow_style=True)).strip().removesuffix("...").strip()
LATENCY_LOG = 'latency.jsonl'
"""The simulator's per-frame waits in a lockstep run's folder (:mod:`acc_bringup.latency`)."""
PUBLISH_LOGS = {'perception_node': 'published_estimates.jsonl',
                'controller_node': 'published_commands.jsonl'}
"""Each lockstep run's publication logs (:mod:`acc_msgs_py.publish_log`), in its folder."""


def _clear_latency_logs(out: Path) -> None:
    """Remove an earlier run's waits and publication logs from ``out``: a run reports
    only its own."""
    for log in (LATENCY_LOG, *PUBLISH_LOGS.values()):
        (out / log).unlink(missing_ok=True)


def write_scenario_file(scenario: Scenario, out: Path) -> Path:
    """Write ``scenario`` (as loaded, overrides included) as ``out/scenario.yaml``, the
    file the simulator node reads and the folder's record of how to rerun it."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'scenario.yaml'
    path.write_text(yaml.safe_dump(scenario.to_dict(), sort_keys=False))
    return path


def default_out(scenario: Scenario) -> Path:
    """``bags/<scenario>-<time>``."""
    return Path('bags') / f'{scenario.name}-{datetime.now():%Y%m%d-%H%M%S}'


def _params(package: str, name: str) -> list[str]:
    path = config_file(package, name)
    return ['--params-file', str(path)] if path else []


def remap_args(remaps: list[str]) -> list[str]:
    """``-r FROM:=TO`` arguments for each ``FROM:=TO``.

    Raises:
        RunError: for a remap that is not FROM:=TO with two absolute topic names.
    """
    out = []
    for item in remaps:
        src, sep, dst = item.partition(':=')
        if not sep or not src.startswith('/') or not dst.startswith('/') or ' ' in item:
            raise RunError(f'remap {item!r} is not FROM:=TO with absolute topic names')
        out += ['-r', f'{src}:={dst}']
    return out


def run_dds(scenario: Scenario, scenario_file: Path, out: Path, *, checkpoint: str | None,
            mode: str, startup_timeout_s: float = 120.0, deadline_s: float = 30.0,
            echo: bool = True, remaps: list[str] | None = None,
            faults: list[str] | None = None,
            external: tuple[str, ...] = (), executor: str | None = None,
            realtime_priority: int = 0) -> RunSummary:
    """Run the graph over DDS; return the summary. ``scenario_file`` is ``scenario``
    written as YAML (:meth:`Scenario.to_dict`): the simulator node loads it. ``remaps``
    (``FROM:=TO``) rename topics for every node alike, as a vehicle stack with other names
    would; the recorder subscribes under the new names and writes the contract names, so
    the bag and its report read as usual. ``faults`` (``NODE:ACTION@SECONDS``, real time
    only, see :mod:`acc_bringup.faults`) are applied during the run and written to
    ``DIR/faults.json``; the faulted nodes may die without ending the run. ``external``
    names nodes (perception_node, controller_node) this call does not start: it prints
    the command that starts each with the run's parameters (to run on another host, on
    the run's domain) and waits for them as for its own. ``executor`` names the executor
    every node spins in (``node_util.EXECUTORS``; None: the nodes' default).
    ``realtime_priority`` (0: off) starts every node, the recorder included, under
    SCHED_FIFO at that priority or a step or two above it (:data:`REALTIME_LADDER`,
    :func:`~acc_bringup.launcher.fifo_prefix`) and prints an external node's into its
    command. The recorder is real-time too because, left on the normal scheduler below
    three real-time processes, it starved and the frames' latency had spikes
    (``results/bench/dds_realtime_probes.md``).

    Raises:
        RunError: if a node dies or does not come up (everything is stopped first), for a
            malformed remap or fault, for faults in lockstep, for an external node
            that is not perception_node or controller_node, or for a real-time priority
            this machine refuses (before anything starts).
    """
    unknown = set(external) - set(EXTERNAL_NODES)
    if unknown:
        raise RunError(f'--external: only {", ".join(EXTERNAL_NODES)} can run elsewhere, '
                       f'not {", ".join(sorted(unknown))}')
    priority = check_realtime(realtime_priority)
    remap = remap_args(remaps or [])
    ranges = controller_range_args(checkpoint)
    scheduled = [parse_fault(f) for f in faults or []]
    if scheduled and mode == 'lockstep':
        raise RunError('--fault needs --mode realtime: in lockstep the simulator waits for '
                       'every estimate and command, so a faulted node ends the run at its '
                       'deadline (strict_lockstep)')
    out.mkdir(parents=True, exist_ok=True)
    _clear_latency_logs(out)
    graph = Graph(out / 'logs')
    try:
        modes = graph_parameters(mode, deadline_s, executor)
    except ValueError as exc:
        raise RunError(str(exc)) from exc
    say = print if echo else (lambda *_a, **_k: None)
    try:
        graph.start('recorder_node', 'acc_msgs_py', 'recorder_node',
                    ['-p', f'output:={(out / "bag").resolve()}',
                     *ros_args(modes['recorder_node']), *remap],
                    fifo_priority=priority['recorder_node'])
        rig = rig_by_name(scenario.rig)

        def publish_log(name: str) -> list[str]:
            # lockstep, and not a node started elsewhere (its file would be on its host)
            if mode != 'lockstep' or name in external:
                return []
            return ['-p', f'publish_log:={(out / PUBLISH_LOGS[name]).resolve()}']

        nodes = {
            'perception_node': ('acc_perception', [
                *_params('acc_perception', 'perception.yaml'),
                '-p', f'warmup_image_size:={rig.height_px}',
                '-p', f'warmup_image_width:={rig.width_px}',
                *ros_args(modes['perception_node']),
                *(['-p', f'checkpoint:={resolve_checkpoint(checkpoint).resolve()}']
                  if checkpoint else []),
                *publish_log('perception_node'), *remap]),
            'controller_node': ('acc_controller', [
                *_params('acc_controller', 'controller.yaml'),
                '-p', f'profile:={scenario.controller_profile}',
                *[a for k, v in scenario.controller_overrides().items()
                  for a in ('-p', f'{k}:={v}')],
                '-p', f'set_speed_mps:={scenario.set_speed_mps}', *ranges,
                *ros_args(modes['controller_node']), *publish_log('controller_node'),
                *remap])}
        for name, (package, args) in nodes.items():
            if name in external:
                say(f'[acc run] start {name} yourself (on the other host, with the same '
                    f'ROS_AUTOMATIC_DISCOVERY_RANGE): '
                    f'{external_command(graph, name, args, priority[name])}')
            else:
                graph.start(name, package, name, args, fifo_priority=priority[name])
        say(f'[acc run] domain {graph.domain_id}: waiting for {", ".join(NODES)} ...')
        graph.wait_for_nodes(list(NODES), startup_timeout_s if not external
                             else max(startup_timeout_s, EXTERNAL_STARTUP_TIMEOUT_S))
        say('[acc run] all nodes up; starting sim_node')
        latency = ['-p', f'latency_log:={(out / LATENCY_LOG).resolve()}'] \
            if mode == 'lockstep' else []
        graph.start('sim_node', 'acc_sim', 'sim_node',
                    [*_params('acc_sim', 'sim.yaml'),
                     '-p', f'scenario:={scenario_file.resolve()}', *latency,
                     *ros_args(modes['sim_node']),
                     '-p', 'wait_for_nodes:=[perception_node, controller_node, recorder_node]',
                     *remap], fifo_priority=priority['sim_node'])
        def progress(sim: Any, wall_s: float) -> None:
            lines = [x for x in sim.tail(40).splitlines() if 'progress' in x]
            state = lines[-1].split('progress', 1)[1].strip() if lines else 'starting'
            say(f'[acc run] {scenario.name}: {state} ({wall_s:.0f} s wall)')

        injector = FaultInjector(graph, scheduled)

        def poll(sim: Any) -> None:
            # the fault clock starts with the simulation (after the start-up handshake)
            if not injector.started and 'progress sim_time_s=' in sim.tail(40):
                injector.start()
            injector.poll()

        _watch(graph, 'sim_node', progress, poll if scheduled else None, injector.nodes)
    finally:
        graph.stop(['sim_node', 'perception_node', 'controller_node'])
        graph.stop(['recorder_node'])
        if scheduled:
            injector.write(out / 'faults.json')
            for a in injector.applied:
                say(f"[acc run] fault {a['node']}:{a['action']} at {a['applied_at_s']} s: "
                    f"{a['outcome']}")
    return _finish(out, scenario, say)


def _watch(graph: Graph, name: str, progress: Any = None, poll: Any = None,
           may_die: tuple[str, ...] = ()) -> None:
    """Wait for the process ``name`` to end; fail fast if another node (not in
    ``may_die``) dies, call ``poll(process)`` every 0.1 s and ``progress(process,
    wall_s)`` every 5 s.

    Raises:
        RunError: if another node dies first or ``name`` exits with a non-zero status.
        KeyboardInterrupt: at the first check after a stop signal (:class:`_StopSignal`).
    """
    main = next(p for p in graph.procs if p.name == name)
    wall0 = time.monotonic()
    last = 0.0
    _StopSignal.deferred = True
    try:
        while main.popen.poll() is None:
            if _StopSignal.pending:
                _StopSignal.pending = False
                raise KeyboardInterrupt
            if poll is not None:
                poll(main)
            dead = graph.dead(exclude=(name, *may_die))
            if dead is not None:
                raise RunError(f'{dead.name} died with exit status {dead.popen.returncode}; '
                               f'stopping the run. Last log lines:\n{dead.tail()}')
            if progress is not None and time.monotonic() - last > 5.0:
                last = time.monotonic()
                progress(main, last - wall0)
            time.sleep(0.1)
    finally:
        _StopSignal.deferred = False
        if _StopSignal.pending:       # came while the last check ran: honour it now
            _StopSignal.pending = False
            raise KeyboardInterrupt
    if main.popen.returncode != 0:
        raise RunError(f'{name} exited with status {main.popen.returncode}:\n{main.tail()}')


def _finish(out: Path, scenario: Scenario, say: Any) -> RunSummary:
    summary = report(out / 'bag', out_dir=out, title=f'{scenario.name}',
                     latency_log=out / LATENCY_LOG,
                     publish_logs=(out / PUBLISH_LOGS['perception_node'],
                                   out / PUBLISH_LOGS['controller_node']))
    say(human_summary(summary))
    say(f'[acc run] wrote {out}/bag, {out}/summary.json, {out}/run.png, {out}/scenario.yaml')
    return summary


def run_in_process_cli(scenario: Scenario, out: Path, *, checkpoint: str | None,
                       echo: bool = True, threads: int = 0) -> RunSummary:
    """``acc run --in-process``: the same loop without DDS, the same outputs
    (``threads``: torch's intra-op threads, 0 = its default)."""
    from acc_bringup.engine import run_in_process
    from acc_perception.inference import HeadwayEstimator, InferenceOptions

    out.mkdir(parents=True, exist_ok=True)
    _clear_latency_logs(out)                        # no DDS: no waits to report
    say = print if echo else (lambda *_a, **_k: None)
    estimator = HeadwayEstimator(checkpoint, InferenceOptions(threads=threads))

    def progress(sim_s: float, wall_s: float) -> None:
        if int(sim_s * 10) % 50 == 0:
            say(f'[acc run] {scenario.name}: sim {sim_s:.1f} s, real-time factor '
                f'{sim_s / max(wall_s, 1e-9):.2f}')

    run_in_process(scenario, out / 'bag', estimator=estimator, progress=progress)
    return _finish(out, scenario, say)


class _StopSignal:
    """A stop signal's state. While the run is being watched (``deferred``) the handler
    only records the signal, and :func:`_watch` raises KeyboardInterrupt at its next
    check: raised from inside ``Popen.poll()`` (which the watch loop calls ten times a
    second), the exception can leave that Popen's internal wait lock held, after which
    the process never reads as exited and stopping the graph times out (seen once on
    CI, as exit status 1 instead of 130)."""

    deferred = False
    pending = False


def _interrupt(_signum: int, _frame: Any) -> None:
    if _StopSignal.deferred:
        _StopSignal.pending = True
        return
    raise KeyboardInterrupt


def catch_stop_signals() -> None:
    """Turn SIGINT and SIGTERM into KeyboardInterrupt, even where the parent left SIGINT
    ignored (a background job of a non-interactive shell), so the graph is always
    stopped and the bag closed."""
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)


def run_cli(args: Any) -> int:
    """Entry of ``acc run``."""
    catch_stop_signals()
    scenario = load_scenario(args.scenario, tuple(args.set or ()))
    out = Path(args.out) if args.out else default_out(scenario)
    if (out / 'bag').exists():
        raise RunError(f'{out}/bag exists; choose another --out')
    # the scenario as run (file plus --set overrides), loaded once: the folder says how
    # to rerun it, and it is what the simulator node reads
    scenario_file = write_scenario_file(scenario, out)
    checkpoint = args.checkpoint or scenario.resolved_checkpoint
    try:
        if args.in_process and getattr(args, 'fault', None):
            raise RunError('--fault needs the DDS graph (--mode realtime), not --in-process')
        if args.in_process and getattr(args, 'realtime_priority', 0):
            raise RunError('--realtime-priority schedules the DDS graph\'s node processes, '
                           'not --in-process')
        if args.in_process:
            summary = run_in_process_cli(scenario, out, checkpoint=checkpoint,
                                         threads=getattr(args, 'threads', 0) or 0)
        else:
            summary = run_dds(scenario, scenario_file, out, checkpoint=checkpoint,
                              mode=args.mode, deadline_s=args.deadline,
                              remaps=list(getattr(args, 'remap', None) or []),
                              faults=list(getattr(args, 'fault', None) or []),
                              external=tuple(getattr(args, 'external', None) or ()),
                              executor=getattr(args, 'executor', None),
                              realtime_priority=getattr(args, 'realtime_priority', 0) or 0)
    except RunError as exc:
        print(f'[acc run] FAILED: {exc}')
        (out / 'error.txt').write_text(str(exc))
        return 1
    except KeyboardInterrupt:
        print('[acc run] interrupted: nodes stopped, bag closed')
        if (out / 'bag' / 'metadata.yaml').exists():
            report(out / 'bag', out_dir=out, title=f'{scenario.name} (interrupted)')
        return 130
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=True))
    return 0


def replay_cli(args: Any) -> int:
    """Entry of ``acc replay``: replay a bag through perception and record the result."""
    catch_stop_signals()
    out = Path(args.out)
    if (out / 'bag').exists():
        print(f'[acc replay] FAILED: {out}/bag exists')
        return 1
    out.mkdir(parents=True, exist_ok=True)
    graph = Graph(out / 'logs')
    try:
        graph.start('recorder_node', 'acc_msgs_py', 'recorder_node',
                    ['-p', f'output:={(out / "bag").resolve()}', '-p', 'use_sim_time:=true'])
        graph.start('perception_node', 'acc_perception', 'perception_node',
                    [*_params('acc_perception', 'perception.yaml'),
                     *ros_args(graph_parameters(args.mode)['perception_node']),
                     *(['-p', f'checkpoint:={resolve_checkpoint(args.checkpoint).resolve()}']
                       if args.checkpoint else [])])
        graph.wait_for_nodes(['recorder_node', 'perception_node'], 120.0)
        graph.start('replay_node', 'acc_sim', 'replay_node',
                    ['-p', f'bag:={Path(args.bag).resolve()}', '-p', f'mode:={args.mode}',
                     '-p', f'rate:={args.rate}',
                     '-p', 'wait_for_nodes:=[perception_node, recorder_node]'])
        _watch(graph, 'replay_node')
    except RunError as exc:
        print(f'[acc replay] FAILED: {exc}')
        return 1
    finally:
        graph.stop(['replay_node', 'perception_node'])
        graph.stop(['recorder_node'])
    summary = report(out / 'bag', out_dir=out, title=f'replay of {args.bag}')
    print(human_summary(summary))
    print(f'[acc replay] wrote {out}/bag, {out}/summary.json, {out}/run.png')
    return 0
