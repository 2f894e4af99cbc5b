"""``acc`` subcommands of the application layer: run, replay, batch, cases, stress (``report``
is registered by :mod:`acc_bringup.report`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from acc_msgs_py.node_util import EXECUTORS
from acc_perception.shipped import DEFAULT_CHECKPOINT_NAME, checkpoint_help


def register_run(sub: Any) -> None:
    """Add ``acc run``."""
    from acc_bringup.run import run_cli

    p = sub.add_parser('run',
                       help='run the closed loop (sim, perception, controller) and record it',
                       description='Start sim_node, perception_node, controller_node and a '
                                   'recorder as separate processes on an isolated ROS domain, '
                                   'run a scenario, and write DIR/bag, DIR/summary.json, '
                                   'DIR/run.png and DIR/scenario.yaml (the scenario as run). '
                                   '--in-process runs the same loop without DDS.')
    p.add_argument('--scenario', default='step',
                   help='shipped scenario (step, ood_step, short, highway_approach) or a '
                        'scenario YAML')
    p.add_argument('--set', action='append', metavar='KEY=VALUE',
                   help='override a scenario key (repeatable): seed=3, camera.weather=Fog, '
                        'lead.speed_after_mps=25, ... (VALUE is YAML)')
    p.add_argument('--out', type=Path, help='output folder (default bags/<scenario>-<time>)')
    p.add_argument('--checkpoint', help=checkpoint_help(
        f'the scenario\'s checkpoint, else {DEFAULT_CHECKPOINT_NAME}'))
    p.add_argument('--mode', choices=['lockstep', 'realtime'], default='lockstep')
    p.add_argument('--in-process', action='store_true', help='no DDS: one process')
    p.add_argument('--threads', type=int, default=0,
                   help='--in-process: torch intra-op threads (0 = torch\'s default; '
                        'acc batch runs with 1, and --threads 1 reproduces its cases '
                        'bit for bit)')
    p.add_argument('--deadline', type=float, default=30.0,
                   help='lockstep wall-clock deadline per estimate/command [s]')
    p.add_argument('--remap', action='append', metavar='FROM:=TO', default=[],
                   help='rename a topic for every node (repeatable; as a vehicle stack '
                        'would name it, e.g. /vehicle/odom:=/localization/odom); the bag '
                        'keeps the contract names')
    p.add_argument('--fault', action='append', metavar='NODE:ACTION@SECONDS', default=[],
                   help='real time only: kill, stop (SIGSTOP), cont or restart '
                        'perception_node or controller_node that many seconds into the '
                        'simulation (repeatable); the run goes on and DIR/faults.json '
                        'records when each was applied')
    p.add_argument('--executor', choices=list(EXECUTORS), default=None,
                   help='the executor every node spins in (default: each node\'s own, '
                        'single_threaded); events is rclpy\'s experimental EventsExecutor, '
                        'measured faster (README, benchmarks)')
    p.add_argument('--realtime-priority', type=int, default=0, metavar='N',
                   help='start every node under Linux\'s SCHED_FIFO real-time policy: '
                        'the simulator and the recorder at priority N, perception at N+1, '
                        'the controller at N+2 (1-97; needs root, CAP_SYS_NICE or an rtprio '
                        'limit). Default 0: the normal scheduler. Measured faster on a '
                        'loaded machine (README, DDS latency)')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.add_argument('--external', action='append', metavar='NODE', default=[],
                   choices=['perception_node', 'controller_node'],
                   help='do not start NODE: print the command that starts it with this '
                        'run\'s parameters, and wait for it (perception on a GPU host, for '
                        'example; set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET on both hosts). '
                        'Repeatable')
    p.set_defaults(func=run_cli)


def register_replay(sub: Any) -> None:
    """Add ``acc replay``."""
    from acc_bringup.run import replay_cli

    p = sub.add_parser('replay', help='replay a bag through the perception node',
                       description='Publish a bag\'s camera, odometry and ground-truth topics '
                                   'with their stamps and /clock, run perception_node on them '
                                   'and record a new bag with the new estimates (DIR/bag, '
                                   'DIR/summary.json).')
    p.add_argument('bag', type=Path)
    p.add_argument('--out', type=Path, required=True)
    p.add_argument('--rate', type=float, default=1.0, help='realtime playback factor')
    p.add_argument('--mode', choices=['lockstep', 'realtime'], default='lockstep')
    p.add_argument('--checkpoint', help=checkpoint_help())
    p.set_defaults(func=replay_cli)


def _add_batch_options(p: Any) -> None:
    """The options ``acc batch`` and ``acc cases`` share: the model, the generated
    cases, the plant and the workers."""
    p.add_argument('--checkpoint', help=checkpoint_help(
        f'each scenario\'s checkpoint, else {DEFAULT_CHECKPOINT_NAME}'))
    p.add_argument('--highd', help='folder with highD recordings (NN_tracks.csv ...)')
    p.add_argument('--seed', type=int, default=1, help='seed of the generated cases')
    p.add_argument('--duration', type=float, default=30.0, help='generated case length [s]')
    p.add_argument('--min-std', type=float, default=4.0,
                   help='generated cases: least speed std of a lead trace [m/s] (the '
                        'paper\'s selection of highD traces: 4)')
    p.add_argument('--actuator-tau', type=float, default=0.5,
                   help='plant actuator lag [s]; 0 = the paper\'s ideal kinematics (Eq. 1)')
    p.add_argument('--workers', type=int, default=max(1, os.cpu_count() or 1),
                   help='worker processes (default: one per CPU core)')
    p.add_argument('--threads', type=int, default=1,
                   help='torch intra-op threads per worker (default 1; the float32 '
                        'estimates round differently with another count, so the results '
                        'are identical for any --workers and executor at a fixed --threads)')


def register_cases(sub: Any) -> None:
    """Add ``acc cases``."""
    from acc_bringup.cases import CONTROLLERS, cases_cli

    p = sub.add_parser('cases', help="the paper's case studies with baselines",
                       description='Run the step-change example, the batch of car-following '
                                   'cases and the OOD example in process with the ensemble '
                                   'controllers and baselines side by side (each study is an '
                                   'acc batch into OUT/STUDY), and write OUT/cases.json and '
                                   'OUT/RESULTS.md. Finished runs are skipped on a rerun.')
    p.add_argument('case', choices=['step', 'batch', 'ood', 'all'])
    p.add_argument('--out', type=Path, default=Path('results'))
    p.add_argument('--count', type=int, default=56, help='batch size')
    _add_batch_options(p)
    p.add_argument('--source', choices=['synthetic', 'wltc'], default='synthetic',
                   help='lead traces of the batch when no --highd is given: synthetic (the '
                        'generator, calibrated to naturalistic highway traffic) or wltc '
                        '(windows of the WLTC class 3b cycle with speed std > 4 m/s)')
    p.add_argument('--controllers', default=','.join(CONTROLLERS),
                   help='comma-separated: safe (ensemble + safe profile), paper (ensemble + '
                        'the paper\'s formulation), certainty_equivalent / paper_mean '
                        '(variance ignored), oracle / paper_oracle (true headway), idm (the '
                        'Intelligent Driver Model on the ensemble mean), any of them + _aeb '
                        '(the emergency-braking layer, not in the paper)')
    p.add_argument('--conditions', default='in_distribution,ood',
                   help='batch camera conditions: in_distribution (each case\'s own '
                        'camera), ood (firetruck, HardRainSunset)')
    p.set_defaults(func=cases_cli)


def register_batch(sub: Any) -> None:
    """Add ``acc batch``."""
    from acc_bringup.batch import (
        CONDITIONS,
        DEFAULT_CONTROLLERS,
        EXECUTORS,
        KNOWN_CONTROLLERS,
        SOURCES,
        batch_cli,
    )

    p = sub.add_parser(
        'batch', help='closed-loop evaluation of many scenarios, controllers side by side',
        description='Run every (scenario, condition, controller) in process, on local worker '
                    'processes or a Dask cluster, and write OUT/results.json, '
                    'OUT/results.md and OUT/fig8_CONTROLLER_CONDITION.png. The same cases '
                    'and seeds for every controller and condition; finished runs are '
                    'skipped on a rerun (resumable); deterministic for a seed.')
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument('--scenario-dir', type=Path,
                     help='a folder of scenario files (*.yaml), run as they are')
    src.add_argument('--cases', type=int, help='generate this many cases from --source, '
                     'with the paper\'s start (5 m behind, 5 m/s faster, v_s = the trace\'s '
                     'mean speed); written to OUT/scenarios')
    p.add_argument('--source', choices=SOURCES, default='wltc',
                   help='lead traces of generated cases: wltc (windows of the WLTC class 3b '
                        'cycle with speed std > 4 m/s), synthetic (the generator), highd '
                        '(real highD recordings, needs --highd)')
    p.add_argument('--controller', action='append', choices=KNOWN_CONTROLLERS,
                   help='repeatable; default: ' + ', '.join(DEFAULT_CONTROLLERS))
    p.add_argument('--condition', action='append', choices=tuple(CONDITIONS),
                   help='repeatable; in_distribution (each scenario\'s own camera) and/or '
                        'ood (firetruck, HardRainSunset); default both')
    _add_batch_options(p)
    p.add_argument('--executor', choices=EXECUTORS, default='local',
                   help='local worker processes (default) or a Dask cluster')
    p.add_argument('--scheduler', help='--executor dask: the scheduler address '
                                       '(tcp://HOST:8786); default a LocalCluster of '
                                       '--workers processes on this machine')
    p.add_argument('--no-bags', action='store_true',
                   help='do not keep each run\'s bag (metrics only)')
    p.add_argument('--out', type=Path, required=True)
    p.set_defaults(func=batch_cli)


def register_stress(sub: Any) -> None:
    """Add ``acc stress``."""
    from acc_bringup.stress import NODES, SIGNALS, STATES, stress_cli

    p = sub.add_parser('stress', help='reliability checks: stop every node in every state, '
                                      'run the camera faster than perception',
                       description='shutdown: start each node, bring it to each state (idle, '
                                   'busy, bad_input, load), stop it with SIGINT and SIGTERM, '
                                   'and check it exits within 5 s with status 0 and no '
                                   'traceback (the recorder: with a closed bag). load: '
                                   'perception and controller with the camera at --camera-hz '
                                   'for --seconds; memory growth, stamp-to-estimate delay, '
                                   'controller ticks. flood: the controller with estimates at '
                                   '1 kHz, every tenth a bad one, for --seconds. Exit status 1 '
                                   'when a check fails.')
    p.add_argument('check', choices=['shutdown', 'load', 'flood'])
    p.add_argument('--out', type=Path, default=Path('results/reliability'),
                   help='folder for CHECK.json and the node logs')
    p.add_argument('--cycles', type=int, default=3,
                   help='shutdown: cycles per node, state and signal (3: 24 per node)')
    p.add_argument('--nodes', default=','.join(NODES), help='shutdown: comma-separated')
    p.add_argument('--states', default=','.join(STATES), help='shutdown: comma-separated')
    p.add_argument('--signals', default=','.join(SIGNALS), help='shutdown: comma-separated')
    p.add_argument('--seconds', type=float, default=60.0,
                   help='load, flood: measured window [s]')
    p.add_argument('--camera-hz', type=float, default=100.0, help='load: camera rate')
    p.set_defaults(func=stress_cli)


def register_lead_replay(sub: Any) -> None:
    """Add ``acc lead-replay``."""
    from acc_bringup.lead_replay import main

    p = sub.add_parser(
        'lead-replay', help='score the controller\'s lead-state filter on recorded runs',
        description='Replay the estimates and odometry of recorded runs through the '
                    'controller\'s lead-state filter with the default settings and any '
                    '--set overrides (open loop: the recorded trajectory is kept), and print '
                    'the relative-speed and gap RMSE and the 2-sigma coverage over the '
                    'frames the filter calls in range, against the truth in the bag, for '
                    'the recorded /acc/lead and for the replay, per bag and pooled.')
    p.add_argument('bags', nargs='+', help='bag folders, or folders searched for */bag')
    p.add_argument('--set', action='append', metavar='KEY=VALUE',
                   help='a lead-filter setting (repeatable; VALUE is YAML), e.g. '
                        'manoeuvre_accel_std_mps2=0 measurement_correlation_s=1.0')
    p.add_argument('--skip-first', type=float, default=0.0, metavar='SECONDS',
                   help='score only the states from this scenario time on (0: all)')
    p.add_argument('--error-scale', type=float, default=1.0, metavar='A',
                   help='what-if: before the replay, scale every estimate\'s error against '
                        'the true gap, and its sigma, by A (where the true gap is inside '
                        'the trained range): the filter on a perception A times as '
                        'accurate, equally calibrated (1: the estimates as recorded)')
    p.add_argument('--json', type=Path, help='write every score here')
    p.set_defaults(func=main)
