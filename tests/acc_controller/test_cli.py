"""``acc mpc solve`` on valid and malformed lines."""

from __future__ import annotations

import io
import json
import subprocess
import sys

from acc_controller.cli import run_stream

GOOD = {'headway_prev_mean_m': 31.0, 'headway_prev_var_m2': 0.4, 'headway_mean_m': 30.0,
        'headway_var_m2': 0.4, 'accel_prev_mps2': 0.0, 'speed_mps': 20.0, 'set_speed_mps': 20.0}


def test_stream_goes_on_after_errors() -> None:
    """Malformed lines get error objects naming the problem; later lines still solve."""
    lines = [json.dumps(GOOD), 'not json', json.dumps([1]), json.dumps({**GOOD, 'speed_mps': 'x'}),
             json.dumps({**GOOD, 'bogus': 1}), json.dumps({**GOOD, 'params': {'r1': -1}}),
             json.dumps({**GOOD, 'params': {'horizon_steps': 2, 'epsilon': [0.2, 0.3]}})]
    out = io.StringIO()
    assert run_stream(io.StringIO('\n'.join(lines) + '\n'), out) == 1
    rows = [json.loads(x) for x in out.getvalue().splitlines()]
    assert len(rows) == len(lines)
    assert rows[0]['status'] == 'solved' and len(rows[0]['accel_mps2']) == 3
    assert 'invalid JSON' in rows[1]['error']
    assert 'object' in rows[2]['error']
    assert 'speed_mps' in rows[3]['error']
    assert 'bogus' in rows[4]['error']
    assert 'r1' in rows[5]['error']
    assert rows[6]['status'] == 'solved' and len(rows[6]['slack_m']) == 2
    assert set(rows[0]) == {'status', 'accel_mps2', 'slack_m', 'speed_mps', 'headway_mean_m',
                            'headway_var_m2', 'rel_speed_mean_mps', 'cost', 'solve_time_us',
                            'rel_speed_now_mps'}
    # p'_k = (p_k - p_{k-1}) / Dt - a_{k-1} Dt / 2 = (30 - 31) / 1 - 0
    assert abs(rows[0]['rel_speed_now_mps'] - (-1.0)) < 1e-12


def test_acc_command_end_to_end() -> None:
    """The installed ``acc mpc solve`` reads stdin and writes JSON lines."""
    proc = subprocess.run([sys.executable, '-m', 'acc_msgs_py.cli', 'mpc', 'solve'],
                          input=json.dumps(GOOD) + '\n', capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['status'] == 'solved'
