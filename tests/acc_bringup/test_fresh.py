"""``in_fresh_process``: the result and the thread count come back, an exception is
raised as it is, and a process that dies is a named error instead of a hang."""

from __future__ import annotations

import math
import os
import threading

import pytest
import torch

from acc_bringup.benchmarks.fresh import in_fresh_process
from acc_bringup.errors import BenchError


def test_result_and_thread_count_come_back() -> None:
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)        # not the child's default on a multi-core machine
        assert in_fresh_process(torch.get_num_threads) == 1
    finally:
        torch.set_num_threads(before)
    assert in_fresh_process(math.hypot, 3.0, 4.0) == 5.0


def test_an_exception_is_raised_as_it_is() -> None:
    with pytest.raises(ValueError, match='math domain error'):
        in_fresh_process(math.sqrt, -1.0)


def test_a_process_that_dies_is_a_named_error() -> None:
    """``multiprocessing.Pool.apply`` waits forever here (checked by hand: stopped by a
    20 s timeout), so the call runs in a thread the test gives 60 s."""
    caught: list[BaseException] = []

    def call() -> None:
        try:
            in_fresh_process(os._exit, 3)
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            caught.append(exc)

    worker = threading.Thread(target=call, daemon=True)
    worker.start()
    worker.join(60.0)
    assert not worker.is_alive(), 'in_fresh_process hung on a dead process'
    assert len(caught) == 1 and isinstance(caught[0], BenchError)
    assert '_exit: its process died before it returned' in str(caught[0])
