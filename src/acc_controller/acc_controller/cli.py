"""``acc mpc solve``: the controller as a JSON-lines filter (one problem per line);
``acc mpc native``: the compiled core (:mod:`acc_controller.native`)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from typing import IO, Any

from acc_controller.errors import ControllerError, ParameterError
from acc_controller.mpc import MpcInput, StochasticMpc
from acc_controller.native import run_cli
from acc_controller.params import MpcParams
from acc_controller.prediction import Estimate

INPUT_KEYS = ('headway_prev_mean_m', 'headway_prev_var_m2', 'headway_mean_m', 'headway_var_m2',
              'accel_prev_mps2', 'speed_mps', 'set_speed_mps')


def _number(obj: dict[str, Any], key: str) -> float:
    if key not in obj:
        raise ControllerError(f'missing key {key!r}')
    val = obj[key]
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise ControllerError(f'{key} must be a number, got {val!r}')
    return float(val)


def solve_line(line: str, cache: dict[MpcParams, StochasticMpc],
               base: MpcParams | None = None) -> dict[str, Any]:
    """Solve one JSON problem with ``base`` (default: the paper's parameters) under the
    line's ``params``; return the result or an ``{"error": ...}`` object."""
    try:
        obj = json.loads(line)
    except json.JSONDecodeError as exc:
        return {'error': f'invalid JSON: {exc.msg} at column {exc.colno}'}
    if not isinstance(obj, dict):
        return {'error': 'each line must be a JSON object'}
    try:
        unknown = set(obj) - set(INPUT_KEYS) - {'params'}
        if unknown:
            raise ControllerError(f'unknown key(s): {", ".join(sorted(unknown))}')
        overrides = obj.get('params', {})
        if not isinstance(overrides, dict):
            raise ControllerError('params must be an object')
        params = MpcParams.from_mapping(overrides, base)
        vals = {k: _number(obj, k) for k in INPUT_KEYS}
        mpc = cache.get(params)
        if mpc is None:
            mpc = cache[params] = StochasticMpc(params)
        result = mpc.solve(MpcInput(
            Estimate(vals['headway_prev_mean_m'], vals['headway_prev_var_m2']),
            Estimate(vals['headway_mean_m'], vals['headway_var_m2']),
            vals['accel_prev_mps2'], vals['speed_mps'], vals['set_speed_mps']))
    except ControllerError as exc:
        return {'error': f'{type(exc).__name__}: {exc}'}
    out = result.as_dict()
    if out['cost'] != out['cost']:   # NaN cost of a fallback is not valid JSON
        out['cost'] = None
    return out


def run_stream(stdin: IO[str], stdout: IO[str], base: MpcParams | None = None) -> int:
    """Filter ``stdin`` to ``stdout``; return 0, or 1 if any line had an error."""
    cache: dict[MpcParams, StochasticMpc] = {}
    failed = False
    for line in stdin:
        if not line.strip():
            continue
        out = solve_line(line, cache, base)
        failed |= 'error' in out
        stdout.write(json.dumps(out) + '\n')
        stdout.flush()
    return 1 if failed else 0


def cli_params(slack: str, prediction: str) -> MpcParams:
    """The paper's weights with the chosen slack and two-point prediction.

    Raises:
        ParameterError: for an unknown choice (``filter`` needs a history, so the
            stateless CLI refuses it).
    """
    if prediction == 'filter':
        raise ParameterError('prediction filter needs an estimate history; acc mpc solve '
                             'is stateless (use paper or exact)')
    return replace(MpcParams(), slack=slack, prediction=prediction)


def _solve(args: argparse.Namespace) -> int:
    return run_stream(sys.stdin, sys.stdout, cli_params(args.slack, args.prediction))


def register(sub: Any) -> None:
    """Add ``acc mpc solve`` and ``acc mpc native``."""
    p = sub.add_parser('mpc', help='the stochastic MPC controller offline',
                       description='Tools around the chance-constrained MPC.')
    mpc_sub = p.add_subparsers(dest='mpc_command', metavar='SUBCOMMAND')
    s = mpc_sub.add_parser(
        'solve', help='solve problems read as JSON lines from stdin',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Read one JSON object per line on stdin, write one per line on stdout.\n'
                    f'Input keys: {", ".join(INPUT_KEYS)}, and optional "params" overriding\n'
                    'any MPC parameter (horizon_steps, step_s, stop_distance_m, '
                    'time_headway_s,\nr1, r2, q1, q2, rho, epsilon, speed_min_mps, '
                    'speed_max_mps, accel_min_mps2,\naccel_max_mps2). Output keys: status, '
                    'accel_mps2, slack_m, speed_mps,\nheadway_mean_m, headway_var_m2, '
                    'rel_speed_mean_mps, cost, solve_time_us,\nrel_speed_now_mps (p\'_k). '
                    'A malformed line gets '
                    '{"error": ...} and the stream goes on (exit code 1).\n'
                    'The defaults are the safe profile\'s where they apply: --slack priority '
                    '(slack_m is then the\nreturned plan\'s own violation) and --prediction '
                    'exact (the filter needs a history).\n--slack paper --prediction paper is '
                    'the published formulation.')
    s.add_argument('--slack', choices=['paper', 'priority'], default='priority',
                   help='paper: L1 slack in the cost; priority: least violation first '
                        '(default)')
    s.add_argument('--prediction', choices=['paper', 'exact'], default='exact',
                   help='paper: Prop. 2 as printed; exact: its exact variance (default)')
    s.set_defaults(func=_solve)
    nat = mpc_sub.add_parser(
        'native', help='build the compiled controller core, or say which core runs',
        description='build: compile the tick\'s modules (prediction, lead_filter, mpc, '
                    'supervisor) with mypyc, into src/acc_controller/native/ in a source '
                    'checkout and into the package\'s _native/ folder in a colcon or pip '
                    'install (needs a C compiler, Python headers and mypy; about 30 s). '
                    'status: print which core '
                    'this Python runs and why. ACC_CONTROLLER_NATIVE=0 keeps the '
                    'interpreted modules.')
    nat.add_argument('action', choices=['build', 'status'])
    nat.add_argument('--allow-failure', action='store_true',
                     help='build: on failure say why and exit 0 (the interpreted modules run)')
    nat.set_defaults(func=lambda a: run_cli(a.action, allow_failure=a.allow_failure))
    p.set_defaults(func=lambda _a: (p.print_help(), 2)[1])
