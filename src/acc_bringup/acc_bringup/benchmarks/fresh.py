"""One benchmark in a fresh interpreter, with this process's torch thread count.

The inference and training sections measure each model in a new, spawned process, so
that no model's graphs, thread pools or allocations affect another's figures. A child
can die without raising (the kernel's out-of-memory killer: the paper preset's training
needs about 18 GiB), and ``multiprocessing.Pool.apply`` then waits forever for a result
that never comes; ``concurrent.futures`` notices the death, and :func:`in_fresh_process`
turns it into a named error.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from acc_bringup.errors import BenchError

T = TypeVar('T')


def _with_threads(threads: int, fn: Callable[..., T], args: tuple[Any, ...],
                  kwargs: dict[str, Any]) -> T:
    import torch

    torch.set_num_threads(threads)
    return fn(*args, **kwargs)


def in_fresh_process(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``fn(*args, **kwargs)`` in a new spawned interpreter that uses as many torch
    threads as this one (``fn`` and its arguments must pickle: a module-level function).

    Raises:
        BenchError: when the process died before returning (killed, out of memory, a
            crash in native code); an exception ``fn`` raises is raised as it is.
    """
    import torch

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn')) as pool:
        future = pool.submit(_with_threads, torch.get_num_threads(), fn, args, kwargs)
        try:
            return future.result()
        except BrokenProcessPool as exc:
            raise BenchError(f'{getattr(fn, "__name__", fn)}: its process died before it '
                             'returned (killed, e.g. by the out-of-memory killer, or a '
                             'crash in native code)') from exc
