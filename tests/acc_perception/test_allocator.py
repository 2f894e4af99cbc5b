"""The allocator setting of the batch jobs (``acc train``, ``acc evaluate``, ``acc
calibrate``): it cuts the page faults of large blocks, it leaves a training run's weights
and an evaluation's predictions the same bytes, and it says so where it cannot apply.

The setting is per process and cannot be undone, so every measurement runs in a child
interpreter."""

from __future__ import annotations

import platform
import subprocess
import sys
from pathlib import Path

import pytest

from acc_perception import allocator

_FAULTS = r'''
import resource, sys
import torch
torch.set_num_threads(1)
if sys.argv[1] == 'retain':
    from acc_perception.allocator import retain_freed_memory
    assert retain_freed_memory() == 'retained'
for i in range(30):
    if i == 10:     # the first blocks settle the heap (small allocations in between)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    block = torch.empty(48 * 2**20, dtype=torch.uint8)  # above glibc's mmap threshold
    block.fill_(1)                                      # touch every page
    del block
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
'''

glibc_only = pytest.mark.skipif(platform.libc_ver()[0] != 'glibc',
                                reason='the setting is glibc malloc\'s')


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, '-c', _FAULTS, mode], capture_output=True,
                         text=True, check=True, timeout=120)
    return int(out.stdout)


@glibc_only
def test_retained_memory_reuses_large_blocks_instead_of_faulting_them_in() -> None:
    # tensors of 48 MiB, as a training step allocates them, the last 20 counted: glibc
    # maps and unmaps each one, a fault per 4 KiB page (about 12,300 a block; torch
    # does not ask for huge pages unless told to); retained, the heap's pages are
    # reused once the first blocks have settled it
    default, retained = _faults('default'), _faults('retain')
    assert default > 20 * 12_000
    assert retained < 2 * 12_500


_RELEASE = r'''
import torch
from acc_perception.allocator import release_freed_memory, retain_freed_memory
assert retain_freed_memory() == 'retained'

def rss_mib():
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * 4096 / 2**20

before = rss_mib()
block = torch.empty(200 * 2**20, dtype=torch.uint8)
block.fill_(1)
del block
kept = rss_mib()
released = release_freed_memory()
print(kept - before, rss_mib() - before, released)
'''


@glibc_only
def test_release_hands_retained_pages_back_between_phases() -> None:
    """A 200 MiB block freed under the setting stays resident (the heap keeps it for
    the next step) until ``release_freed_memory``, which acc train calls between two
    members, gives its pages back."""
    out = subprocess.run([sys.executable, '-c', _RELEASE], capture_output=True, text=True,
                         check=True, timeout=120)
    kept, after, released = out.stdout.split()
    assert float(kept) > 190
    assert float(after) < 20
    assert released == 'True'


def test_release_says_no_where_the_c_library_is_not_glibc(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(platform, 'libc_ver', lambda: ('', ''))
    assert allocator.release_freed_memory() is False


def test_says_why_where_the_c_library_is_not_glibc(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(platform, 'libc_ver', lambda: ('', ''))
    assert allocator.retain_freed_memory() == 'not applied: the C library is not glibc'


def test_a_refused_value_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    class Refusing:
        def mallopt(self, param: int, value: int) -> int:
            return 0 if param == allocator.M_TRIM_THRESHOLD else 1

    monkeypatch.setattr(allocator, '_libc', lambda: Refusing())
    assert allocator.retain_freed_memory() == (
        f'not applied: glibc refused mallopt(-1, {allocator.TRIM_THRESHOLD_BYTES})')


@glibc_only
def test_training_writes_the_same_weights_with_and_without_it(tiny_dataset: Path,
                                                              tmp_path: Path) -> None:
    """``acc train`` both ways on the same data and seed: the same weight bytes."""
    weights = {}
    for mode in ('retain', 'default'):
        out = tmp_path / mode
        run = subprocess.run(
            [sys.executable, '-m', 'acc_bringup.cli', 'train', '--data', str(tiny_dataset),
             '--out', str(out), '--members', 'resnet_compact,mobilenet_v2_compact',
             '--epochs', '1', '--max-steps', '2', '--allocator', mode],
            capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        assert ('allocator: retained' if mode == 'retain'
                else 'allocator: glibc default') in run.stdout + run.stderr
        weights[mode] = (out / 'weights.safetensors').read_bytes()
    assert weights['retain'] == weights['default']


@glibc_only
def test_evaluation_predicts_the_same_bytes_with_and_without_it(
        tiny_checkpoint: Path, tiny_dataset: Path, tmp_path: Path) -> None:
    """``acc evaluate`` (batches of 64, as ``acc calibrate`` runs them) both ways on the
    same checkpoint and data: the allocator line logged, the same predictions."""
    predictions = {}
    for mode in ('retain', 'default'):
        out = tmp_path / f'{mode}.csv'
        run = subprocess.run(
            [sys.executable, '-m', 'acc_bringup.cli', 'evaluate', '--checkpoint',
             str(tiny_checkpoint), '--data', str(tiny_dataset), '--json',
             str(tmp_path / f'{mode}.json'), '--predictions', str(out), '--allocator', mode],
            capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        assert ('allocator: retained' if mode == 'retain'
                else 'allocator: glibc default') in run.stderr
        predictions[mode] = out.read_bytes()
    assert predictions['retain'] == predictions['default']
