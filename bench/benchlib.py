"""What the benchmarks share: the CPU they ran on (one implementation, the package's)."""

from __future__ import annotations

from acc_perception.inference import cpu_description


def cpu_name(*, flags: bool = True) -> str:
    """The CPU model, with its vector and bf16 units unless ``flags`` is off."""
    return cpu_description(flags=flags)
