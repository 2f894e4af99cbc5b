"""Is lockstep over DDS deterministic under load? N DDS runs against one in-process run.

Runs ``acc run --scenario SCENARIO --in-process`` once and ``acc run`` over DDS N times
(each on its own ROS domain) while LOAD busy-loop processes compete for the CPU, and
compares every DDS run's commands and trajectory (true gap, ego speed per frame) with
the in-process run. Prints one JSON line per run and a summary; exits non-zero if any
run failed or differed by more than the tolerance.

    .venv/bin/python bench/check_lockstep.py --runs 5 --load 2 --json results/bench/lockstep.json
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from acc_msgs_py import contract
from acc_msgs_py.bag import read_messages
from acc_perception.inference import cpu_description

ACC = [sys.executable, '-m', 'acc_bringup.cli']


def _spin(stop: mp.synchronize.Event) -> None:  # type: ignore[name-defined]
    while not stop.is_set():
        pass


def _series(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    cmds = np.array([(s, float(m.accel.linear.x))
                     for _t, s, m in read_messages(bag, [contract.ACCEL_CMD.name])])
    gaps = {s: float(m.range) for _t, s, m in read_messages(bag, [contract.GT_HEADWAY.name])}
    speeds = {s: float(m.twist.twist.linear.x)
              for _t, s, m in read_messages(bag, [contract.EGO_ODOM.name])}
    traj = np.array([(s, gaps[s], speeds.get(s, np.nan)) for s in sorted(gaps)])
    return cmds, traj


def _run(args: list[str], env: dict[str, str]) -> tuple[int, float, str]:
    t0 = time.monotonic()
    proc = subprocess.run([*ACC, 'run', *args], env=env, capture_output=True, text=True,
                          timeout=900, check=False)
    return proc.returncode, time.monotonic() - t0, proc.stdout[-2000:] + proc.stderr[-2000:]


def main() -> int:
    """Run the check."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--runs', type=int, default=5)
    p.add_argument('--load', type=int, default=2, help='busy-loop processes meanwhile')
    p.add_argument('--scenario', default='short')
    p.add_argument('--tolerance', type=float, default=1e-6)
    p.add_argument('--json', type=Path)
    a = p.parse_args()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        rc, wall, log = _run(['--scenario', a.scenario, '--in-process', '--out',
                              str(root / 'ip')], env)
        if rc != 0:
            print(log)
            return 1
        ref_cmds, ref_traj = _series(root / 'ip' / 'bag')
        stop = mp.Event()
        hogs = [mp.Process(target=_spin, args=(stop,), daemon=True) for _ in range(a.load)]
        for h in hogs:
            h.start()
        try:
            for k in range(a.runs):
                out = root / f'dds{k}'
                rc, wall, log = _run(['--scenario', a.scenario, '--out', str(out)],
                                     dict(env, ACC_RUN_DOMAIN_ID=str(150 + k)))
                row: dict[str, object] = {'run': k, 'exit': rc, 'wall_s': round(wall, 1)}
                if rc == 0:
                    cmds, traj = _series(out / 'bag')
                    same_shape = cmds.shape == ref_cmds.shape and traj.shape == ref_traj.shape
                    row['same_stamps'] = bool(same_shape and np.array_equal(
                        cmds[:, 0], ref_cmds[:, 0]) and np.array_equal(traj[:, 0],
                                                                         ref_traj[:, 0]))
                    if same_shape:
                        row['max_command_diff_mps2'] = float(np.max(np.abs(cmds - ref_cmds)))
                        row['max_gap_diff_m'] = float(np.max(np.abs(traj[:, 1] - ref_traj[:, 1])))
                        row['max_speed_diff_mps'] = float(
                            np.max(np.abs(traj[:, 2] - ref_traj[:, 2])))
                else:
                    row['log_tail'] = log[-600:]
                rows.append(row)
                print(json.dumps(row), flush=True)
        finally:
            stop.set()
            for h in hogs:
                h.join(timeout=5)
    ok = [r for r in rows if r['exit'] == 0 and r.get('same_stamps')
          and max(float(r.get('max_command_diff_mps2', 1)), float(r.get('max_gap_diff_m', 1)),
                  float(r.get('max_speed_diff_mps', 1))) <= a.tolerance]
    summary = {'scenario': a.scenario, 'runs': a.runs, 'load_processes': a.load,
               'identical_runs': len(ok), 'tolerance': a.tolerance,
               'cpu': cpu_description(flags=False), 'rows': rows}
    print(json.dumps({k: v for k, v in summary.items() if k != 'rows'}))
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(summary, indent=2))
    return 0 if len(ok) == a.runs else 1


if __name__ == '__main__':
    sys.exit(main())
