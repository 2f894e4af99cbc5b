"""Rewrite the measured blocks of README.md from the result files (never by hand).

    .venv/bin/python scripts/update_readme.py

Blocks: <!-- perception:start/end --> from results/perception/metrics.json,
<!-- censored:start/end --> from results/perception_censored/metrics.json,
<!-- censored_v2:start/end --> from results/perception_censored_v2/metrics.json,
<!-- long_range:start/end --> from results/perception_long_range/metrics.json,
<!-- cases:start/end --> from results/RESULTS.md, <!-- batch:start/end --> from
results/batch_*/results.json and results.md, <!-- bench:start/end --> from
results/bench/bench.json (``acc bench``), <!-- bench_avx2:start/end --> from
results/bench/bench_avx2.json (the same on an AVX2-only CPU),
<!-- bench_avx2_single_call:start/end --> from results/bench/bench_avx2_single_call.json
(one full call there, its targets),
<!-- bench_avx2_training:start/end --> from results/bench/bench_avx2_training.json (the
training section there),
<!-- bench_avx512bf16:start/end --> from results/bench/bench_avx512bf16.json (on a CPU
with AVX512-BF16 but no AMX), <!-- bench_avx512bf16_training:start/end --> from the same
file (its training section, where bf16 is native).
"""

from __future__ import annotations

import functools
import json
import re
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _model_rows(m: dict) -> list[str]:
    """Per-bin, censored-frame and member rows of one ``acc evaluate`` metrics file."""
    e = m['ensemble']
    rows = ['| distance | samples | RMSE [m] | RMSE / distance | mean sigma [m] | NLL '
            '| inside 1 sigma | inside 2 sigma | inside 3 sigma |',
            '|---|---|---|---|---|---|---|---|---|']
    bins = sorted((k for k in e if k != 'overall'), key=lambda k: float(k.split('-')[0]))
    for key in [*bins, 'overall']:
        b = e[key]
        rows.append(f'| {key} | {b["count"]} | {b["rmse_m"]:.3f} | {b["rel_rmse"]:.1%} | '
                    f'{b["mean_sigma_m"]:.3f} | {b["nll"]:.3f} | {b["coverage_1sigma"]:.3f} | '
                    f'{b["coverage_2sigma"]:.3f} | {b["coverage_3sigma"]:.3f} |')
    r_m = m.get('model_range_m', 25.0)
    rows += ['', f'| frames (R = {r_m:g} m) | samples | P(d > R) >= 0.9 | mean sigma [m] '
             '| sigma / last bin\'s | truth inside 3 sigma | read as in range / beyond / no '
             'lead |', '|---|---|---|---|---|---|---|']
    for name in ('beyond_range', 'no_lead'):
        r = m.get(name, {})
        if not r.get('count'):
            continue
        read = r['read_as']
        lo_hi = r.get('true_range_m')
        label = (f'lead at {lo_hi[0]:.0f}-{lo_hi[1]:.0f} m' if lo_hi else 'no lead')
        cover = f'{r["coverage_3sigma"]:.3f}' if 'coverage_3sigma' in r else '-'
        rows.append(f'| {label} | {r["count"]} | {r["share_p_beyond_ge_0.9"]:.3f} | '
                    f'{r["mean_sigma_m"]:.2f} | {r["sigma_ratio_to_last_bin"]:.1f}x | {cover} | '
                    f'{read["in_range"]:.3f} / {read["beyond_range"]:.3f} / '
                    f'{read["no_lead"]:.3f} |')
    if 'in_range_read_as' in m:
        read = m['in_range_read_as']
        rows.append(f'| lead in range | {e["overall"]["count"]} | | | | | {read["in_range"]:.3f} '
                    f'/ {read["beyond_range"]:.3f} / {read["no_lead"]:.3f} |')
    rows += ['', '| member | RMSE [m] | mean sigma [m] | NLL | inside 1 sigma | inside 2 sigma |',
             '|---|---|---|---|---|---|']
    for name, mm in m['members'].items():
        b = mm['overall']
        rows.append(f'| {name} | {b["rmse_m"]:.3f} | {b["mean_sigma_m"]:.3f} | {b["nll"]:.3f} | '
                    f'{b["coverage_1sigma"]:.3f} | {b["coverage_2sigma"]:.3f} |')
    if 'ood' in m:
        o = m['ood']['ensemble']['overall']
        read = m['ood'].get('in_range_read_as')
        rows += ['', f'Out of distribution (firetruck, HardRainSunset, same distances): RMSE '
                 f'{o["rmse_m"]:.2f} m, mean sigma {o["mean_sigma_m"]:.2f} m = '
                 f'**{m["ood_sigma_ratio"]:.1f}x** the in-distribution value, inside 1/2 sigma '
                 f'{o["coverage_1sigma"]:.2f}/{o["coverage_2sigma"]:.2f}'
                 + (f'; read as in range / beyond / no lead {read["in_range"]:.3f} / '
                    f'{read["beyond_range"]:.3f} / {read["no_lead"]:.3f}' if read else '')
                 + '.']
    return rows


MODEL_BLOCKS = {'perception': 'results/perception', 'censored': 'results/perception_censored',
                'censored_v2': 'results/perception_censored_v2',
                'long_range': 'results/perception_long_range'}
"""README block -> the folder of the ``acc evaluate`` metrics.json it shows."""


def model_block(folder: str) -> str:
    """The rows of :func:`_model_rows` for ``folder``/metrics.json."""
    return '\n'.join(_model_rows(json.loads((ROOT / folder / 'metrics.json').read_text())))


def _bench(result: str, page: str, command: str, *,
           sections: tuple[str, ...] = ('mpc', 'inference'), targets: bool = True) -> str:
    """The targets (unless not ``targets``) and the ``sections``' tables of one
    ``acc bench`` result file (the whole page is ``page``)."""
    from acc_bringup.benchmarks.markdown import rerun_note, section, targets_table

    r = json.loads((ROOT / result).read_text())
    m = r['machine']
    isa = ', '.join(k for k, v in m['isa'].items() if v) or 'no AVX2'
    rerun = rerun_note(r)
    out = [f'Measured by `{command}` ({r["started"]}{"; " + rerun if rerun else ""}) on '
           f'{m["cpu"]} ({isa}), '
           f'{m["cores"]} cores, {m["torch_threads"]} torch threads; every section, the '
           f'machine and the library versions: [{page}]({page}), JSON: `{result}`.', '']
    if targets:
        out += targets_table(r)
    for name in sections:
        if name in r['sections']:
            out += section(name, r['sections'][name])
    return '\n'.join(out).rstrip()


def bench_block() -> str:
    """``make bench``'s results (docs/benchmarks.md)."""
    return _bench('results/bench/bench.json', 'docs/benchmarks.md', 'make bench')


def bench_avx2_block() -> str:
    """The same benchmark on an AVX2-only CPU (docs/benchmarks_avx2.md)."""
    return _bench('results/bench/bench_avx2.json', 'docs/benchmarks_avx2.md',
                  'acc bench --out results/bench/bench_avx2.json --docs docs/benchmarks_avx2.md')


def bench_avx2_single_call_block() -> str:
    """One full ``acc bench`` call on an AVX2-only CPU, every section in that call (its
    targets; docs/benchmarks_avx2_single_call.md)."""
    return _bench('results/bench/bench_avx2_single_call.json',
                  'docs/benchmarks_avx2_single_call.md',
                  'acc bench --out results/bench/bench_avx2_single_call.json '
                  '--docs docs/benchmarks_avx2_single_call.md', sections=())


def bench_avx2_training_block() -> str:
    """The training section on an AVX2-only CPU (docs/benchmarks_avx2_training.md)."""
    return _bench('results/bench/bench_avx2_training.json',
                  'docs/benchmarks_avx2_training.md',
                  'acc bench --only training --out results/bench/bench_avx2_training.json '
                  '--docs docs/benchmarks_avx2_training.md', sections=('training',))


AVX512BF16 = ('results/bench/bench_avx512bf16.json', 'docs/benchmarks_avx512bf16.md',
              'bash scripts/bench_by_section.sh results/bench/bench_avx512bf16.json '
              'docs/benchmarks_avx512bf16.md')
"""The run on a CPU with AVX512-BF16 and no AMX: its result, page and command."""


def bench_avx512bf16_block() -> str:
    """The same benchmark on a CPU with AVX512-BF16 and no AMX
    (docs/benchmarks_avx512bf16.md)."""
    return _bench(*AVX512BF16)


def bench_avx512bf16_training_block() -> str:
    """The training section of that run: fp32 and native bf16 side by side."""
    return _bench(*AVX512BF16, sections=('training',), targets=False)


def cases_block() -> str:
    return (ROOT / 'results/RESULTS.md').read_text().strip()


BATCHES = (('wltc', 'WLTC class 3b windows (real-world driving data)'),
           ('synthetic', 'synthetic traces (the recalibrated generator)'))


def batch_block() -> str:
    out = []
    for source, title in BATCHES:
        folder = ROOT / f'results/batch_{source}'
        if not (folder / 'results.json').exists():
            continue
        r = json.loads((folder / 'results.json').read_text())
        b = r['batch']
        cpu = b.get('cpu', 'this 2-core machine')
        worker_s = sum(a['wall_s_total'] for a in r['aggregate'].values())
        out += [f'**{title}**: `acc batch --cases {b["cases"]} --source {source} --seed '
                f'{b.get("seed", 1)} --workers {b["workers"]} --out results/batch_{source}` '
                f'({len(r["cases"])} closed-loop runs of {b.get("duration_s", 30):g} s: '
                f'{worker_s / 60:.0f} min of worker time, about '
                f'{worker_s / b["workers"] / 60:.0f} min of wall time with {b["workers"]} '
                f'workers of {b["threads_per_worker"]} thread on {cpu}; '
                f'`results/batch_{source}/`: results.json, results.md, fig8_*.png)', '',
                (folder / 'results.md').read_text().strip(), '']
    return '\n'.join(out).strip()


def main() -> int:
    text = (ROOT / 'README.md').read_text()
    blocks: dict[str, Callable[[], str]] = {
        **{name: functools.partial(model_block, folder) for name, folder in MODEL_BLOCKS.items()},
        'bench': bench_block, 'bench_avx2': bench_avx2_block,
              'bench_avx2_single_call': bench_avx2_single_call_block,
              'bench_avx2_training': bench_avx2_training_block,
              'bench_avx512bf16': bench_avx512bf16_block,
              'bench_avx512bf16_training': bench_avx512bf16_training_block,
              'cases': cases_block, 'batch': batch_block}
    for name, fn in blocks.items():
        try:
            body = fn()
        except FileNotFoundError:
            continue
        text = re.sub(rf'(<!-- {name}:start -->\n).*?(\n<!-- {name}:end -->)',
                      lambda mt: mt.group(1) + body + mt.group(2), text, flags=re.S)
    (ROOT / 'README.md').write_text(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
