"""The ``acc`` command: one entry point whose subcommands come from every package.

Each package registers subcommands through the ``acc.commands`` entry-point group; an
entry point is a function ``register(subparsers)`` that adds one parser and sets its
``func`` default to a callable taking the parsed namespace and returning an exit code.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points

from acc_bringup.errors import BringupError
from acc_controller.errors import ControllerError
from acc_msgs_py.errors import ContractError
from acc_perception.errors import PerceptionError
from acc_sim.errors import SimError

NAMED_ERRORS: tuple[type[Exception], ...] = (ContractError, SimError, PerceptionError,
                                             ControllerError, BringupError)
"""The named base error of every package: a command that raises one prints its message
on one line and exits with status 2, instead of a traceback."""


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog='acc',
        description='Uncertainty-aware adaptive cruise control: simulate, train, evaluate, '
                    'run the ROS 2 graph, record, replay and report.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for ep in sorted(entry_points(group='acc.commands'), key=lambda e: e.name):
        ep.load()(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``acc``; return the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, 'func', None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
    except Exception as exc:
        if not isinstance(exc, NAMED_ERRORS):
            raise
        print(f'acc {args.command}: error: {exc} ({type(exc).__name__})', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
