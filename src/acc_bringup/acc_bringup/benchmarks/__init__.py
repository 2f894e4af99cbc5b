"""``acc bench``: every hot path measured on this machine, with its baseline in the same
run, written as JSON and as ``docs/benchmarks.md``.

Sections (each a module of this package): ``mpc`` (:mod:`.mpc`), ``inference``
(:mod:`.inference`), ``render`` and ``dataset`` (:mod:`.pipeline`), ``training``
(:mod:`.training`), ``bag``, ``dds`` and ``batch`` (:mod:`.pipeline`). Every figure
names the machine it came from: the CPU model and its ISA flags (AVX2, AVX512, AMX), the
torch thread count and the library versions head the JSON and the page. A section that
fails is recorded with its error and the others still run; the command then exits
non-zero. ``--quick`` runs every section smaller (under two minutes on a 2-core CPU; the
paper preset's inference and training, the long-range training and the EventsExecutor
graph run are left out) so a test can check that the output is complete; its figures are
not the ones to quote.
"""

from __future__ import annotations

import json
import os
import platform
import time
import traceback
from collections.abc import Callable
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

SECTIONS = ('mpc', 'inference', 'render', 'dataset', 'training', 'bag', 'dds', 'batch')
"""Every section, in the order they run and appear."""

LIBRARIES = ('torch', 'numpy', 'osqp', 'cvxpy', 'clarabel', 'opencv-python-headless',
             'rosbags', 'drake')
"""The libraries whose versions head the results."""

ISA_FLAGS = ('avx2', 'avx512f', 'avx512_bf16', 'amx_bf16', 'amx_tile', 'amx_int8')


def machine() -> dict[str, Any]:
    """The CPU, its ISA flags, cores, torch threads, Python and library versions."""
    import torch

    from acc_perception.inference import cpu_description

    try:
        text = Path('/proc/cpuinfo').read_text()
        have = next((ln.split(':', 1)[1].split() for ln in text.splitlines()
                     if ln.startswith('flags')), [])
    except OSError:
        have = []
    libs = {}
    for lib in LIBRARIES:
        try:
            libs[lib] = version(lib)
        except PackageNotFoundError:
            libs[lib] = 'not installed'
    return {'cpu': cpu_description(flags=False), 'isa': {f: f in have for f in ISA_FLAGS},
            'cores': os.cpu_count(), 'torch_threads': torch.get_num_threads(),
            'cuda': torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
            'python': platform.python_version(), 'libraries': libs}


def _runners(quick: bool) -> dict[str, Callable[[], dict[str, Any]]]:
    from acc_bringup.benchmarks import inference, mpc, pipeline, training

    return {'mpc': lambda: mpc.run(quick), 'inference': lambda: inference.run(quick),
            'render': lambda: pipeline.bench_render(quick),
            'dataset': lambda: pipeline.bench_dataset(quick),
            'training': lambda: training.run(quick),
            'bag': lambda: pipeline.bench_bag(quick), 'dds': lambda: pipeline.bench_dds(quick),
            'batch': lambda: pipeline.bench_batch(quick)}


def run_benchmarks(*, quick: bool = False, sections: tuple[str, ...] = SECTIONS,
                   progress: Callable[[str], None] = print) -> dict[str, Any]:
    """Run ``sections``; a failing one is recorded as ``{'error': ...}``."""
    runners = _runners(quick)
    out: dict[str, Any] = {'quick': quick, 'machine': machine(),
                           'started': datetime.now(UTC).isoformat(timespec='seconds'),
                           'sections': {}}
    for name in sections:
        progress(f'[acc bench] {name} ...')
        t0 = time.perf_counter()
        try:
            result = runners[name]()
        except Exception as exc:     # recorded, and the other sections still run
            result = {'error': f'{type(exc).__name__}: {exc}',
                      'traceback': traceback.format_exc(limit=5)}
        result['section_wall_s'] = time.perf_counter() - t0
        out['sections'][name] = result
        progress(f'[acc bench] {name}: {result["section_wall_s"]:.1f} s'
                 + (f' FAILED ({result["error"]})' if 'error' in result else ''))
    return out


def merge(old: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    """``new``'s sections over ``old``'s (``--only`` reruns some sections): the other
    sections are kept, in :data:`SECTIONS` order, where both runs are of the same kind
    (quick or not) on the same CPU; otherwise only ``new``.

    The merged run's ``started`` is the newest; ``merged_from`` keeps the older start."""
    same = (old.get('quick') == new['quick']
            and old.get('machine', {}).get('cpu') == new['machine']['cpu']
            and old.get('machine', {}).get('isa') == new['machine']['isa'])
    if not same:
        return new
    sections = {**old.get('sections', {}), **new['sections']}
    out = dict(new)
    out['sections'] = {k: sections[k] for k in SECTIONS if k in sections}
    out['merged_from'] = old.get('merged_from', old.get('started'))
    return out


def write_outputs(results: dict[str, Any], json_path: Path | None,
                  docs_path: Path | None) -> None:
    """The JSON and the Markdown page (:func:`acc_bringup.benchmarks.markdown.page`)."""
    from acc_bringup.benchmarks.markdown import page

    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(results, indent=2, sort_keys=True))
    if docs_path is not None:
        docs_path.parent.mkdir(parents=True, exist_ok=True)
        docs_path.write_text(page(results))


def register(sub: Any) -> None:
    """Add ``acc bench``."""
    p = sub.add_parser('bench', help='measure every hot path on this machine',
                       description=__doc__.split('\n\n')[0] if __doc__ else None)
    p.add_argument('--quick', action='store_true',
                   help='every section smaller (under 2 minutes; for tests, not for quoting)')
    p.add_argument('--out', type=Path, default=Path('results/bench/bench.json'),
                   help='JSON output (default results/bench/bench.json)')
    p.add_argument('--docs', type=Path, default=Path('docs/benchmarks.md'),
                   help='Markdown page to regenerate (default docs/benchmarks.md)')
    p.add_argument('--only', default=','.join(SECTIONS),
                   help=f'comma-separated sections (default all: {",".join(SECTIONS)}); '
                        'the other sections of an existing --out of the same CPU are kept')
    p.set_defaults(func=bench_cli)


def bench_cli(args: Any) -> int:
    """Entry of ``acc bench``."""
    from acc_bringup.errors import BringupError

    sections = tuple(s for s in args.only.split(',') if s)
    unknown = [s for s in sections if s not in SECTIONS]
    if unknown or not sections:
        raise BringupError(f'unknown section(s) {", ".join(unknown) or "(none)"}; known: '
                           f'{", ".join(SECTIONS)}')
    results = run_benchmarks(quick=args.quick, sections=sections)
    if set(sections) != set(SECTIONS) and args.out.exists():
        results = merge(json.loads(args.out.read_text()), results)
    write_outputs(results, args.out, args.docs)
    print(f'[acc bench] wrote {args.out} and {args.docs}')
    failed = [k for k, v in results['sections'].items() if 'error' in v]
    return 1 if failed else 0
