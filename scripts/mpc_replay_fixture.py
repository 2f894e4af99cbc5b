"""Record a sequence of ``slack: priority`` MPC solves, inputs and outputs, as JSON.

tests/acc_controller/data/safe_replay.json holds what this script wrote when run with
the code of commit f4d24a5 (the array form of the QP's vectors, before the scalar
loops), on an AMD EPYC with NumPy 2.4.6 and osqp 1.1.3:
``ACC_CONTROLLER_NATIVE=0 python scripts/mpc_replay_fixture.py
tests/acc_controller/data/safe_replay.json`` (the interpreted modules: the recording
patches a class, which the compiled core would not see).
``test_safe_profile_replays_the_previous_release`` solves the same sequences with the
current code (run at the later commit on the same machine, the script wrote the same
file byte for byte). Three sequences, each on its own MPC in order (warm starts and the
adapted rho carry over):

- ``closed_loop``: the ``safe`` profile's solves in one synthetic closed-loop case of the
  bench (``acc bench``'s plant without rendering, estimates = truth + AR(1) noise);
- ``lead_states``: random lead-filter states, many of them too close to keep the chance
  constraint (least slack > 0, forced actions, braking to standstill);
- ``two_point``: the bench's random two-estimate states through ``slack: priority`` with
  ``prediction: exact``.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from acc_bringup.benchmarks.mpc import closed_loop_ticks, random_states
from acc_controller.lead_filter import LeadState
from acc_controller.mpc import MpcResult, StochasticMpc
from acc_controller.profiles import profile_params


def _outcome(mpc: StochasticMpc, res: MpcResult) -> dict[str, Any]:
    """The result as ``acc mpc solve`` prints it (less its timing) and the solve's least
    slack and forced actions."""
    out = {k: v for k, v in res.as_dict().items() if k != 'solve_time_us'}
    return {**out, 'least_slack_m': mpc.last_minimal_slack_m,
            'forced_steps': mpc.last_forced_steps}


def _closed_loop(limit: int) -> list[dict[str, Any]]:
    """The safe profile's solve_state calls in one bench case."""
    calls: list[dict[str, Any]] = []
    original = StochasticMpc.solve_state

    def recording(self: StochasticMpc, state: LeadState, *args: float) -> MpcResult:
        res = original(self, state, *args)
        calls.append({'state': list(state), 'args': list(args), **_outcome(self, res)})
        return res

    setattr(StochasticMpc, 'solve_state', recording)   # noqa: B010 - a recording patch
    try:
        closed_loop_ticks('safe', 1)
    finally:
        setattr(StochasticMpc, 'solve_state', original)   # noqa: B010
    return calls[:limit]


def _lead_states(count: int) -> list[dict[str, Any]]:
    rng = np.random.default_rng(7)
    mpc = StochasticMpc(profile_params('safe'))
    out = []
    for i in range(count):
        state = LeadState(i, float(rng.uniform(0.5, 60.0)), float(rng.uniform(-15.0, 8.0)),
                          float(rng.uniform(0.0, 4.0)), float(rng.uniform(-0.2, 0.2)),
                          float(rng.uniform(0.0, 3.0)))
        args = [1.0, float(rng.uniform(-6.0, 2.0)), float(rng.uniform(0.0, 40.0)),
                float(rng.uniform(5.0, 35.0))]
        res = mpc.solve_state(state, *args)
        out.append({'state': list(state), 'args': args, **_outcome(mpc, res)})
    return out


def _two_point(count: int) -> list[dict[str, Any]]:
    mpc = StochasticMpc(replace(profile_params('safe'), prediction='exact'))
    out = []
    for inp in random_states(count, seed=5):
        res = mpc.solve(inp)
        out.append({'input': [list(inp.prev), list(inp.cur), inp.accel_prev_mps2,
                              inp.speed_mps, inp.set_speed_mps], **_outcome(mpc, res)})
    return out


def main() -> None:
    """Write the three sequences to the path given."""
    import osqp

    from acc_controller import NATIVE
    if NATIVE.active:
        # the recording patches StochasticMpc on the class, which the compiled
        # supervisor calls directly: it would record nothing
        sys.exit('run this with ACC_CONTROLLER_NATIVE=0 (the interpreted modules)')

    data = {'note': 'slack: priority solves recorded by scripts/mpc_replay_fixture.py '
                    f'(numpy {np.__version__}, osqp {osqp.__version__})',
            'closed_loop': _closed_loop(60), 'lead_states': _lead_states(150),
            'two_point': _two_point(150)}
    Path(sys.argv[1]).write_text(json.dumps(data) + '\n')


if __name__ == '__main__':
    main()
