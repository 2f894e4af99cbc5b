"""``acc`` subcommands of the simulator package: render, dataset, run, replay."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from acc_sim.camera import Side, StereoRig
from acc_sim.errors import SimError
from acc_sim.render import SceneState, StereoRenderer, VehicleModel, WeatherName

_VEHICLES = [v.value for v in VehicleModel]
_WEATHERS = [w.value for w in WeatherName]


def _render(args: argparse.Namespace) -> int:
    import cv2

    rig = StereoRig()
    renderer = StereoRenderer(rig, vehicle=VehicleModel(args.vehicle),
                              weather=WeatherName(args.weather), noise=not args.no_noise)
    state = SceneState(args.distance, args.lateral_offset, 0.0, 0.0, not args.no_lead)
    rng = np.random.default_rng(args.seed)
    try:
        left, right = renderer.render(state, rng)
    except SimError as exc:
        print(json.dumps({'error': str(exc)}))
        return 2
    out: dict[str, Any] = {'intrinsics': rig.intrinsics(), 'distance_m': args.distance,
                           'vehicle': args.vehicle, 'weather': args.weather, 'files': {}}
    prefix = Path(args.out)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    for side, img in ((Side.LEFT, left), (Side.RIGHT, right)):
        path = f'{prefix}_{side.value}.png'
        cv2.imwrite(path, cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        out['files'][side.value] = path
        if not args.no_lead:
            u0, v0, u1, v1 = renderer.lead_bbox(side, state)
            out.setdefault('bbox', {})[side.value] = {'u_min': u0, 'v_min': v0,
                                                      'u_max': u1, 'v_max': v1}
    print(json.dumps(out, indent=2))
    return 0


def register_render(sub: Any) -> None:
    """Add ``acc render``."""
    p = sub.add_parser('render', help='render one stereo pair to PNG files',
                       description='Render the left/right images of a lead at headway D and '
                                   'print the intrinsics and the lead\'s bounding boxes as JSON.')
    p.add_argument('--distance', type=float, required=True, help='headway d [m], bumper to bumper')
    p.add_argument('--vehicle', choices=_VEHICLES, default='sedan')
    p.add_argument('--weather', choices=_WEATHERS, default='ClearNoon')
    p.add_argument('--lateral-offset', type=float, default=0.0,
                   help='lead centre right of the ego centre line [m]')
    p.add_argument('--no-lead', action='store_true', help='render the empty road')
    p.add_argument('--no-noise', action='store_true', help='no sensor noise or lens effects')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--out', required=True, help='output prefix: writes PREFIX_left/right.png')
    p.set_defaults(func=_render)


def _dataset(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from acc_sim.datagen import DatasetSpec, generate

    spec = DatasetSpec(count=args.count, seed=args.seed, vehicle=args.vehicle,
                       weather=args.weather, min_distance_m=args.min_distance,
                       max_distance_m=args.max_distance, trajectory=args.trajectory)
    bar = tqdm(total=args.count, unit='pair', desc='rendering', disable=args.quiet)
    generate(args.out, spec, workers=args.workers, progress=lambda n, _t: bar.update(n))
    bar.close()
    if not args.quiet:
        print(json.dumps({'out': str(args.out), 'count': args.count}))
    return 0


def register_dataset(sub: Any) -> None:
    """Add ``acc dataset``."""
    p = sub.add_parser('dataset', help='generate (d, left, right) training triplets',
                       description='Render a dataset of stereo pairs with their headways into '
                                   'DIR (memory-mapped uint8 arrays + manifest). Rerunning the '
                                   'same command resumes an interrupted generation.')
    p.add_argument('--out', type=Path, required=True)
    p.add_argument('--count', type=int, default=20706)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--vehicle', choices=_VEHICLES, default='sedan')
    p.add_argument('--weather', choices=_WEATHERS, default='ClearNoon')
    p.add_argument('--min-distance', type=float, default=1.0)
    p.add_argument('--max-distance', type=float, default=25.0)
    p.add_argument('--trajectory', action='store_true',
                   help='a 10 Hz drive sweeping the headway range every 20 s (test trajectory)')
    p.add_argument('--workers', type=int, default=2)
    p.add_argument('--quiet', action='store_true')
    p.set_defaults(func=_dataset)


def register_run(sub: Any) -> None:
    """Add ``acc run``."""
    from acc_sim.run import run_cli

    p = sub.add_parser('run', help='run the closed loop (sim, perception, controller) and record it',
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
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.set_defaults(func=run_cli)


def register_replay(sub: Any) -> None:
    """Add ``acc replay``."""
    from acc_sim.run import replay_cli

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
    from acc_sim.cases import CONTROLLERS, cases_cli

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


if __name__ == '__main__':
    from acc_msgs_py.cli import main

    sys.exit(main())
