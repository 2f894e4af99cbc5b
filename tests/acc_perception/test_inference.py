"""The inference paths: the frozen, forked graph equals the eager ensemble."""

from __future__ import annotations

import numpy as np
import torch

from acc_perception.inference import HeadwayEstimator, InferenceOptions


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
    assert (3, 224, 224, 3) in fast._frozen and not eager._frozen
    assert len(fast._frozen) <= HeadwayEstimator._MAX_FROZEN


def test_frozen_cache_is_bounded_and_warm_up_prepares_the_shape(tiny_checkpoint: object) -> None:
    """Old shapes are dropped beyond the bound; warm_up traces the camera's shape."""
    est = HeadwayEstimator(tiny_checkpoint)
    est.warm_up(224, 224)
    assert list(est._frozen) == [(1, 224, 224, 3)]
    for w in (64, 72, 80, 88, 96):
        left, right = _images(1, 64, w, seed=w)
        est.estimate(left[0], right[0])
    assert len(est._frozen) == HeadwayEstimator._MAX_FROZEN
    assert (1, 224, 224, 3) not in est._frozen
