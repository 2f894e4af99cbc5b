"""``acc bag``: tools for the bags this stack records (``acc bag repair``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def _repair(args: argparse.Namespace) -> int:
    from acc_msgs_py.bag import repair_bag

    source = Path(args.bag)
    out = Path(args.out) if args.out else source.with_name(source.name + '-repaired')
    rep = repair_bag(source, out)
    print(f'[acc bag repair] {rep.reason}')
    print(f'[acc bag repair] wrote {rep.output}: {rep.messages} messages on '
          f'{len(rep.counts)} topics; what came after the last complete chunk is lost')
    if args.json:
        print(json.dumps({'output': str(rep.output), 'messages': rep.messages,
                          'counts': rep.counts, 'reason': rep.reason}, sort_keys=True))
    return 0


def register(sub: Any) -> None:
    """Add ``acc bag``."""
    p = sub.add_parser('bag', help='bag tools (repair a truncated bag)')
    bag_sub = p.add_subparsers(dest='bag_command', metavar='BAG_COMMAND', required=True)
    r = bag_sub.add_parser('repair', help='rewrite a truncated bag into a complete one',
                           description='Rewrite a bag whose recorder was killed (no '
                                       'metadata.yaml, no MCAP footer) into a complete '
                                       'rosbag2 MCAP bag that ros2 bag and rosbags open, '
                                       'keeping everything up to the last complete chunk.')
    r.add_argument('bag', type=Path)
    r.add_argument('--out', type=Path, help='output bag (default BAG-repaired)')
    r.add_argument('--json', action='store_true', help='also print what was kept as JSON')
    r.set_defaults(func=_repair)
