"""Keep freed activation memory in the process during batch jobs (glibc only).

glibc's malloc serves every request above its mmap threshold (it adapts, but never
above 32 MiB on 64-bit) with a fresh ``mmap`` and hands it back with ``munmap`` when
freed. A training step of the compact preset at a batch of 64, and a forward pass of 64
pairs, allocate and free many activation (and gradient) buffers of that size, so every
batch maps fresh pages and the kernel zero-fills each 4 KiB page on first touch: a page
fault per 4 KiB written, time spent in the kernel instead of the convolutions (measured
in the README, "Keeping freed memory in batch jobs"). :func:`retain_freed_memory` asks
glibc to take every block from its heap (``M_MMAP_MAX = 0``) and to keep the freed top
of the heap instead of trimming it (``M_TRIM_THRESHOLD``), so the next batch reuses
pages that are already mapped.

What it costs: the process holds on to its largest working set until it exits (no
freed memory goes back to the kernel), which for a training run is the set it needs
again at the next step. It changes which addresses tensors get, never their values, so
a training run's weights are the same bytes with it and without it. It is applied per
process and cannot be undone, which is why the batch jobs apply it (``acc train``,
``acc evaluate``, ``acc calibrate``: ``acc_perception.cli.apply_allocator``), for the
presets where it was measured to pay (``TrainConfig.retain_memory``: not the paper
preset, whose buffers of up to a gigabyte each made the process hold much more for no
faster step), and the nodes do not: the perception node runs one pair at a time, whose
buffers stay below the threshold, so the setting would only hold memory there.
Elsewhere (musl, macOS, Windows) it does nothing and says so.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import platform

M_TRIM_THRESHOLD = -1
"""``mallopt`` parameter: free memory at the heap's top kept before trimming [bytes]."""

M_TOP_PAD = -2
"""``mallopt`` parameter: extra bytes asked of the kernel whenever the heap grows."""

M_MMAP_MAX = -4
"""``mallopt`` parameter: how many blocks may be served by ``mmap`` (0: none)."""

TRIM_THRESHOLD_BYTES = 2**31 - 1
"""The largest value ``mallopt`` takes (a C ``int``): about 2 GiB of freed heap top kept."""

TOP_PAD_BYTES = 64 * 2**20
"""Grow the heap 64 MiB at a time: fewer ``brk`` calls while the first steps run."""


def _libc() -> ctypes.CDLL | None:
    """glibc's ``mallopt``, or None where the C library is not glibc."""
    if platform.system() != 'Linux' or platform.libc_ver()[0] != 'glibc':
        return None
    name = ctypes.util.find_library('c') or 'libc.so.6'
    try:
        libc = ctypes.CDLL(name)
    except OSError:
        return None
    if not hasattr(libc, 'mallopt'):
        return None
    libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    libc.mallopt.restype = ctypes.c_int
    if hasattr(libc, 'malloc_trim'):
        libc.malloc_trim.argtypes = [ctypes.c_size_t]
        libc.malloc_trim.restype = ctypes.c_int
    return libc


def retain_freed_memory() -> str:
    """Apply the setting above to this process; returns what was done, for the logs:
    ``'retained'`` (glibc took every parameter), or a sentence saying why not."""
    libc = _libc()
    if libc is None:
        return 'not applied: the C library is not glibc'
    # mallopt returns 1 on success, 0 when it refuses a value
    for param, value in ((M_MMAP_MAX, 0), (M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES),
                         (M_TOP_PAD, TOP_PAD_BYTES)):
        if libc.mallopt(param, value) != 1:
            return f'not applied: glibc refused mallopt({param}, {value})'
    return 'retained'


LEFT_AS_IT_WAS = 'as the process had it (glibc as it comes, unless set before)'
"""What :func:`retain_if` reports when it leaves the allocator alone."""


def retain_if(retain: bool) -> str:
    """:func:`retain_freed_memory` where ``retain``, else nothing; returns what was done
    (for a measurement that records which allocator it ran with)."""
    return retain_freed_memory() if retain else LEFT_AS_IT_WAS


def release_freed_memory() -> bool:
    """Collect Python's unreachable cycles (a tensor in one still holds its buffer),
    then hand the free pages of every malloc arena back to the kernel (glibc's
    ``malloc_trim(0)``), keeping every live allocation where it is; returns whether
    glibc released any (False where the C library is not glibc).

    For a batch job between two phases whose buffers differ in size, such as one
    ensemble member's training and the next member's: with :func:`retain_freed_memory`
    the first phase's freed buffers stay resident, the next phase cannot reuse all of
    them and adds its own on top, and the process grows by every phase it has run (the
    paper preset's six members outgrew a 24 GiB machine that way). Released between the
    phases, the process holds at most one phase's working set. Cheap next to a phase
    (it walks the free lists once), and it changes addresses only, never values.
    """
    gc.collect()
    libc = _libc()
    if libc is None or not hasattr(libc, 'malloc_trim'):
        return False
    return bool(libc.malloc_trim(0))
