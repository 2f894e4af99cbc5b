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
    proc = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'mpc', 'solve'],
                          input=json.dumps(GOOD) + '\n', capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['status'] == 'solved'


CLOSE = {**GOOD, 'headway_prev_mean_m': 5.5, 'headway_mean_m': 4.0, 'speed_mps': 14.0,
         'set_speed_mps': 19.0}


def _cli(*flags: str, line: dict[str, object]) -> dict[str, object]:
    proc = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'mpc', 'solve', *flags],
                          input=json.dumps(line) + '\n', capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_slack_and_prediction_flags() -> None:
    """--slack paper --prediction paper is the published formulation (Prop. 2's variances,
    a moderate brake at 4 m); the defaults (priority, exact) brake at a_min there, report
    the exact variance (5, 13, 25 s^2 against Prop. 2's 3, 7, 17 s^2 for equal variances)
    and the same output keys."""
    paper = _cli('--slack', 'paper', '--prediction', 'paper', line=CLOSE)
    default = _cli(line=CLOSE)
    assert set(paper) == set(default)
    assert [round(v / 0.4, 9) for v in paper['headway_var_m2']] == [3.0, 7.0, 17.0]
    assert [round(v / 0.4, 9) for v in default['headway_var_m2']] == [5.0, 13.0, 25.0]
    assert paper['accel_mps2'][0] > -6.0 + 1e-3
    assert default['accel_mps2'][0] == -6.0
    assert abs(sum(default['slack_m']) - sum(paper['slack_m'])) > 1e-3


def test_filter_prediction_is_refused() -> None:
    """The stateless CLI has no history for the filter: a named error, exit status 2."""
    proc = subprocess.run([sys.executable, '-m', 'acc_bringup.cli', 'mpc', 'solve',
                           '--prediction', 'filter'], input='', capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 2
    assert 'filter' in proc.stderr
