"""Wall time of ``acc batch`` for one controller and condition on N generated cases.

    .venv/bin/python bench/bench_batch.py [--cases 56] [--source wltc] [--workers 2]
        [--json results/bench/batch.json]

The issue's target: 56 cases x one controller x one condition in at most 10 minutes on a
2-core CPU with the shipped compact ensemble. It times the whole command (worker start,
model loading, simulation, metrics and plots) into a fresh folder, without bags, and
reports the simulated seconds per wall second as well.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from acc_bringup.batch import BatchSpec, generate_cases, run_batch
from acc_perception.inference import cpu_description


def main() -> int:
    """Run the batch once and report its wall time."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--cases', type=int, default=56)
    ap.add_argument('--source', default='wltc')
    ap.add_argument('--controller', default='safe')
    ap.add_argument('--condition', default='in_distribution')
    ap.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    ap.add_argument('--json', type=Path)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        t0 = time.perf_counter()
        files, label = generate_cases(out, count=a.cases, source=a.source, seed=1,
                                      duration_s=30.0)
        spec = BatchSpec(tuple(files), (a.controller,), (a.condition,), source=label,
                         keep_bags=False)
        results = run_batch(spec, out, workers=a.workers)
        wall = time.perf_counter() - t0
    sim_s = sum(r['frames'] for r in results['cases']) * 0.1
    report = {'cpu': cpu_description(), 'cores': os.cpu_count(), 'workers': a.workers,
              'threads_per_worker': 1, 'cases': a.cases, 'source': label,
              'controller': a.controller, 'condition': a.condition,
              'wall_s': wall, 'target_s': 600.0, 'simulated_s': sim_s,
              'simulated_per_wall': sim_s / wall,
              'mean_job_wall_s': sum(r['wall_s'] for r in results['cases']) / a.cases}
    print(json.dumps(report, indent=1))
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
