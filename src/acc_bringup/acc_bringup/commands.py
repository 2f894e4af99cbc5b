"""``acc`` subcommands of the application layer: run, replay, cases (``report`` is
registered by :mod:`acc_bringup.report`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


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
                   help='shipped scenario (step, ood_step, short) or a scenario YAML')
    p.add_argument('--set', action='append', metavar='KEY=VALUE',
                   help='override a scenario key (repeatable): seed=3, camera.weather=Fog, '
                        'lead.speed_after_mps=25, ... (VALUE is YAML)')
    p.add_argument('--out', type=Path, help='output folder (default bags/<scenario>-<time>)')
    p.add_argument('--checkpoint', help='ensemble checkpoint (default: the shipped one)')
    p.add_argument('--mode', choices=['lockstep', 'realtime'], default='lockstep')
    p.add_argument('--in-process', action='store_true', help='no DDS: one process')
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
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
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
    p.add_argument('--checkpoint', help='ensemble checkpoint (default: the shipped one)')
    p.set_defaults(func=replay_cli)


def register_cases(sub: Any) -> None:
    """Add ``acc cases``."""
    from acc_bringup.cases import CONTROLLERS, cases_cli

    p = sub.add_parser('cases', help="the paper's case studies with baselines",
                       description='Run the step-change example, the batch of car-following '
                                   'cases and the OOD example in process with the ensemble '
                                   'controllers and baselines side by side, and write '
                                   'OUT/cases.json and OUT/RESULTS.md. Finished cases are '
                                   'skipped on a rerun.')
    p.add_argument('case', choices=['step', 'batch', 'ood', 'all'])
    p.add_argument('--out', type=Path, default=Path('results'))
    p.add_argument('--checkpoint', help='ensemble checkpoint (default: the shipped one)')
    p.add_argument('--count', type=int, default=56, help='batch size')
    p.add_argument('--duration', type=float, default=30.0, help='batch case length [s]')
    p.add_argument('--seed', type=int, default=1)
    p.add_argument('--highd', help='folder with highD recordings (NN_tracks.csv ...)')
    p.add_argument('--source', choices=['synthetic', 'wltc'], default='synthetic',
                   help='lead traces of the batch when no --highd is given: synthetic (the '
                        'generator, harsher than real traffic) or wltc (windows of the '
                        'WLTC class 3b cycle with speed std > 4 m/s)')
    p.add_argument('--controllers', default=','.join(CONTROLLERS),
                   help='comma-separated: safe (ensemble + safe profile), paper (ensemble + '
                        'the paper\'s formulation), certainty_equivalent / paper_mean '
                        '(variance ignored), oracle / paper_oracle (true headway), any of '
                        'them + _aeb (the emergency-braking layer, not in the paper)')
    p.add_argument('--conditions', default='in_distribution,ood',
                   help='batch camera conditions: in_distribution (each case\'s own '
                        'camera), ood (firetruck, HardRainSunset)')
    p.add_argument('--actuator-tau', type=float, default=0.5,
                   help='plant actuator lag [s]; 0 = the paper\'s ideal kinematics (Eq. 1)')
    p.set_defaults(func=cases_cli)
