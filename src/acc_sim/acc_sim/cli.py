"""``acc`` subcommands of the simulator package: render, dataset."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from acc_sim.camera import RIGS, Side, rig_by_name
from acc_sim.errors import SimError
from acc_sim.render import SceneState, StereoRenderer, VehicleModel, WeatherName

_VEHICLES = [v.value for v in VehicleModel]
_WEATHERS = [w.value for w in WeatherName]


def _render(args: argparse.Namespace) -> int:
    import cv2

    rig = rig_by_name(args.rig)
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
    p.add_argument('--rig', choices=list(RIGS), default='default', help='named stereo rig')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--out', required=True, help='output prefix: writes PREFIX_left/right.png')
    p.set_defaults(func=_render)


def _dataset(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from acc_sim.datagen import DatasetSpec, generate

    spec = DatasetSpec(count=args.count, seed=args.seed, vehicle=args.vehicle,
                       weather=args.weather, min_distance_m=args.min_distance,
                       max_distance_m=args.max_distance, trajectory=args.trajectory,
                       no_lead_fraction=args.no_lead_fraction,
                       beyond_range_fraction=args.beyond_range_fraction,
                       beyond_max_distance_m=args.beyond_max_distance)
    bar = tqdm(total=args.count, unit='pair', desc='rendering', disable=args.quiet)
    generate(args.out, spec, rig=rig_by_name(args.rig), workers=args.workers,
             progress=lambda n, _t: bar.update(n))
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
    p.add_argument('--rig', choices=list(RIGS), default='default',
                   help='named stereo rig (default: the paper\'s 224 x 224 px, 90 deg camera)')
    p.add_argument('--no-lead-fraction', type=float, default=0.0,
                   help='share of frames showing the empty road (label: no lead)')
    p.add_argument('--beyond-range-fraction', type=float, default=0.0,
                   help='share of frames with the lead beyond --max-distance R, up to '
                        '--beyond-max-distance (label: d > R)')
    p.add_argument('--beyond-max-distance', type=float, default=0.0,
                   help='farthest beyond-range lead [m] (0: 3 R)')
    p.add_argument('--trajectory', action='store_true',
                   help='a 10 Hz drive sweeping the headway range every 20 s (test trajectory)')
    p.add_argument('--workers', type=int, default=2)
    p.add_argument('--quiet', action='store_true')
    p.set_defaults(func=_dataset)
