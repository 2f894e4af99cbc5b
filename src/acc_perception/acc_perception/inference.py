"""Fast ensemble inference on stereo pairs (pure PyTorch; used by the node, replay,
evaluation and the in-process engine alike).

Both images of a pair (or of a batch of pairs) go through each member in one batch;
evaluation runs under ``torch.inference_mode`` with channels_last tensors. bf16 autocast
is used only where the CPU has native bf16 (AVX512-BF16/AMX) and when asked for;
``torch.compile`` is optional.

On the CPU the default path (``InferenceOptions.jit``) traces the ensemble once per input
shape into a frozen TorchScript graph (batch norms folded into the convolutions, oneDNN
kernels via ``torch.jit.optimize_for_inference``) in which every member is a forked task:
the members, each too small to keep two cores busy, then run side by side on torch's
inter-op threads instead of one after another. ``bench/bench_inference.py`` measures
each path against eager (figures in the README and results/bench/); a test requires
the outputs to equal the eager ones. ``torch.compile`` was tried and was slower on a
2-core CPU after a long compile. TorchScript is deprecated upstream but still shipped by
the pinned torch; ``jit=False`` gives the eager path.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np
import numpy.typing as npt
import torch

from acc_perception.calibration import VarianceCalibration
from acc_perception.checkpoint import load_checkpoint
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


@dataclass
class InferenceOptions:
    """How to run the model."""

    device: str = 'cpu'
    threads: int = 0             # 0 = leave torch's default
    bf16: bool = False           # autocast to bf16 (ignored on CPUs without native bf16)
    compile: bool = False        # torch.compile the eager ensemble
    jit: bool = True             # frozen TorchScript with forked members (CPU, fp32 only)


class ForkedEnsemble(torch.nn.Module):
    """The ensemble's forward with each member in its own ``torch.jit.fork`` task (only
    parallel once traced; eager fork runs the tasks one after another)."""

    def __init__(self, ensemble: Ensemble) -> None:
        """Wrap ``ensemble`` (shares its modules)."""
        super().__init__()
        self.ensemble = ensemble

    def forward(self, left_u8: torch.Tensor, right_u8: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Member means and variances (n, B): :meth:`Ensemble.forward` with ``fork``."""
        return cast(tuple[torch.Tensor, torch.Tensor],
                    self.ensemble(left_u8, right_u8, fork=True))


def freeze_for_shape(ensemble: Ensemble, left_u8: torch.Tensor, right_u8: torch.Tensor
                     ) -> torch.jit.ScriptModule:
    """Trace :class:`ForkedEnsemble` on example uint8 batches and freeze it.

    The graph is specialised to the example's shape (the resize branch and the batch
    split are recorded as constants), so callers keep one per input shape."""
    with torch.inference_mode(), warnings.catch_warnings():
        # torch warns that TorchScript is deprecated, and that the size comparison in
        # the resize is traced as a constant: both are intended here (see module doc)
        warnings.simplefilter('ignore')
        traced = torch.jit.trace(ForkedEnsemble(ensemble).eval(), (left_u8, right_u8),
                                 check_trace=False)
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
        self.ensemble = ensemble.to(self.device).to(memory_format=torch.channels_last).eval()
        self.names: tuple[str, ...] = tuple(self.manifest['archs'])
        self.trained_range_m = trained_range(self.manifest)
        self.range = model_range(self.manifest)
        # post-hoc calibration of the members' variances (acc_perception.calibration)
        self.calibration = VarianceCalibration.from_manifest(self.manifest.get('calibration'))
        self.use_bf16 = opts.bf16 and (self.device.type == 'cuda' or cpu_has_bf16())
        self._forward: Any = torch.compile(self.ensemble) if opts.compile else self.ensemble
        self._frozen: dict[tuple[int, ...], torch.jit.ScriptModule] = {}

    _MAX_FROZEN = 4   # input shapes kept traced (a node sees one; evaluation two)

    def _run(self, lt: torch.Tensor, rt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The ensemble on uint8 batches, through the frozen graph for this shape when
        the JIT path applies (CPU, fp32, no torch.compile)."""
        if (not self.options.jit or self.options.compile or self.use_bf16
                or self.device.type != 'cpu' or lt.shape != rt.shape):
            return cast(tuple[torch.Tensor, torch.Tensor], self._forward(lt, rt))
        key = tuple(lt.shape)
        frozen = self._frozen.get(key)
        if frozen is None:
            if len(self._frozen) >= self._MAX_FROZEN:
                self._frozen.pop(next(iter(self._frozen)))
            frozen = self._frozen[key] = freeze_for_shape(self.ensemble, lt, rt)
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
        with torch.inference_mode(), torch.autocast(self.device.type, dtype=torch.bfloat16,
                                                    enabled=self.use_bf16):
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
