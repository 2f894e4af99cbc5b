"""int8 encoders (acc_perception.quantize): a copy of the ensemble with the same outputs'
shapes, finite and near fp32; the original untouched; a bad calibration set refused; the
emulated form rounds to int8 in fp32 arithmetic, and matches the native kernels where the
CPU has int8 units."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from acc_perception.checkpoint import load_checkpoint
from acc_perception.model import Ensemble
from acc_perception.quantize import native_int8, quantize_encoders


def _ensemble(checkpoint: Path) -> Ensemble:
    """The checkpoint's ensemble as trained (quantization works on its modules)."""
    return load_checkpoint(checkpoint, map_location='cpu')[0].eval()


def test_int8_encoders_track_fp32(tiny_checkpoint: Path) -> None:
    ens = _ensemble(tiny_checkpoint)
    rng = np.random.default_rng(4)
    left = rng.integers(0, 256, (8, 96, 96, 3), dtype=np.uint8)
    right = rng.integers(0, 256, (8, 96, 96, 3), dtype=np.uint8)
    before = {k: v.clone() for k, v in ens.state_dict().items()}
    q = quantize_encoders(ens, left, right, batch=4)
    with torch.no_grad():
        m32, v32 = ens(torch.from_numpy(left[:3]), torch.from_numpy(right[:3]))
        m8, v8 = q(torch.from_numpy(left[:3]), torch.from_numpy(right[:3]))
    assert m8.shape == m32.shape and v8.shape == v32.shape
    assert torch.isfinite(m8).all() and (v8 > 0).all()
    # near fp32 (the tiny model's outputs sit near the target mean, so relative error
    # is small whatever the quantization does to the encoder; a broken graph is not)
    assert float(((m8 - m32).abs() / m32.abs()).max()) < 0.05
    assert all(torch.equal(before[k], v) for k, v in ens.state_dict().items())
    assert type(q.members[0].encoder).__name__ == 'GraphModule'


def test_bad_calibration_is_refused(tiny_checkpoint: Path) -> None:
    ens = _ensemble(tiny_checkpoint)
    empty = np.zeros((0, 96, 96, 3), np.uint8)
    with pytest.raises(ValueError, match='calibration'):
        quantize_encoders(ens, empty, empty)
    with pytest.raises(ValueError, match='calibration'):
        quantize_encoders(ens, np.zeros((2, 96, 96, 3), np.uint8),
                          np.zeros((3, 96, 96, 3), np.uint8))


def test_native_int8_reads_cpuinfo() -> None:
    flags = Path('/proc/cpuinfo').read_text().split()
    assert native_int8() == ('amx_int8' in flags or 'avx512_vnni' in flags)


def _calibrated(checkpoint: Path, emulate: bool) -> tuple[Ensemble, Ensemble, np.ndarray,
                                                         np.ndarray]:
    ens = _ensemble(checkpoint)
    rng = np.random.default_rng(5)
    left = rng.integers(0, 256, (8, 96, 96, 3), dtype=np.uint8)
    right = rng.integers(0, 256, (8, 96, 96, 3), dtype=np.uint8)
    return ens, quantize_encoders(ens, left, right, batch=4, emulate=emulate), left, right


def _embeddings(ens: Ensemble, left: np.ndarray, right: np.ndarray) -> list[torch.Tensor]:
    """Every member's encoder output for the pairs: the tiny model's heads map nearly any
    features to the training set's mean distance, so the features are what int8 moves."""
    with torch.no_grad():
        x = ens.preprocess(torch.cat([torch.from_numpy(left), torch.from_numpy(right)], 0))
        return [m.encoder(x.contiguous()) for m in ens.members]


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).norm() / b.norm())


def test_emulated_int8_rounds_in_fp32(tiny_checkpoint: Path) -> None:
    ens, q, left, right = _calibrated(tiny_checkpoint, emulate=True)
    encoder = q.members[0].encoder
    # the reference form: fp32 modules between quantize / dequantize steps, no int8 kernel
    assert not [m for m in encoder.modules() if 'quantized' in type(m).__module__
                and 'reference' not in type(m).__module__]
    ops = {str(n.target) for n in encoder.graph.nodes}
    assert any('quantize_per_tensor' in op for op in ops)
    assert any('dequantize' in op for op in ops)
    # rounded to the int8 grid: every member's features move, by what 8 bits allow
    # (0.5-3.3 % measured; wrong ranges clip or coarsen them far more)
    for fp32, emulated in zip(_embeddings(ens, left[:3], right[:3]),
                              _embeddings(q, left[:3], right[:3]), strict=True):
        assert 1e-4 < _rel(emulated, fp32) < 0.1
    with torch.no_grad():
        m8, v8 = q(torch.from_numpy(left[:3]), torch.from_numpy(right[:3]))
    assert torch.isfinite(m8).all() and (v8 > 0).all()


@pytest.mark.skipif(not native_int8(), reason='the native int8 kernels are only trusted on '
                    'CPUs with AMX-INT8 or AVX512-VNNI (acc_perception.quantize)')
def test_emulation_matches_native_int8(tiny_checkpoint: Path) -> None:
    """On int8 hardware the native kernels' features stay within twice the emulation's
    own distance from fp32. Kernels that do not saturate need not match the emulation
    bit for bit: on the AVX2 Zen 3 with 7-bit activations, which cannot saturate there,
    three members matched exactly and the others lay 0.15-1.2 times that distance away.
    With 8-bit activations and no VNNI (where this is skipped) every member lay 3-17
    times away, so the test fails there."""
    ens, native, left, right = _calibrated(tiny_checkpoint, emulate=False)
    _, emulated, _, _ = _calibrated(tiny_checkpoint, emulate=True)
    for fp32, nat, emu in zip(_embeddings(ens, left[:3], right[:3]),
                              _embeddings(native, left[:3], right[:3]),
                              _embeddings(emulated, left[:3], right[:3]), strict=True):
        assert _rel(nat, emu) < 2 * _rel(emu, fp32)
