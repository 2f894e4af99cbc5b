"""The shipped ensembles: they load, say how they were made, read in-range, far and
absent leads as what they are, and bf16 stays close."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from acc_msgs_py.lead_status import LeadStatus, lead_status, prob_beyond
from acc_perception.checkpoint import DEFAULT_CHECKPOINT, SHIPPED_CHECKPOINTS, load_checkpoint
from acc_perception.inference import HeadwayEstimator, InferenceOptions
from acc_perception.model import mixture
from acc_sim.camera import RIGS
from acc_sim.render import SceneState, StereoRenderer


def _pairs(n: int = 16, lo: float = 2.0, hi: float = 24.0, rig: str = 'default',
           lead: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    renderer = StereoRenderer(RIGS[rig])
    rng = np.random.default_rng(123)
    d = np.linspace(lo, hi, n)
    pairs = [renderer.render(SceneState(float(x), 0.1, float(x), 0.0, lead), rng) for x in d]
    return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs]), d


def test_paper_label_checkpoint_is_complete() -> None:
    """``compact`` is the compact preset on the paper's 1-25 m labels (no censored
    frames), with one global variance scale, and small; the default is the censored
    model trained on twice the pairs."""
    assert DEFAULT_CHECKPOINT == SHIPPED_CHECKPOINTS['compact_censored_v2']
    path = SHIPPED_CHECKPOINTS['compact']
    ens, manifest = load_checkpoint(path)
    assert manifest['preset'] == 'compact' and len(ens.members) == 6
    settings = manifest['dataset']['settings']
    assert (settings['vehicle'], settings['weather']) == ('sedan', 'ClearNoon')
    assert manifest['dataset']['count'] == 20706 and settings['max_distance_m'] == 25.0
    assert not settings.get('beyond_range_fraction') and not settings.get('no_lead_fraction')
    assert 'variance_scale' in manifest['calibration']
    assert sum(f.stat().st_size for f in path.iterdir()) < 50 * 2 ** 20


@pytest.mark.parametrize(('name', 'preset', 'members', 'rig', 'range_m'), [
    # the compact AlexNet collapsed in all three initialisations on the censored set
    ('compact_censored', 'compact', 5, 'default', 25.0),
    ('compact_censored_v2', 'compact', 5, 'default', 25.0),
    ('long_range', 'long_range', 4, 'long_range', 100.0)])
def test_censored_checkpoints_are_complete(name: str, preset: str, members: int, rig: str,
                                           range_m: float) -> None:
    """Each censored model is its preset, trained on simulator data of its rig with far
    and empty frames, calibrated per distance, and small."""
    path = SHIPPED_CHECKPOINTS[name]
    ens, manifest = load_checkpoint(path)
    assert manifest['preset'] == preset and len(ens.members) == members
    settings = manifest['dataset']['settings']
    assert (settings['vehicle'], settings['weather']) == ('sedan', 'ClearNoon')
    assert settings['rig']['width_px'] == RIGS[rig].width_px
    assert settings['rig']['hfov_deg'] == RIGS[rig].hfov_deg
    assert settings['max_distance_m'] == range_m
    assert settings['beyond_range_fraction'] > 0 and settings['no_lead_fraction'] > 0
    assert len(manifest['calibration']['nodes_m']) >= 5
    preset_size = {'compact_censored': 6, 'compact_censored_v2': 6, 'long_range': 4}[name]
    assert len(manifest['archs']) + len(manifest.get('excluded_members', [])) == preset_size
    assert sum(f.stat().st_size for f in path.iterdir()) < 50 * 2 ** 20


@pytest.mark.parametrize('name', ['compact_censored', 'compact_censored_v2'])
def test_censored_model_says_beyond_range_and_no_lead(name: str) -> None:
    """Leads at 35-70 m and empty roads are read as beyond the 25 m range with
    P(d > 25 m) above 0.9, the empty ones mostly as no lead; in range they are not."""
    est = HeadwayEstimator(name)
    for lo, hi, lead in ((35.0, 70.0, True), (10.0, 60.0, False)):
        left, right, _d = _pairs(12, lo, hi, lead=lead)
        mix = mixture(*est.predict_batch(left, right))
        p = [prob_beyond(float(m), float(v), 25.0) for m, v in zip(mix.mean_m, mix.var_m2,
                                                                    strict=True)]
        assert np.mean(np.array(p) >= 0.9) >= 0.8, (lead, p)
    left, right, _d = _pairs(12)
    mix = mixture(*est.predict_batch(left, right))
    statuses = [lead_status(float(m), float(v), 25.0, 75.0)
                for m, v in zip(mix.mean_m, mix.var_m2, strict=True)]
    assert statuses.count(LeadStatus.IN_RANGE) >= 11


def test_long_range_model_estimates_far_headways() -> None:
    """The long-range ensemble on its own rig: within 10 % over 5-90 m."""
    left, right, d = _pairs(16, 5.0, 90.0, rig='long_range')
    est = HeadwayEstimator('long_range')
    mix = mixture(*est.predict_batch(left, right))
    rel = np.abs(mix.mean_m.numpy() - d) / d
    assert float(np.sqrt(np.mean(rel ** 2))) < 0.1, rel


def test_shipped_model_estimates_rendered_headways() -> None:
    """On fresh renders the ensemble is within a few metres and reports positive variance."""
    left, right, d = _pairs()
    est = HeadwayEstimator()
    means, variances = est.predict_batch(left, right)
    mix = mixture(means, variances)
    assert torch.all(mix.var_m2 > 0)
    assert float(torch.sqrt(torch.mean((mix.mean_m - torch.from_numpy(d).float()) ** 2))) < 2.0


@pytest.mark.parametrize('name', list(SHIPPED_CHECKPOINTS))
def test_bf16_within_one_percent(name: str) -> None:
    """bf16 (the frozen graph traced under autocast; forced here, emulated where the CPU
    has no bf16 units) keeps every member's mean and sigma, and the mixture mean, within
    1 % of fp32 on average, for every shipped model. The mixture sigma moves more
    (measured 3 %): its epistemic part is the spread of member means that agree to a
    few centimetres, so bf16's rounding of the means shows up there; README says so."""
    rig = 'long_range' if name == 'long_range' else 'default'
    left, right, _d = _pairs(rig=rig, hi=90.0 if rig == 'long_range' else 24.0)
    fp32 = HeadwayEstimator(name, InferenceOptions(precision='fp32'))
    bf16 = HeadwayEstimator(name, InferenceOptions(precision='bf16'))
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


def test_the_default_is_more_accurate_in_range_than_the_previous_one() -> None:
    """The default compact_censored_v2 (twice the training pairs, 10 epochs) reads 40
    fresh renders at 10-24 m closer to the truth than the previous default
    compact_censored does (README: about 0.6 times its RMSE on the held-out set)."""
    left, right, d = _pairs(40, 10.0, 24.0)
    rmse = {}
    for name in ('compact_censored', 'compact_censored_v2'):
        mix = mixture(*HeadwayEstimator(name).predict_batch(left, right))
        rmse[name] = float(np.sqrt(np.mean((mix.mean_m.numpy() - d) ** 2)))
    assert rmse['compact_censored_v2'] < 0.85 * rmse['compact_censored'], rmse
