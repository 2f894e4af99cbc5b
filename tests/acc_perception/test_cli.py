"""``acc_perception.cli``'s allocator choice: ``--allocator auto`` takes the preset's
(``TrainConfig.retain_memory``), an explicit value wins, and the log line says which and
why. The setting itself is never applied to the test process (it cannot be undone):
``retain_freed_memory`` is replaced by a recorder."""

from __future__ import annotations

import argparse

import pytest

from acc_perception import allocator
from acc_perception.cli import add_allocator_argument, apply_allocator
from acc_perception.train import PRESETS


@pytest.fixture
def applied(monkeypatch: pytest.MonkeyPatch) -> list[bool]:
    calls: list[bool] = []

    def fake() -> str:
        calls.append(True)
        return 'retained'

    monkeypatch.setattr(allocator, 'retain_freed_memory', fake)
    return calls


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_allocator_argument(p, 'step')
    return p.parse_args(list(argv))


def test_auto_is_the_default_and_takes_each_presets_choice(applied: list[bool]) -> None:
    assert PRESETS['compact'].retain_memory and PRESETS['long_range'].retain_memory
    assert not PRESETS['paper'].retain_memory
    assert apply_allocator(_args(), 'compact') == (
        "allocator: retained (the compact preset's choice, --allocator auto)")
    assert applied == [True]
    assert apply_allocator(_args(), 'paper') == (
        "allocator: glibc default (the paper preset's choice, --allocator auto)")
    assert applied == [True]        # not applied for the paper preset


def test_an_explicit_choice_wins_over_the_presets(applied: list[bool]) -> None:
    assert apply_allocator(_args('--allocator', 'retain'), 'paper') == (
        'allocator: retained (--allocator retain)')
    assert apply_allocator(_args('--allocator', 'default'), 'compact') == (
        'allocator: glibc default (--allocator default)')
    assert applied == [True]


def test_auto_without_a_known_preset_leaves_glibc_and_says_so(applied: list[bool]) -> None:
    assert apply_allocator(_args(), None) == (
        "allocator: glibc default (--allocator auto: no preset's choice for None)")
    assert apply_allocator(_args(), 'legacy') == (
        "allocator: glibc default (--allocator auto: no preset's choice for 'legacy')")
    assert applied == []


def test_unknown_values_are_refused() -> None:
    with pytest.raises(SystemExit):
        _args('--allocator', 'jemalloc')
