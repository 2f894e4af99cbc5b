"""int8 member encoders for x86 CPUs (oneDNN: AMX-INT8 or AVX512-VNNI), for measurement.

Post-training static quantization in PyTorch's FX graph mode: weights per output
channel, activations per tensor, their ranges observed on calibration pairs the caller
passes. The heads stay fp32, because the variance comes out of a softplus that int8's
256 levels would coarsen. The kernels are oneDNN's, with no torch.compile. PyTorch's
newer PT2E flow lives in torchao and reaches these kernels only through torch.compile
(Inductor), which was slower than the frozen graph on this 2-core CPU.

This is not a runtime path of :class:`~acc_perception.inference.HeadwayEstimator`. Issue
#16 asks for int8 only if its accuracy holds, and on the shipped ensembles it does not:
the members' means move by more than the 1 % bf16 keeps (``acc bench`` measures and
reports it). Before
offering it, a model would need quantization-aware training, or a calibration set and
observers that bring that under 1 %.
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch

from acc_perception.model import Ensemble

INT8_FLAGS = ('amx_int8', 'avx512_vnni')
"""/proc/cpuinfo flags of the int8 units oneDNN uses (either one)."""


def native_int8() -> bool:
    """Whether this CPU has int8 matrix units (AMX-INT8 or AVX512-VNNI); without them
    int8 convolutions are emulated and say nothing about speed."""
    try:
        flags = set(Path('/proc/cpuinfo').read_text().split())
    except OSError:
        return False
    return any(f in flags for f in INT8_FLAGS)


def quantize_encoders(ensemble: Ensemble, left_u8: np.ndarray, right_u8: np.ndarray, *,
                      batch: int = 16) -> Ensemble:
    """A copy of ``ensemble`` whose member encoders are int8, calibrated on the uint8
    pairs ``left_u8``, ``right_u8`` (N, H, W, 3) after the ensemble's own
    preprocessing. Selects the oneDNN quantized engine for the process (a global
    setting of torch).

    Raises:
        ValueError: for an empty or mismatched calibration set.
    """
    from torch.ao.quantization import get_default_qconfig_mapping
    from torch.ao.quantization.quantize_fx import convert_fx, prepare_fx

    if len(left_u8) == 0 or left_u8.shape != right_u8.shape:
        raise ValueError(f'calibration pairs must be non-empty and alike, got '
                         f'{left_u8.shape} and {right_u8.shape}')
    torch.backends.quantized.engine = 'onednn'
    mapping = get_default_qconfig_mapping('onednn')
    # contiguous weights: oneDNN's int8 convolutions prepack them so, and weights left
    # channels_last (as HeadwayEstimator keeps them) are reordered on every call,
    # at half the speed (measured on the paper preset)
    out = copy.deepcopy(ensemble).to(memory_format=torch.contiguous_format).eval()
    with torch.no_grad():
        x = out.preprocess(torch.cat([torch.from_numpy(np.ascontiguousarray(left_u8)),
                                      torch.from_numpy(np.ascontiguousarray(right_u8))], 0))
        n = len(left_u8)
        with warnings.catch_warnings():
            # torch marks FX quantization deprecated in favour of torchao's PT2E (above)
            warnings.simplefilter('ignore')
            for member in cast(list[Any], out.members):
                prepared = prepare_fx(member.encoder, mapping, (x[:1],))
                for k in range(0, n, batch):
                    prepared(torch.cat([x[k:k + batch], x[n + k:n + k + batch]], 0))
                member.encoder = convert_fx(prepared)
    return out
