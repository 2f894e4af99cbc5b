"""int8 member encoders for x86 CPUs (oneDNN: AMX-INT8 or AVX512-VNNI), for measurement.

Post-training static quantization in PyTorch's FX graph mode: weights per output
channel, activations per tensor, their ranges observed (histograms) on calibration pairs
the caller passes. The heads stay fp32, because the variance comes out of a softplus that
int8's 256 levels would coarsen. The kernels are oneDNN's, with no torch.compile.
PyTorch's newer PT2E flow lives in torchao and reaches these kernels only through
torch.compile (Inductor), which was slower than the frozen graph on this 2-core CPU.

Every op FX can quantize runs in int8 (PyTorch's default mapping). A narrower variant
(each encoder's first convolution and the depthwise ones fp32, only convolutions and
linear layers quantized) helped some shipped models and hurt others, so it was dropped
(README, Benchmarks; ``scripts/int8_emulation_check.py --narrow`` measures it).

``emulate=True`` returns the reference form of the same calibration: fp32 arithmetic with
every quantized tensor rounded to its int8 grid, on any CPU. On the shipped models it
tracked the errors the native kernels gave on the AMX-INT8 Xeon and the AVX512-VNNI
Zen 5, slightly above them, so it is how accuracy is measured where those units are
missing. The native kernels must not be trusted there: on AVX2 without VNNI, oneDNN's
int8 convolutions were far less accurate than the emulation (consistent with the 16-bit
saturation of u8 x s8 products that PyTorch's ``x86`` configuration avoids by quantizing
activations to 7 bits).

This is not a runtime path of :class:`~acc_perception.inference.HeadwayEstimator`. Issue
#16 asks for int8 only if its accuracy holds; what ``acc bench`` measures of it is in the
README (Benchmarks), and why it is not offered.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch

from acc_perception.model import Ensemble

INT8_FLAGS = ('amx_int8', 'avx512_vnni')
"""/proc/cpuinfo flags of the int8 units oneDNN uses (either one)."""


def native_int8() -> bool:
    """Whether this CPU has int8 matrix units (AMX-INT8 or AVX512-VNNI); without them
    oneDNN's int8 convolutions are slow and, on the shipped models, inaccurate (module
    doc), so they say nothing about the path."""
    try:
        flags = set(Path('/proc/cpuinfo').read_text().split())
    except OSError:
        return False
    return any(f in flags for f in INT8_FLAGS)


def quantize_encoders(ensemble: Ensemble, left_u8: np.ndarray, right_u8: np.ndarray, *,
                      batch: int = 16, emulate: bool = False,
                      mapping_for: Callable[[torch.nn.Module], Any] | None = None
                      ) -> Ensemble:
    """A copy of ``ensemble`` whose member encoders are int8, calibrated on
    the uint8 pairs ``left_u8``, ``right_u8`` (N, H, W, 3) after the ensemble's own
    preprocessing; ``emulate``: the reference form (fp32 arithmetic on int8-rounded
    tensors, any CPU) instead of oneDNN's kernels; ``mapping_for``: an encoder -> FX
    ``QConfigMapping`` function, to try other choices of what is quantized (PyTorch's
    default oneDNN mapping when None). Selects the oneDNN quantized engine for the
    process (a global setting of torch).

    Raises:
        ValueError: for an empty or mismatched calibration set.
    """
    from torch.ao.quantization import get_default_qconfig_mapping
    from torch.ao.quantization.quantize_fx import convert_fx, convert_to_reference_fx, prepare_fx

    if len(left_u8) == 0 or left_u8.shape != right_u8.shape:
        raise ValueError(f'calibration pairs must be non-empty and alike, got '
                         f'{left_u8.shape} and {right_u8.shape}')
    torch.backends.quantized.engine = 'onednn'
    # contiguous weights: oneDNN's int8 convolutions prepack them so, and weights left
    # channels_last (as HeadwayEstimator keeps them) are reordered on every call,
    # at half the speed (measured on the paper preset)
    out = copy.deepcopy(ensemble).to(memory_format=torch.contiguous_format).eval()
    with torch.no_grad():
        x = out.preprocess(torch.cat([torch.from_numpy(np.ascontiguousarray(left_u8)),
                                      torch.from_numpy(np.ascontiguousarray(right_u8))], 0))
        n = len(left_u8)
        with warnings.catch_warnings():
            # torch marks FX quantization deprecated in favour of torchao's PT2E (above),
            # and warns of the CPUs without VNNI that the module doc is about
            warnings.simplefilter('ignore')
            default = get_default_qconfig_mapping('onednn')
            for member in cast(list[Any], out.members):
                mapping = default if mapping_for is None else mapping_for(member.encoder)
                prepared = prepare_fx(member.encoder, mapping, (x[:1],))
                for k in range(0, n, batch):
                    prepared(torch.cat([x[k:k + batch], x[n + k:n + k + batch]], 0))
                member.encoder = (convert_to_reference_fx(prepared) if emulate
                                  else convert_fx(prepared))
    return out
