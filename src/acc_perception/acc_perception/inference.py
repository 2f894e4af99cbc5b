"""Fast ensemble inference on stereo pairs (pure PyTorch; used by the node, replay,
evaluation and the in-process engine alike).

Both images of a pair (or of a batch of pairs) go through each member in one batch;
evaluation runs under ``torch.inference_mode`` with channels_last tensors;
``torch.compile`` is optional.

Precision (``InferenceOptions.precision``): ``fp32``, ``bf16`` (autocast; the small heads
stay fp32, :class:`acc_perception.model.Member`) or ``auto``, the default, which takes
bf16 only where it is both native and worth it: on CUDA, or on a CPU with AMX-BF16 or
AVX512-BF16, for an ensemble of at least :data:`BF16_MIN_GFLOP` GFLOP per pair. bf16
matrix units speed up convolutions that are compute-bound; the compact ensembles' small
convolutions are not, and there the casts cost more than the units save (docs/
benchmarks.md has both measured). The rule is a fixed function of the hardware and the
model, not a timing race at start-up, so the same machine always takes the same path and
a lockstep run over DDS still matches the in-process one. :attr:`HeadwayEstimator.path`
says which path was taken and why; the node logs it and its diagnostics carry it.

By default (``InferenceOptions.fold``) the estimator runs a folded copy of the
checkpoint's ensemble (:mod:`acc_perception.folding`: batch norms folded into the
convolutions, each member's projection into its head), the same function in fewer
operations; ``fold=False`` runs the checkpoint's modules as they are. On the CPU the
default path (``InferenceOptions.jit``) then traces it once per input shape (and
precision; bf16 is traced under autocast) into a frozen TorchScript graph
(``torch.jit.freeze`` and ``torch.jit.optimize_for_inference``) in which every member
is a forked task: the members, each too small to keep two cores busy, then run side by
side on torch's inter-op threads instead of one after another. Freezing's own
optimisations do not reach into the forked tasks, which is why the folding is done
before tracing. ``acc bench`` measures
each path against eager (docs/benchmarks.md); a test requires
the outputs to equal the eager ones. ``torch.compile`` was tried and was slower on a
2-core CPU after a long compile. TorchScript is deprecated upstream but still shipped by
the pinned torch; ``jit=False`` gives the eager path.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np
import numpy.typing as npt
import torch

from acc_perception.calibration import VarianceCalibration
from acc_perception.checkpoint import load_checkpoint
from acc_perception.errors import ModelConfigError
from acc_perception.folding import FoldedEnsemble
from acc_perception.model import Ensemble, mixture


class PairEstimate(NamedTuple):
    """The ensemble's estimate for one stereo pair (metres, square metres)."""

    mean_m: float
    var_m2: float
    aleatoric_m2: float
    epistemic_m2: float
    member_means_m: tuple[float, ...]
    member_vars_m2: tuple[float, ...]
    latency_s: float


CPU_ISA_FLAGS = ('avx2', 'avx512f', 'avx512_bf16', 'amx_bf16')
"""The /proc/cpuinfo flags torch's fast CPU paths depend on."""


def cpu_description(*, flags: bool = True) -> str:
    """The CPU model from /proc/cpuinfo, with the units of :data:`CPU_ISA_FLAGS` it has
    (what every measured figure names)."""
    try:
        text = Path('/proc/cpuinfo').read_text()
    except OSError:
        return 'unknown CPU'
    name = next((ln.split(':', 1)[1].strip() for ln in text.splitlines()
                 if ln.startswith('model name')), 'unknown CPU')
    if not flags:
        return name
    have = next((ln.split(':', 1)[1].split() for ln in text.splitlines()
                 if ln.startswith('flags')), [])
    units = [f for f in CPU_ISA_FLAGS if f in have]
    return f'{name} ({", ".join(units) or "no AVX2"})'


def cpu_has_bf16() -> bool:
    """True when this CPU runs bf16 matrix math natively."""
    try:
        flags = Path('/proc/cpuinfo').read_text()
    except OSError:
        return False
    return 'avx512_bf16' in flags or 'amx_bf16' in flags


def native_bf16(device: torch.device) -> bool:
    """True where ``device`` runs bf16 matrix math natively: CUDA, or a CPU with
    AMX-BF16 or AVX512-BF16."""
    return device.type == 'cuda' or cpu_has_bf16()


PRECISIONS = ('auto', 'fp32', 'bf16')
"""``InferenceOptions.precision`` choices (module doc)."""

BF16_MIN_GFLOP = 10.0
"""``auto`` takes bf16 for ensembles of at least this many GFLOP per stereo pair (the
paper preset: about 90; the shipped compact ensembles: under 0.3)."""


@dataclass
class InferenceOptions:
    """How to run the model."""

    device: str = 'cpu'
    threads: int = 0             # 0 = leave torch's default
    precision: str = 'auto'      # auto | fp32 | bf16 (module doc)
    compile: bool = False        # torch.compile the eager ensemble
    jit: bool = True             # frozen TorchScript with forked members (CPU)
    fold: bool = True            # fold batch norms and projections (acc_perception.folding)

    def __post_init__(self) -> None:
        """Check the choices.

        Raises:
            ModelConfigError: for an unknown precision or a negative thread count.
        """
        if self.precision not in PRECISIONS:
            raise ModelConfigError(f'precision must be one of {", ".join(PRECISIONS)}, got '
                                   f'{self.precision!r}')
        if self.threads < 0:
            raise ModelConfigError(f'threads must be >= 0, got {self.threads}')


class InferencePath(NamedTuple):
    """The path an estimator runs: ``graph`` (frozen | eager | compiled), ``precision``
    (fp32 | bf16) and why; ``folded``: the model folded at load
    (:mod:`acc_perception.folding`)."""

    graph: str
    precision: str
    reason: str
    folded: bool = False

    def __str__(self) -> str:
        return (f'{self.graph} {self.precision}{", folded" if self.folded else ""} '
                f'({self.reason})')


def ensemble_gflop(ensemble: Ensemble | FoldedEnsemble) -> float:
    """GFLOP of one stereo pair through every member at the model's input size, counted
    by torch's FLOP counter on one eager pass (convolutions and matrix products)."""
    from torch.utils.flop_counter import FlopCounterMode

    h, w = ensemble.preprocess.hw
    # on the model's device (CUDA: a CPU image would not meet its normalisation buffers)
    blank = torch.zeros((1, h, w, 3), dtype=torch.uint8, device=ensemble.preprocess.mean.device)
    counter = FlopCounterMode(display=False)
    with torch.inference_mode(), counter:
        ensemble(blank, blank)
    return float(counter.get_total_flops()) / 1e9


def choose_path(options: InferenceOptions, device: torch.device, gflop: Callable[[], float],
                native_bf16: bool) -> InferencePath:
    """The path for ``options`` on this hardware (module doc); ``gflop`` is called only
    when the choice depends on the model's size."""
    graph = ('compiled' if options.compile else
             'frozen' if options.jit and device.type == 'cpu' else 'eager')
    unit = 'CUDA' if device.type == 'cuda' else 'AMX-BF16 or AVX512-BF16'
    path = partial(InferencePath, graph, folded=options.fold)
    if options.precision == 'fp32':
        return path('fp32', 'fp32 asked for')
    if not native_bf16:
        why = 'no native bf16 (AMX-BF16 or AVX512-BF16) on this CPU'
        return path('fp32', f'bf16 asked for, but {why}'
                    if options.precision == 'bf16' else why)
    if options.precision == 'bf16':
        return path('bf16', f'bf16 asked for, native on {unit}')
    size = gflop()
    if size >= BF16_MIN_GFLOP:
        return path('bf16', f'auto: {size:.1f} GFLOP per pair, native bf16 on {unit}')
    return path('fp32', f'auto: {size:.1f} GFLOP per pair, below the '
                        f'{BF16_MIN_GFLOP:g} at which bf16 pays off')


class ForkedEnsemble(torch.nn.Module):
    """The ensemble's forward with each member in its own ``torch.jit.fork`` task (only
    parallel once traced; eager fork runs the tasks one after another)."""

    def __init__(self, ensemble: Ensemble | FoldedEnsemble) -> None:
        """Wrap ``ensemble`` (shares its modules)."""
        super().__init__()
        self.ensemble = ensemble

    def forward(self, left_u8: torch.Tensor, right_u8: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Member means and variances (n, B): :meth:`Ensemble.forward` with ``fork``."""
        return cast(tuple[torch.Tensor, torch.Tensor],
                    self.ensemble(left_u8, right_u8, fork=True))


def freeze_for_shape(ensemble: Ensemble | FoldedEnsemble, left_u8: torch.Tensor,
                     right_u8: torch.Tensor, *, bf16: bool = False) -> torch.jit.ScriptModule:
    """Trace :class:`ForkedEnsemble` on example uint8 batches and freeze it (``bf16``:
    traced under CPU autocast, so the graph holds the casts and bf16 convolutions).

    The graph is specialised to the example's shape (the resize branch and the batch
    split are recorded as constants), so callers keep one per input shape."""
    with torch.inference_mode(), warnings.catch_warnings(), \
            torch.autocast('cpu', dtype=torch.bfloat16, enabled=bf16):
        # torch warns that TorchScript is deprecated, and that the size comparison in
        # the resize is traced as a constant: both are intended here (see module doc)
        warnings.simplefilter('ignore')
        traced = torch.jit.trace(ForkedEnsemble(ensemble).eval(), (left_u8, right_u8),
                                 check_trace=False)
    with torch.inference_mode(), warnings.catch_warnings():
        warnings.simplefilter('ignore')
        return torch.jit.optimize_for_inference(torch.jit.freeze(traced))


def trained_range(manifest: dict[str, Any]) -> tuple[float, float] | None:
    """The range [m] of exact headway labels in the checkpoint's training set, from its
    manifest (None when the manifest does not say). Farther leads were labelled only
    "d > R" (or not shown at all, by models trained before censored labels existed)."""
    settings = manifest.get('dataset', {}).get('settings', {})
    lo, hi = settings.get('min_distance_m'), settings.get('max_distance_m')
    if lo is None or hi is None:
        return None
    return float(lo), float(hi)


def no_lead_distance(manifest: dict[str, Any]) -> float | None:
    """The distance [m] an empty frame's training label said the lead is beyond: the
    farthest lead of the training set (3 R unless set); None when the manifest does
    not give the range."""
    rng = trained_range(manifest)
    if rng is None:
        return None
    settings = manifest.get('dataset', {}).get('settings', {})
    return float(settings.get('beyond_max_distance_m') or 3.0 * rng[1])


class ModelRange(NamedTuple):
    """What a checkpoint knows about distances [m]: exact labels in [min_m, range_m],
    empty frames labelled "beyond no_lead_m", and whether its training set held
    censored (far or empty) frames at all."""

    min_m: float
    range_m: float
    no_lead_m: float
    censored: bool


def model_range(manifest: dict[str, Any]) -> ModelRange | None:
    """The checkpoint's :class:`ModelRange` (None when its manifest has no range)."""
    rng, no_lead = trained_range(manifest), no_lead_distance(manifest)
    if rng is None or no_lead is None:
        return None
    settings = manifest.get('dataset', {}).get('settings', {})
    censored = bool(settings.get('beyond_range_fraction') or settings.get('no_lead_fraction'))
    return ModelRange(rng[0], rng[1], no_lead, censored)


class HeadwayEstimator:
    """Load a checkpoint once and estimate headways from uint8 RGB pairs of any size."""

    def __init__(self, checkpoint: Path | str | None = None,
                 options: InferenceOptions | None = None) -> None:
        """Load and prepare the ensemble (raises CheckpointError on a bad checkpoint)."""
        self.options = opts = options or InferenceOptions()
        if opts.threads:
            torch.set_num_threads(opts.threads)
        ensemble, self.manifest = load_checkpoint(checkpoint, map_location='cpu')
        self.device = torch.device(opts.device)
        ensemble = ensemble.to(self.device).eval()
        # what runs: the checkpoint's ensemble, or (the default) its folded copy, which
        # alone is kept
        self.ensemble: Ensemble | FoldedEnsemble = (
            FoldedEnsemble(ensemble) if opts.fold else ensemble
        ).to(memory_format=torch.channels_last)
        self.names: tuple[str, ...] = tuple(self.manifest['archs'])
        self.trained_range_m = trained_range(self.manifest)
        self.range = model_range(self.manifest)
        # post-hoc calibration of the members' variances (acc_perception.calibration)
        self.calibration = VarianceCalibration.from_manifest(self.manifest.get('calibration'))
        self.path = choose_path(opts, self.device, lambda: ensemble_gflop(ensemble),
                                native_bf16(self.device))
        self.use_bf16 = self.path.precision == 'bf16'
        self._forward: Any = torch.compile(self.ensemble) if opts.compile else self.ensemble
        self._frozen: dict[tuple[Any, ...], torch.jit.ScriptModule] = {}

    _MAX_FROZEN = 4   # input shapes kept traced (a node sees one; evaluation two)

    def _run(self, lt: torch.Tensor, rt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The ensemble on uint8 batches, through the frozen graph for this shape and
        precision when the JIT path applies (CPU, no torch.compile)."""
        if self.path.graph != 'frozen' or lt.shape != rt.shape:
            with torch.autocast(self.device.type, dtype=torch.bfloat16,
                                enabled=self.use_bf16):
                return cast(tuple[torch.Tensor, torch.Tensor], self._forward(lt, rt))
        key = (*lt.shape, self.use_bf16)
        frozen = self._frozen.get(key)
        if frozen is None:
            if len(self._frozen) >= self._MAX_FROZEN:
                self._frozen.pop(next(iter(self._frozen)))
            frozen = self._frozen[key] = freeze_for_shape(self.ensemble, lt, rt,
                                                          bf16=self.use_bf16)
        return cast(tuple[torch.Tensor, torch.Tensor], frozen(lt, rt))

    def warm_up(self, height: int, width: int, batch: int = 1) -> float:
        """Prepare the path for (batch, height, width, 3) inputs now (tracing takes about
        a second); return the seconds it took."""
        t0 = time.perf_counter()
        blank = np.zeros((batch, height, width, 3), np.uint8)
        self.predict_batch(blank, blank)
        return time.perf_counter() - t0

    def predict_batch(self, left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8]
                      ) -> tuple[torch.Tensor, torch.Tensor]:
        """Member means and variances (n, B) for uint8 batches (B, H, W, 3)."""
        lt = torch.from_numpy(np.array(left, dtype=np.uint8, order='C')).to(self.device)
        rt = torch.from_numpy(np.array(right, dtype=np.uint8, order='C')).to(self.device)
        with torch.inference_mode():
            means, variances = self._run(lt, rt)
        m, v = self.calibration.apply(means.double().cpu().numpy(),
                                      variances.double().cpu().numpy())
        return torch.from_numpy(m).float(), torch.from_numpy(v).float()

    def estimate(self, left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8]) -> PairEstimate:
        """Estimate the headway from one (H, W, 3) uint8 RGB pair."""
        t0 = time.perf_counter()
        means, variances = self.predict_batch(left[None], right[None])
        mix = mixture(means, variances)
        return PairEstimate(float(mix.mean_m[0]), float(mix.var_m2[0]),
                            float(mix.aleatoric_m2[0]), float(mix.epistemic_m2[0]),
                            tuple(means[:, 0].tolist()), tuple(variances[:, 0].tolist()),
                            time.perf_counter() - t0)
