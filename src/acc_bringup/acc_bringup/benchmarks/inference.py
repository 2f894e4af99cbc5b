"""``acc bench`` inference entries: stereo pairs per second of every model on every path
this machine has, and bf16's accuracy against fp32.

Models: the paper preset (randomly initialised: speed does not depend on the weights) at
224 x 224, the shipped default and paper-label compact ensembles at 224 x 224, and the
long-range ensemble at its rig's 448 x 224. Each model is measured in a fresh process,
its eager paths before its frozen ones (a frozen graph run earlier in a process slowed
the eager calls after it by up to 3.5x), and a full run measures every model
:data:`ROUNDS` times, the models in a rotating order, each figure the median of its
rounds (:func:`combine_rounds`). Paths:

* ``fp32_eager``: the baseline, each member called on the left and the right image
  separately under ``torch.no_grad`` (the plain way to run an ensemble);
* ``fp32_frozen_unfolded``: the frozen TorchScript graph with the members forked, of
  the checkpoint's modules as they are (``InferenceOptions(fold=False)``);
* ``fp32_frozen``: the same graph of the folded ensemble (the default,
  :mod:`acc_perception.folding`); ``folded_vs_unfolded`` is its ratio to the unfolded
  graph, and ``folded_*_diff`` the folding's effect on the outputs (float rounding);
* ``bf16_frozen``: the same graph traced under autocast, and ``bf16_eager``: eager
  autocast; both only where the hardware has native bf16 (emulated bf16 says nothing
  about speed);
* ``int8_eager``: the members' encoders in int8 (oneDNN, FX post-training
  quantization calibrated on 32 rendered pairs, heads fp32; :mod:`acc_perception.quantize`)
  against ``fp32_ensemble_eager``, the same eager ensemble call in fp32; only where the
  CPU has AMX-INT8 or AVX512-VNNI. Its accuracy is reported like bf16's, and for the
  trained models also emulated (``int8_emulated_*``: fp32 arithmetic on int8-rounded
  tensors, on any CPU); it is not a runtime path, because that accuracy does not hold
  (README, Benchmarks);
* ``cuda_fp32``, ``cuda_bf16``: eager on the GPU, where one is present.

``auto`` names the path ``precision: auto`` takes here (:func:`choose_path`). The bf16
accuracy is the mean and the largest relative difference of the members' means and
sigmas from fp32 over a few inputs: rendered pairs for the shipped models, random images
for the paper preset.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any, cast

import numpy as np

INT8_CALIBRATION_PAIRS = 32
ROUNDS = 3
"""Fresh-process measurements of every model in a full run (``--quick``: one). On the
shared 2-core machines one window per path is not enough: the same model's rate has
moved by a quarter between two calls minutes apart while the others' held, and a single
window cannot tell such a dip from the code."""


def _rate(fn: Callable[[], object], seconds: float) -> float:
    """Calls per second of ``fn`` over at least ``seconds`` (after one warm call) and at
    least 3 calls."""
    fn()
    n, t0 = 0, time.perf_counter()
    while n < 3 or time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - t0)


def _pairs(rig_name: str, count: int, random: bool, seed: int = 0
           ) -> tuple[np.ndarray, np.ndarray]:
    """``count`` stereo pairs of the rig: rendered at distances spread over its range,
    or (``random``) random images; ``seed`` draws the renderer's noise or the pixels."""
    from acc_sim.camera import rig_by_name
    from acc_sim.render import SceneState, StereoRenderer

    rig = rig_by_name(rig_name)
    rng = np.random.default_rng(seed)
    if random:
        shape = (count, rig.height_px, rig.width_px, 3)
        return (rng.integers(0, 256, shape, dtype=np.uint8),
                rng.integers(0, 256, shape, dtype=np.uint8))
    far = 90.0 if rig_name == 'long_range' else 24.0
    renderer = StereoRenderer(rig)
    pairs = [renderer.render(SceneState(float(d), 0.1, float(d), 0.0), rng)
             for d in np.linspace(3.0, far, count)]
    return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])


def _rel_error(prefix: str, reference: tuple[Any, Any], other: tuple[Any, Any]
               ) -> dict[str, float]:
    """Mean and largest relative difference of member means and sigmas, ``other``
    (means, variances) against ``reference`` (the target is on the mean)."""
    (m32, v32), (m, v) = reference, other
    mean = (m - m32).abs() / m32.abs()
    sigma = (v.sqrt() - v32.sqrt()).abs() / v32.sqrt()
    return {f'{prefix}_mean_rel_mean_diff': float(mean.mean()),
            f'{prefix}_max_rel_mean_diff': float(mean.max()),
            f'{prefix}_mean_rel_sigma_diff': float(sigma.mean()),
            f'{prefix}_max_rel_sigma_diff': float(sigma.max())}


def _int8(ens: Any, rig: str, random_weights: bool, left: np.ndarray, right: np.ndarray,
          sample: tuple[np.ndarray, np.ndarray], seconds: float) -> dict[str, Any]:
    """The int8 entry. On every CPU, for trained weights: int8's error on ``sample``
    (pairs other than the calibration ones) emulated in fp32 (``int8_emulated_*``);
    random weights say nothing of accuracy. Where the CPU has int8 units: the rates of
    the eager ensemble call in fp32 and with int8 encoders, and the native kernels'
    error (``int8_*``)."""
    import torch

    from acc_perception.quantize import native_int8, quantize_encoders

    # another seed than the sample's, so that no calibration pair is also measured
    calibration = _pairs(rig, INT8_CALIBRATION_PAIRS, random=random_weights, seed=1)
    sl, sr = (torch.from_numpy(a.copy()) for a in sample)
    out: dict[str, Any] = {}
    with torch.no_grad():
        reference = ens(sl, sr)
        if not random_weights:
            emulated = quantize_encoders(ens, *calibration, emulate=True)
            out.update(_rel_error('int8_emulated', reference, emulated(sl, sr)))
        if not native_int8():
            out['pairs_per_s'] = {'int8_eager': 'no AMX-INT8 or AVX512-VNNI on this CPU'}
            return out
        q = quantize_encoders(ens, *calibration)
        lt, rt = torch.from_numpy(left.copy()), torch.from_numpy(right.copy())
        out['pairs_per_s'] = {'fp32_ensemble_eager': _rate(lambda: ens(lt, rt), seconds),
                              'int8_eager': _rate(lambda: q(lt, rt), seconds)}
        out.update(_rel_error('int8', reference, q(sl, sr)))
    return out


def bench_model(name: str, checkpoint: Path, rig: str, *, seconds: float,
                random_weights: bool, folded_first: bool = False) -> dict[str, Any]:
    """Every path of one model (module doc); ``folded_first``: time the folded frozen
    graph before the unfolded one (:func:`run` alternates it by round)."""
    import torch

    from acc_perception.inference import (
        HeadwayEstimator,
        InferenceOptions,
        choose_path,
        cpu_has_bf16,
        ensemble_gflop,
        native_bf16,
    )

    left, right = _pairs(rig, 1, random=True)
    unfolded = HeadwayEstimator(checkpoint, InferenceOptions(precision='fp32', fold=False))
    ens = cast(Any, unfolded.ensemble)      # the checkpoint's modules, as trained
    # what precision: auto takes here, decided as HeadwayEstimator decides it
    auto = choose_path(InferenceOptions(), unfolded.device, lambda: ensemble_gflop(ens),
                       native_bf16(unfolded.device))
    h, w = left.shape[1:3]
    out: dict[str, Any] = {'image_hw': [int(h), int(w)], 'members': len(unfolded.names),
                           'auto_path': str(auto)}

    def eager() -> None:
        with torch.no_grad():
            for img in (left, right):
                x = ens.preprocess(torch.from_numpy(img.copy())).contiguous()
                for m in ens.members:
                    cast(Any, m).encoder(x)

    # every eager path first: once a frozen graph with forked members has run, eager
    # calls later in the same process ran at half speed (measured), so each model is
    # also measured in a fresh process (:func:`run`)
    paths: dict[str, Any] = {'fp32_eager': _rate(eager, seconds)}
    int8 = _int8(ens, rig, random_weights, left, right, _pairs(rig, 6, random=random_weights),
                 seconds)
    paths.update(int8.pop('pairs_per_s'))
    out.update(int8)
    bf16_native = cpu_has_bf16()
    if bf16_native:
        bf16_eager = HeadwayEstimator(checkpoint, InferenceOptions(precision='bf16', jit=False))
        paths['bf16_eager'] = _rate(lambda: bf16_eager.estimate(left[0], right[0]), seconds)
    est = HeadwayEstimator(checkpoint, InferenceOptions(precision='fp32'))
    # the two frozen graphs in either order, by round, so that neither always runs first
    frozen = [('fp32_frozen_unfolded', unfolded), ('fp32_frozen', est)]
    for path, estimator in (frozen[::-1] if folded_first else frozen):
        estimator.warm_up(h, w)
        paths[path] = _rate(partial(estimator.estimate, left[0], right[0]), seconds)
    sl, sr = _pairs(rig, 6, random=random_weights)
    out.update(_rel_error('folded', unfolded.predict_batch(sl, sr), est.predict_batch(sl, sr)))
    if bf16_native:
        bf16 = HeadwayEstimator(checkpoint, InferenceOptions(precision='bf16'))
        bf16.warm_up(h, w)
        paths['bf16_frozen'] = _rate(lambda: bf16.estimate(left[0], right[0]), seconds)
        out.update(_rel_error('bf16', est.predict_batch(sl, sr), bf16.predict_batch(sl, sr)))
    else:
        paths['bf16_frozen'] = paths['bf16_eager'] = 'no native bf16 on this CPU'
    if torch.cuda.is_available():
        for precision in ('fp32', 'bf16'):
            gpu = HeadwayEstimator(checkpoint, InferenceOptions('cuda', precision=precision))
            paths[f'cuda_{precision}'] = _rate(partial(gpu.estimate, left[0], right[0]),
                                               seconds)
    out['pairs_per_s'] = paths
    out.update(_ratios(paths))
    return out


def bench_batches(checkpoint: Path, rig: str, batch: int, *, seconds: float,
                  retain_memory: bool = False) -> dict[str, Any]:
    """Pairs per second and minor page faults of the path the nodes and the batch jobs
    take (``HeadwayEstimator`` with default options) on batches of ``batch`` random
    pairs of ``rig``: 1 is how the perception node calls it, 64 how ``acc evaluate``
    and ``acc calibrate`` do. ``retain_memory``: first give this process the batch
    jobs' allocator setting (:func:`acc_perception.allocator.retain_freed_memory`;
    cannot be undone, so for a fresh process); otherwise glibc as the process has it.

    Raises:
        ValueError: on a batch below 1 or a window below 0 s.
    """
    import resource

    from acc_perception.allocator import retain_if
    from acc_perception.inference import HeadwayEstimator

    if batch < 1 or seconds < 0:
        raise ValueError(f'bench_batches: batch {batch} and seconds {seconds} '
                         f'(need a batch >= 1 and seconds >= 0)')
    allocator = retain_if(retain_memory)
    est = HeadwayEstimator(checkpoint)
    left, right = _pairs(rig, batch, random=True)
    for _ in range(2):      # the graph's first calls, and the allocator's first batches
        est.predict_batch(left, right)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    calls, t0 = 0, time.perf_counter()
    while calls < 3 or time.perf_counter() - t0 < seconds:
        est.predict_batch(left, right)
        calls += 1
    elapsed = time.perf_counter() - t0
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults
    return {'batch': batch, 'path': est.path, 'allocator': allocator, 'calls': calls,
            'pairs_per_s': calls * batch / elapsed, 'minor_faults_per_batch': faults / calls,
            'peak_rss_mib': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


RATIOS = {'frozen_vs_eager': ('fp32_frozen', 'fp32_eager'),
          'folded_vs_unfolded': ('fp32_frozen', 'fp32_frozen_unfolded')}
"""The ratios of two paths' rates that a model's entry carries: name -> (path, its
baseline)."""


def _ratios(rates: dict[str, Any]) -> dict[str, float]:
    """:data:`RATIOS` of one round's rates (those whose two paths have a rate)."""
    return {name: float(rates[a]) / float(rates[b]) for name, (a, b) in RATIOS.items()
            if isinstance(rates.get(a), int | float) and isinstance(rates.get(b), int | float)}


def run(quick: bool = False) -> dict[str, Any]:
    """Every model (``quick``: 1 s per path and the paper preset left out, since its
    tracing alone takes most of a minute)."""
    import torch

    from acc_perception.backbones import Preset, architectures
    from acc_perception.checkpoint import SHIPPED_CHECKPOINTS, save_checkpoint
    from acc_perception.model import Ensemble

    seconds = 1.0 if quick else 8.0
    rounds = 1 if quick else ROUNDS
    results: dict[str, Any] = {'threads': torch.get_num_threads(),
                               'seconds_per_path': seconds, 'rounds': rounds,
                               'cuda': (torch.cuda.get_device_name(0)
                                        if torch.cuda.is_available() else None)}
    # compact_censored has the same five networks as the default compact_censored_v2
    # (only the weights differ), so its row times both; the name is kept so that
    # the committed bench files of earlier releases compare key by key
    models: list[tuple[str, Path, str, bool]] = [
        (name, SHIPPED_CHECKPOINTS[name], rig, False)
        for name, rig in (('compact_censored', 'default'), ('compact', 'default'),
                          ('long_range', 'long_range'))]
    with tempfile.TemporaryDirectory() as tmp:
        if quick:
            results['paper'] = 'skipped with --quick'
        else:
            paper = save_checkpoint(Ensemble(architectures(Preset.PAPER), 224).eval(),
                                    Path(tmp) / 'paper', info={'preset': 'paper'})
            models.append(('paper', paper, 'default', True))
        measured: dict[str, list[dict[str, Any]]] = {m[0]: [] for m in models}
        for r in range(rounds):
            # rotated, so that no model always runs first (or last) in a round
            for name, checkpoint, rig, random_weights in models[r:] + models[:r]:
                measured[name].append(_fresh(name, checkpoint, rig, seconds, random_weights,
                                             folded_first=r % 2 == 1))
    for name, per_round in measured.items():
        results[name] = combine_rounds(per_round)
    return results


def combine_rounds(rounds: list[dict[str, Any]]) -> dict[str, Any]:
    """One model's entry from its rounds (:func:`bench_model` results): each path's rate
    the median of its rounds (``pairs_per_s``; every round's in ``pairs_per_s_rounds``),
    each of :data:`RATIOS` the median of the rounds' own ratios (each round's two paths
    ran in one process, minutes apart from the next round's), the rest (size, the path
    ``auto`` takes, the accuracy, which does not depend on timing) from the first round.
    A path that is not measured here (a reason instead of a rate) keeps its reason.

    Raises:
        ValueError: on no rounds, or rounds that disagree on which paths have a rate.
    """
    if not rounds:
        raise ValueError('combine_rounds: no rounds')
    out = dict(rounds[0])
    rates: dict[str, Any] = {}
    spread: dict[str, list[float]] = {}
    for path, first in rounds[0]['pairs_per_s'].items():
        values = [r['pairs_per_s'].get(path) for r in rounds]
        numeric = [isinstance(v, int | float) for v in values]
        if not any(numeric):
            rates[path] = first
            continue
        if not all(numeric):
            raise ValueError(f'combine_rounds: {path} has a rate in some rounds only: '
                             f'{values}')
        spread[path] = [float(v) for v in values]
        rates[path] = statistics.median(spread[path])
    out['pairs_per_s'] = rates
    out['pairs_per_s_rounds'] = spread
    per_round = [_ratios(r['pairs_per_s']) for r in rounds]
    for name in RATIOS:
        if all(name in x for x in per_round):
            out[name] = statistics.median(x[name] for x in per_round)
    return out


def _fresh(name: str, checkpoint: Path, rig: str, seconds: float,
           random_weights: bool, *, folded_first: bool = False) -> dict[str, Any]:
    """:func:`bench_model` in a new interpreter (:func:`.fresh.in_fresh_process`): no
    model's graphs or thread pools affect another's figures."""
    from acc_bringup.benchmarks.fresh import in_fresh_process

    return in_fresh_process(bench_model, name, checkpoint, rig, seconds=seconds,
                            random_weights=random_weights, folded_first=folded_first)
