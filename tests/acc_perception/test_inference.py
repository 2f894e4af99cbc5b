"""The inference paths: the frozen, forked graph equals the eager ensemble, in fp32 and
in bf16, and the precision is chosen by a fixed rule of hardware and model size."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from acc_perception.backbones import Preset, architectures
from acc_perception.errors import ModelConfigError
from acc_perception.inference import (
    BF16_MIN_GFLOP,
    HeadwayEstimator,
    InferenceOptions,
    choose_path,
    ensemble_gflop,
)
from acc_perception.model import Ensemble

CPU, CUDA = torch.device('cpu'), torch.device('cuda')


def _images(n: int, h: int, w: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return (rng.integers(0, 256, (n, h, w, 3), dtype=np.uint8),
            rng.integers(0, 256, (n, h, w, 3), dtype=np.uint8))


def test_frozen_path_equals_eager_for_every_shape(tiny_checkpoint: object) -> None:
    """Batches of several sizes and image shapes (resized or not): the frozen graph gives
    the eager ensemble's member means and variances, and one graph is kept per shape."""
    fast = HeadwayEstimator(tiny_checkpoint, InferenceOptions())
    eager = HeadwayEstimator(tiny_checkpoint, InferenceOptions(jit=False))
    size = fast.manifest['image_size']
    for n, h, w in ((1, 224, 224), (3, 224, 224), (2, size, size), (1, 120, 160)):
        left, right = _images(n, h, w, seed=n + h)
        m_fast, v_fast = fast.predict_batch(left, right)
        m_eager, v_eager = eager.predict_batch(left, right)
        assert m_fast.shape == (6, n)
        torch.testing.assert_close(m_fast, m_eager, atol=1e-4, rtol=1e-5)
        torch.testing.assert_close(v_fast, v_eager, atol=1e-4, rtol=1e-4)
    assert (3, 224, 224, 3, False) in fast._frozen and not eager._frozen
    assert len(fast._frozen) <= HeadwayEstimator._MAX_FROZEN


def test_folded_estimator_equals_the_unfolded_one(tiny_checkpoint: object) -> None:
    """The default (folded) estimator gives the checkpoint's modules' outputs up to float
    rounding, runs none of its batch norms, and says so in its path."""
    folded = HeadwayEstimator(tiny_checkpoint)
    plain = HeadwayEstimator(tiny_checkpoint, InferenceOptions(fold=False))
    assert folded.path.folded and 'folded' in str(folded.path)
    assert not plain.path.folded and 'folded' not in str(plain.path)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in folded.ensemble.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in plain.ensemble.modules())
    left, right = _images(2, 224, 224, seed=11)
    m_f, v_f = folded.predict_batch(left, right)
    m_p, v_p = plain.predict_batch(left, right)
    torch.testing.assert_close(m_f, m_p, atol=1e-4, rtol=1e-5)
    torch.testing.assert_close(v_f, v_p, atol=1e-5, rtol=1e-4)


def test_frozen_cache_is_bounded_and_warm_up_prepares_the_shape(tiny_checkpoint: object) -> None:
    """Old shapes are dropped beyond the bound; warm_up traces the camera's shape."""
    est = HeadwayEstimator(tiny_checkpoint)
    est.warm_up(224, 224)
    assert list(est._frozen) == [(1, 224, 224, 3, False)]
    for w in (64, 72, 80, 88, 96):
        left, right = _images(1, 64, w, seed=w)
        est.estimate(left[0], right[0])
    assert len(est._frozen) == HeadwayEstimator._MAX_FROZEN
    assert (1, 224, 224, 3, False) not in est._frozen


def test_frozen_bf16_graph_equals_bf16_eager(tiny_checkpoint: object) -> None:
    """bf16 forced (emulated where the CPU has no bf16 units): the frozen bf16 graph,
    traced under autocast, gives what eager autocast gives, within bf16's rounding."""
    fast = HeadwayEstimator(tiny_checkpoint, InferenceOptions(precision='bf16'))
    eager = HeadwayEstimator(tiny_checkpoint, InferenceOptions(precision='bf16', jit=False))
    fast.use_bf16 = eager.use_bf16 = True
    left, right = _images(2, 224, 224, seed=7)
    m_fast, v_fast = fast.predict_batch(left, right)
    m_eager, v_eager = eager.predict_batch(left, right)
    assert (2, 224, 224, 3, True) in fast._frozen
    torch.testing.assert_close(m_fast, m_eager, atol=0.05, rtol=0.01)
    torch.testing.assert_close(v_fast.sqrt(), v_eager.sqrt(), atol=0.05, rtol=0.02)


@pytest.mark.parametrize(('options', 'device', 'gflop', 'native', 'want'), [
    (InferenceOptions(precision='fp32'), CPU, 90.0, True, ('frozen', 'fp32', 'fp32 asked')),
    (InferenceOptions(), CPU, 90.0, False, ('frozen', 'fp32', 'no native bf16')),
    (InferenceOptions(precision='bf16'), CPU, 0.2, False, ('frozen', 'fp32', 'bf16 asked')),
    (InferenceOptions(precision='bf16'), CPU, 0.2, True, ('frozen', 'bf16', 'bf16 asked')),
    (InferenceOptions(), CPU, 0.2, True, ('frozen', 'fp32', 'below the 10')),
    (InferenceOptions(), CPU, 90.0, True, ('frozen', 'bf16', 'auto: 90.0 GFLOP')),
    (InferenceOptions(jit=False), CPU, 90.0, True, ('eager', 'bf16', 'auto')),
    (InferenceOptions(compile=True), CPU, 0.2, True, ('compiled', 'fp32', 'auto')),
    (InferenceOptions(device='cuda'), CUDA, 90.0, True, ('eager', 'bf16', 'CUDA')),
])
def test_path_choice(options: InferenceOptions, device: torch.device, gflop: float,
                     native: bool, want: tuple[str, str, str]) -> None:
    """The rule: fp32 when asked or without native bf16; bf16 when asked on native
    hardware; auto takes bf16 from BF16_MIN_GFLOP per pair on; frozen graphs only on
    the CPU without torch.compile. The model is sized only when the choice needs it."""
    calls: list[int] = []

    def size() -> float:
        calls.append(1)
        return gflop

    path = choose_path(options, device, size, native)
    assert (path.graph, path.precision) == want[:2]
    assert want[2] in path.reason and want[2] in str(path)
    assert bool(calls) == (options.precision == 'auto' and native)


def test_bad_options_are_named() -> None:
    with pytest.raises(ModelConfigError, match='precision must be one of auto, fp32, bf16'):
        InferenceOptions(precision='int4')
    with pytest.raises(ModelConfigError, match='threads'):
        InferenceOptions(threads=-1)


def test_model_size_puts_the_presets_on_either_side_of_the_bf16_rule() -> None:
    """The paper preset at 224 px is far above BF16_MIN_GFLOP, the compact preset far
    below: auto gives the paper's ensemble bf16 and the shipped ones fp32 on any CPU with
    bf16 units (counted by torch's FLOP counter; the paper's ResNet-50 alone is about 8
    GFLOP for two 224 px images)."""
    paper = ensemble_gflop(Ensemble(architectures(Preset.PAPER), 224).eval())
    compact = ensemble_gflop(Ensemble(architectures(Preset.COMPACT), 128).eval())
    assert paper > 5 * BF16_MIN_GFLOP
    assert compact < BF16_MIN_GFLOP / 5


@pytest.mark.skipif(not torch.cuda.is_available(), reason='no CUDA device on this machine')
def test_cuda_path_matches_the_cpu(tiny_checkpoint: object) -> None:
    """``device: cuda``: eager on the GPU, fp32 within float rounding of the CPU's frozen
    graph, and auto takes bf16 there only for a large model (the tiny one stays fp32)."""
    cpu = HeadwayEstimator(tiny_checkpoint, InferenceOptions(precision='fp32'))
    gpu = HeadwayEstimator(tiny_checkpoint, InferenceOptions('cuda', precision='fp32'))
    assert gpu.path.graph == 'eager' and gpu.path.precision == 'fp32'
    left, right = _images(2, 224, 224, seed=3)
    m_cpu, v_cpu = cpu.predict_batch(left, right)
    m_gpu, v_gpu = gpu.predict_batch(left, right)
    torch.testing.assert_close(m_gpu, m_cpu, atol=1e-3, rtol=1e-3)
    torch.testing.assert_close(v_gpu, v_cpu, atol=1e-3, rtol=1e-3)
    assert HeadwayEstimator(tiny_checkpoint, InferenceOptions('cuda')).path.precision == 'fp32'
