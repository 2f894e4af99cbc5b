"""The shipped default ensemble: it loads, says how it was made, and bf16 stays close."""

from __future__ import annotations

import numpy as np
import torch

from acc_perception.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
from acc_perception.inference import HeadwayEstimator, InferenceOptions
from acc_perception.model import mixture
from acc_sim.render import SceneState, StereoRenderer


def _pairs(n: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    renderer = StereoRenderer()
    rng = np.random.default_rng(123)
    d = np.linspace(2.0, 24.0, n)
    pairs = [renderer.render(SceneState(float(x), 0.1, float(x)), rng) for x in d]
    return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs]), d


def test_shipped_checkpoint_is_complete() -> None:
    """It is the compact preset, trained on simulator data, with its metrics recorded."""
    ens, manifest = load_checkpoint(DEFAULT_CHECKPOINT)
    assert manifest['preset'] == 'compact' and len(ens.members) == 6
    settings = manifest['dataset']['settings']
    assert (settings['vehicle'], settings['weather']) == ('sedan', 'ClearNoon')
    assert manifest['dataset']['count'] == 20706
    assert sum(f.stat().st_size for f in DEFAULT_CHECKPOINT.iterdir()) < 50 * 2 ** 20


def test_shipped_model_estimates_rendered_headways() -> None:
    """On fresh renders the ensemble is within a few metres and reports positive variance."""
    left, right, d = _pairs()
    est = HeadwayEstimator()
    means, variances = est.predict_batch(left, right)
    mix = mixture(means, variances)
    assert torch.all(mix.var_m2 > 0)
    assert float(torch.sqrt(torch.mean((mix.mean_m - torch.from_numpy(d).float()) ** 2))) < 2.0


def test_bf16_autocast_within_one_percent() -> None:
    """bf16 autocast (forced here, even without native bf16) keeps every member's mean and
    sigma, and the mixture mean, within 1 % of fp32 on average. The mixture sigma moves
    more (measured 3 %): its epistemic part is the spread of member means that agree to a
    few centimetres, so bf16's rounding of the means shows up there; README says so."""
    left, right, _d = _pairs()
    fp32 = HeadwayEstimator()
    bf16 = HeadwayEstimator(options=InferenceOptions(bf16=True))
    bf16.use_bf16 = True
    m32, v32 = fp32.predict_batch(left, right)
    m16, v16 = bf16.predict_batch(left, right)
    assert torch.all(torch.mean(torch.abs(m16 - m32) / m32, 1) < 0.01)
    assert torch.all(torch.mean(torch.abs(v16.sqrt() - v32.sqrt()) / v32.sqrt(), 1) < 0.01)
    a, b = mixture(m32, v32), mixture(m16, v16)
    rel_mean = torch.mean(torch.abs(b.mean_m - a.mean_m) / a.mean_m)
    rel_sigma = torch.mean(torch.abs(b.var_m2.sqrt() - a.var_m2.sqrt()) / a.var_m2.sqrt())
    assert float(rel_mean) < 0.01
    assert float(rel_sigma) < 0.05
