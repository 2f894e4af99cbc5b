"""How well the emulated int8 ensemble predicts the native kernels' accuracy.

    .venv/bin/python scripts/int8_emulation_check.py [--out results/bench/int8_emulation.json]
        [--narrow]

``acc bench`` measures int8's accuracy with oneDNN's kernels only where the CPU has
AMX-INT8 or AVX512-VNNI, and emulates it everywhere (``quantize_encoders(...,
emulate=True)``). This script checks the emulation against native figures: it calibrates
each shipped model as the bench did when those were measured (32 rendered pairs of the
renderer's seed 0) and measures the emulated error on the bench's six sample pairs, beside
the native error committed in ``results/bench/bench.json`` (AMX-INT8 Xeon) and
``results/bench/bench_avx512bf16.json`` (AVX512-VNNI Zen 5), and beside the native
kernels of this CPU, which are only trusted where it has those units.

``--narrow`` measures instead the variant that was tried and dropped (README, Benchmarks):
only convolutions and linear layers in int8, each encoder's first convolution and the
depthwise ones in fp32, emulated with 32 and 64 calibration pairs, beside the default
mapping with the same pairs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = {'amx_xeon': ROOT / 'results/bench/bench.json',
             'avx512_vnni_zen5': ROOT / 'results/bench/bench_avx512bf16.json'}
MODELS = (('compact_censored_v2', 'default'), ('compact_censored', 'default'),
          ('compact', 'default'), ('long_range', 'long_range'))
KEY = 'int8_mean_rel_mean_diff'


def narrow_mapping(encoder: Any) -> Any:
    """The dropped variant's FX ``QConfigMapping`` for one encoder (module doc)."""
    from torch import nn
    from torch.ao.quantization import QConfigMapping, get_default_qconfig

    qconfig = get_default_qconfig('onednn')
    mapping = QConfigMapping()
    # the batch norm and the ReLU fuse into the convolution before them, and FX wants
    # every module of a fused group to carry the same configuration
    for kind in (nn.Conv2d, nn.Linear, nn.BatchNorm2d, nn.ReLU):
        mapping = mapping.set_object_type(kind, qconfig)
    convs = [(name, m) for name, m in encoder.named_modules() if isinstance(m, nn.Conv2d)]
    for k, (name, conv) in enumerate(convs):
        if k == 0 or conv.groups > 1:
            mapping = mapping.set_module_name(name, None)
    return mapping


def shipped(name: str, rig: str) -> tuple[Any, Any, Any, Any]:
    """A shipped model's ensemble as trained, the bench's six sample pairs (left, right
    tensors) and the ensemble's fp32 outputs on them."""
    import torch

    from acc_bringup.benchmarks.inference import _pairs
    from acc_perception.checkpoint import load_checkpoint
    from acc_perception.shipped import resolve_checkpoint

    ens = load_checkpoint(resolve_checkpoint(name), map_location='cpu')[0].eval()
    sl, sr = (torch.from_numpy(a.copy()) for a in _pairs(rig, 6, random=False))
    with torch.no_grad():
        return ens, sl, sr, ens(sl, sr)


def narrow(out: Path) -> None:
    """The ``--narrow`` table (module doc), written to ``out``."""
    import torch

    from acc_bringup.benchmarks import machine
    from acc_bringup.benchmarks.inference import _pairs, _rel_error
    from acc_perception.quantize import quantize_encoders

    results: dict[str, Any] = {'machine': machine(), 'models': {}}
    print('| model | calibration pairs | default mapping | narrow |')
    print('|---|---|---|---|')
    for name, rig in MODELS:
        ens, sl, sr, reference = shipped(name, rig)
        with torch.no_grad():
            for count in (32, 64):
                calibration = _pairs(rig, count, random=False, seed=0)
                row = {variant: _rel_error('int8', reference, quantize_encoders(
                           ens, *calibration, emulate=True, mapping_for=mapping)(sl, sr))
                       for variant, mapping in (('default', None), ('narrow', narrow_mapping))}
                results['models'].setdefault(name, {})[str(count)] = row
                print(f'| {name} | {count} | {row["default"][KEY] * 100:.2f} % | '
                      f'{row["narrow"][KEY] * 100:.2f} % |', flush=True)
    out.write_text(json.dumps(results, indent=1) + '\n')
    print(f'wrote {out}')


def committed(name: str) -> dict[str, Any]:
    """The native figures of ``name`` in the committed bench files (absent: not there)."""
    out: dict[str, Any] = {}
    for machine, path in COMMITTED.items():
        entry = json.loads(path.read_text())['sections']['inference'].get(name)
        if isinstance(entry, dict) and KEY in entry:
            out[machine] = {k: v for k, v in entry.items() if k.startswith('int8_')}
    return out


def main() -> None:
    import torch

    from acc_bringup.benchmarks import machine
    from acc_bringup.benchmarks.inference import INT8_CALIBRATION_PAIRS, _pairs, _rel_error
    from acc_perception.quantize import native_int8, quantize_encoders

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', type=Path, default=None,
                        help='JSON output (default results/bench/int8_emulation.json, '
                             'with --narrow results/bench/int8_narrow.json)')
    parser.add_argument('--narrow', action='store_true', help='the dropped variant instead')
    args = parser.parse_args()
    if args.narrow:
        narrow(args.out or ROOT / 'results/bench/int8_narrow.json')
        return
    args.out = args.out or ROOT / 'results/bench/int8_emulation.json'
    results: dict[str, Any] = {'machine': machine(), 'native_int8': native_int8(),
                               'calibration': f'{INT8_CALIBRATION_PAIRS} rendered pairs, seed 0',
                               'models': {}}
    print('| model | emulated | native here | ' + ' | '.join(COMMITTED) + ' |')
    print('|---|---|---|' + '---|' * len(COMMITTED))
    for name, rig in MODELS:
        ens, sl, sr, reference = shipped(name, rig)
        calibration = _pairs(rig, INT8_CALIBRATION_PAIRS, random=False, seed=0)
        with torch.no_grad():
            entry: dict[str, Any] = {
                'emulated': _rel_error('int8', reference, quantize_encoders(
                    ens, *calibration, emulate=True)(sl, sr)),
                'native_here': _rel_error('int8', reference, quantize_encoders(
                    ens, *calibration)(sl, sr)),
                'committed_native': committed(name)}
        results['models'][name] = entry
        cells = [f"{entry['emulated'][KEY] * 100:.2f} %",
                 f"{entry['native_here'][KEY] * 100:.2f} %"
                 + ('' if native_int8() else ' (no int8 units: not trusted)')]
        cells += [f"{entry['committed_native'][m][KEY] * 100:.2f} %"
                  if m in entry['committed_native'] else 'n/a' for m in COMMITTED]
        print(f'| {name} | ' + ' | '.join(cells) + ' |', flush=True)
    args.out.write_text(json.dumps(results, indent=1) + '\n')
    print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
