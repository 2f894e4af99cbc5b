"""Fast ensemble inference on stereo pairs (pure PyTorch; used by the node, replay,
evaluation and the in-process engine alike).

Both images of a pair (or of a batch of pairs) go through each member in one batch;
evaluation runs under ``torch.inference_mode`` with channels_last tensors. bf16 autocast
is used only where the CPU has native bf16 (AVX512-BF16/AMX) and when asked for;
``torch.compile`` is optional.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import torch

from acc_perception.checkpoint import load_checkpoint
from acc_perception.model import mixture


class PairEstimate(NamedTuple):
    """The ensemble's estimate for one stereo pair (metres, square metres)."""

    mean_m: float
    var_m2: float
    aleatoric_m2: float
    epistemic_m2: float
    member_means_m: tuple[float, ...]
    member_vars_m2: tuple[float, ...]
    latency_s: float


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
    compile: bool = False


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
        # post-hoc calibration of the members' variances (see acc_perception.calibrate)
        self.variance_scale = float(self.manifest.get('calibration', {}).get('variance_scale',
                                                                             1.0))
        self.use_bf16 = opts.bf16 and (self.device.type == 'cuda' or cpu_has_bf16())
        self._forward: Any = torch.compile(self.ensemble) if opts.compile else self.ensemble

    def predict_batch(self, left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8]
                      ) -> tuple[torch.Tensor, torch.Tensor]:
        """Member means and variances (n, B) for uint8 batches (B, H, W, 3)."""
        lt = torch.from_numpy(np.array(left, dtype=np.uint8, order='C')).to(self.device)
        rt = torch.from_numpy(np.array(right, dtype=np.uint8, order='C')).to(self.device)
        with torch.inference_mode(), torch.autocast(self.device.type, dtype=torch.bfloat16,
                                                    enabled=self.use_bf16):
            means, variances = self._forward(lt, rt)
        return means.float().cpu(), variances.float().cpu() * self.variance_scale

    def estimate(self, left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8]) -> PairEstimate:
        """Estimate the headway from one (H, W, 3) uint8 RGB pair."""
        t0 = time.perf_counter()
        means, variances = self.predict_batch(left[None], right[None])
        mix = mixture(means, variances)
        return PairEstimate(float(mix.mean_m[0]), float(mix.var_m2[0]),
                            float(mix.aleatoric_m2[0]), float(mix.epistemic_m2[0]),
                            tuple(means[:, 0].tolist()), tuple(variances[:, 0].tolist()),
                            time.perf_counter() - t0)
