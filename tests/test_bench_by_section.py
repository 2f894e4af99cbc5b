"""scripts/bench_by_section.sh: one `acc bench` call per section, resumable after a cut.

A stand-in for `acc bench` (its command line and its merge into --out) records each call,
so the script's order, skipping, failure handling and fresh start are checked without
running a benchmark."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

from acc_bringup.benchmarks import SECTIONS

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'scripts' / 'bench_by_section.sh'

FAKE_ACC = '''#!/usr/bin/env python3
import json, os, sys
from pathlib import Path
args = sys.argv[1:]
assert args[0] == 'bench' and args[1] == '--only', args
section, out = args[2], Path(args[4])
with open(os.environ['CALLS'], 'a') as f:
    f.write(section + '\\n')
old = json.loads(out.read_text()) if out.exists() else {'sections': {}}
entry = {'error': 'boom'} if section == os.environ.get('FAIL') else {'figure': 1}
old['sections'][section] = entry
out.write_text(json.dumps(old))
sys.exit(1 if any('error' in v for v in old['sections'].values()) else 0)
'''


def _run(tmp: Path, *sections: str, fail: str = '') -> tuple[int, list[str]]:
    acc = tmp / 'acc'
    if not acc.exists():
        acc.write_text(FAKE_ACC)
        acc.chmod(acc.stat().st_mode | stat.S_IEXEC)
    calls = tmp / 'calls.txt'
    calls.write_text('')
    env = {**os.environ, 'ACC': str(acc), 'PY': sys.executable, 'CALLS': str(calls),
           'FAIL': fail}
    p = subprocess.run(['bash', str(SCRIPT), str(tmp / 'out.json'), str(tmp / 'out.md'),
                        *sections], env=env, capture_output=True, text=True, timeout=60)
    return p.returncode, calls.read_text().split()


def test_each_section_once_then_the_marks_go(tmp_path: Path) -> None:
    rc, calls = _run(tmp_path, 'mpc', 'inference')
    assert rc == 0 and calls == ['mpc', 'inference']
    assert set(json.loads((tmp_path / 'out.json').read_text())['sections']) == {
        'mpc', 'inference'}
    assert not (tmp_path / 'out.json.done').exists()


def test_a_failed_section_is_retried_and_the_done_ones_skipped(tmp_path: Path) -> None:
    rc, calls = _run(tmp_path, 'mpc', 'inference', 'dds', fail='inference')
    # acc bench's own status is 1 from the failed section on; the sections after it
    # still count as done by their own entries
    assert rc == 1 and calls == ['mpc', 'inference', 'dds']
    assert sorted(p.name for p in (tmp_path / 'out.json.done').iterdir()) == ['dds', 'mpc']
    rc, calls = _run(tmp_path, 'mpc', 'inference', 'dds')
    assert rc == 0 and calls == ['inference']
    assert json.loads((tmp_path / 'out.json').read_text())['sections']['inference'] == {
        'figure': 1}


def test_a_fresh_run_moves_an_earlier_result_aside(tmp_path: Path) -> None:
    earlier = {'sections': {'batch': {'figure': 0}}}
    (tmp_path / 'out.json').write_text(json.dumps(earlier))
    rc, calls = _run(tmp_path, 'mpc')
    assert rc == 0 and calls == ['mpc']
    assert json.loads((tmp_path / 'out.json').read_text())['sections'] == {
        'mpc': {'figure': 1}}
    assert json.loads((tmp_path / 'out.json.old').read_text()) == earlier


def test_no_sections_named_runs_every_section_in_the_benchs_order(tmp_path: Path) -> None:
    rc, calls = _run(tmp_path)
    assert rc == 0 and calls == list(SECTIONS)
