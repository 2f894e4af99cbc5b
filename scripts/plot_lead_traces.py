"""Statistics and histogram of the batch's lead sources (docs/lead_traces.png/.json).

    .venv/bin/python scripts/plot_lead_traces.py

The 56 traces of 30 s that ``acc batch --cases 56 --seed 1`` draws from ``synthetic`` and
from ``wltc``, their acceleration histogram on a log scale with the +-2 m/s^2 band the
paper's Fig. 6a shows naturalistic highway traffic concentrated in, and the statistics of
:func:`acc_sim.profiles.trace_statistics`.
"""

from __future__ import annotations

import json
from pathlib import Path

from acc_bringup.batch import lead_traces, plot_lead_traces
from acc_sim.profiles import trace_statistics

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    groups = {}
    stats = {}
    for source in ('synthetic', 'wltc'):
        traces, label = lead_traces(56, source=source, seed=1, duration_s=30.0)
        groups[label] = traces
        stats[source] = {'label': label, **trace_statistics(traces)._asdict()}
    plot_lead_traces(groups, ROOT / 'docs' / 'lead_traces.png')
    (ROOT / 'docs' / 'lead_traces.json').write_text(json.dumps(stats, indent=1))
    print(json.dumps(stats, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
