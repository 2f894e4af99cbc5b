"""The compiled controller core (``acc_controller.native``): built where a C compiler
exists, never used when stale or foreign, and giving the interpreted modules' plans to
the bit."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from acc_controller import NATIVE, native
from acc_controller.native import (
    ENV_SWITCH,
    MANIFEST,
    NATIVE_MODULES,
    NativeBuildError,
    activate,
    source_digests,
)

CAN_COMPILE = bool(shutil.which('cc') or shutil.which('gcc')) and \
    (Path(sysconfig.get_paths()['include']) / 'Python.h').is_file()


def test_the_core_is_compiled_wherever_it_can_be() -> None:
    """make setup builds it; on a machine with a C compiler and Python's headers (CI's)
    the tests must run the compiled core, or a failed build would pass unnoticed."""
    if os.environ.get(ENV_SWITCH, '1') == '0':
        assert not NATIVE.active and NATIVE.core == 'python'
    elif CAN_COMPILE:
        assert NATIVE.active, NATIVE.reason
        import acc_controller.mpc
        import acc_controller.supervisor
        for mod in (acc_controller.mpc, acc_controller.supervisor):
            assert (mod.__file__ or '').endswith(native._abi_tag()), mod.__file__
        assert NATIVE.core == 'native'
    else:
        assert not NATIVE.active and NATIVE.reason.startswith('interpreted')


def _fake_build(tmp_path: Path, **manifest: object) -> Path:
    """A native directory with a manifest (current digests and ABI unless overridden)
    and empty stand-ins for the extensions."""
    out = tmp_path / 'native'
    out.mkdir()
    body = {'abi': native._abi_tag(), 'mypy': 'x', 'sources': source_digests()}
    body.update(manifest)
    (out / MANIFEST).write_text(json.dumps(body))
    for name in (*NATIVE_MODULES, '_native__mypyc'):
        (out / f'{name}{native._abi_tag()}').write_bytes(b'')
    return out


@pytest.mark.parametrize(('change', 'reason'), [
    ({'sources': {name: '0' * 64 for name in NATIVE_MODULES}}, 'stale'),
    ({'abi': '.cpython-99-foreign.so'}, 'compiled for .cpython-99-foreign.so'),
])
def test_a_stale_or_foreign_build_is_never_loaded(tmp_path: Path, change: dict[str, object],
                                                  reason: str) -> None:
    path = ['/pkg']
    state = activate(path, _fake_build(tmp_path, **change))
    assert not state.active and reason in state.reason and path == ['/pkg']


def test_one_edited_source_is_named(tmp_path: Path) -> None:
    digests = source_digests()
    digests['mpc'] = 'f' * 64
    state = activate([], _fake_build(tmp_path, sources=digests))
    assert not state.active and 'mpc.py changed' in state.reason
    assert 'supervisor.py' not in state.reason


def test_missing_unreadable_incomplete_or_unloadable(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    path: list[str] = []
    assert 'no compiled core built' in activate(path, tmp_path / 'absent').reason
    bad = tmp_path / 'bad'
    bad.mkdir()
    (bad / MANIFEST).write_text('{not json')
    assert 'unreadable manifest' in activate(path, bad).reason
    out = _fake_build(tmp_path)
    (out / f'mpc{native._abi_tag()}').unlink()
    assert 'build incomplete (mpc)' in activate(path, out).reason
    # present and current, but the shared library is an empty file: it does not load,
    # and the path is restored
    (out / f'mpc{native._abi_tag()}').write_bytes(b'')
    monkeypatch.setattr(native, 'GROUP', 'acc_native_test_absent._native')
    state = activate(path, out)
    assert not state.active and 'does not load' in state.reason and path == []
    monkeypatch.setenv(ENV_SWITCH, '0')
    assert activate(path, out).reason == f'interpreted: {ENV_SWITCH}=0'


def test_a_failed_build_is_a_named_error_and_keeps_the_old_build(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / 'native' / 'acc_controller'
    out.mkdir(parents=True)
    (out / 'keep').write_text('old build')

    def failing(*_a: object, **_k: object) -> subprocess.CompletedProcess[str]:
        return subprocess.CompletedProcess([], 1, 'compiling...\n', 'error: cc not found\n')

    monkeypatch.setattr(native.subprocess, 'run', failing)
    with pytest.raises(NativeBuildError, match='exit 1'):
        native.build(out)
    assert (out / 'keep').read_text() == 'old build'


def test_cli_status_and_failed_build(monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert native.run_cli('status') == 0
    assert capsys.readouterr().out.strip() == NATIVE.reason

    def broken(*_a: object, **_k: object) -> Path:
        raise NativeBuildError('mypyc failed (exit 1): no compiler')

    monkeypatch.setattr(native, 'build', broken)
    assert native.run_cli('build') == 1
    assert native.run_cli('build', allow_failure=True) == 0
    assert 'interpreted modules' in capsys.readouterr().err


# Closed-loop car following through the supervisor (both profiles), plus direct solves
# of random and absurd problems: every command, status, lead state and error message,
# printed exactly (repr of every float)
_TRACE = r'''
import json, math, sys
from dataclasses import replace
import numpy as np
from acc_controller import NATIVE
from acc_controller.errors import ControllerError
from acc_controller.mpc import MpcInput, StochasticMpc
from acc_controller.params import MpcParams
from acc_controller.prediction import Estimate
from acc_controller.profiles import profile_params
from acc_controller.supervisor import Supervisor, SupervisorParams
out = [NATIVE.core]
NS = 10**9
for profile in ('safe', 'paper'):
    rng = np.random.default_rng(3)
    sup = Supervisor(profile_params(profile), SupervisorParams(set_speed_mps=25.0))
    gap, v, v_lead, a, err = 22.0, 20.0, 20.0, 0.0, 0.0
    for k in range(900):                      # 30 Hz frames, 30 s
        t = k * NS // 30
        v_lead = max(0.0, 20.0 + 6.0 * math.sin(k / 90.0) - (8.0 if 300 < k < 420 else 0.0))
        err = 0.9 * err + rng.normal(0.0, 0.13)
        try:
            sup.add_estimate(t, max(gap + err, 0.05), 0.09)
        except ControllerError as exc:
            out.append(f'rejected {exc}')
        sup.set_speed(t, v)
        out += [repr(r.state) for r in sup.fuse_ready()]
        if k % 15 == 0:
            r = sup.tick(t)
            a = r.accel_mps2
            plan = r.mpc and replace(r.mpc, solve_time_us=0.0)     # not the timing
            out.append(f'{r.status.value} {a!r} {r.detail} {plan!r} {r.lead!r}')
        gap += (v_lead - v) / 30.0
        v = max(0.0, v + a / 30.0)
for slack in ('priority', 'paper'):
    mpc = StochasticMpc(MpcParams(slack=slack, prediction='exact'))
    rng = np.random.default_rng(5)
    for _ in range(300):
        d = float(rng.uniform(-5.0, 60.0))
        s2 = float(rng.choice([0.0, 0.01, 4.0, 400.0, -1.0, float('nan')]))
        try:
            res = mpc.solve(MpcInput(Estimate(d + float(rng.normal(0, 3)), abs(s2)),
                                     Estimate(d, s2), float(rng.uniform(-6, 3)),
                                     float(rng.uniform(-1, 60)), float(rng.uniform(0, 40))))
            out.append(repr(res.as_dict() | {'solve_time_us': 0}))
        except ControllerError as exc:
            out.append(f'{type(exc).__name__} {exc}')
print(json.dumps(out))
'''


def _trace(native_on: bool) -> list[str]:
    env = {**os.environ, ENV_SWITCH: '1' if native_on else '0'}
    proc = subprocess.run([sys.executable, '-c', _TRACE], env=env, capture_output=True,
                          text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out: list[str] = json.loads(proc.stdout)
    return out


def test_compiled_and_interpreted_cores_plan_the_same_to_the_bit() -> None:
    if not NATIVE.active:
        assert not CAN_COMPILE, NATIVE.reason     # a machine that can build it must
        pytest.skip(f'no compiled core on this machine: {NATIVE.reason}')
    compiled, interpreted = _trace(True), _trace(False)
    assert compiled[0] == 'native' and interpreted[0] == 'python'
    assert len(compiled) > 1500
    assert any("'status': 'fallback" in line for line in compiled)   # the fallback ran
    assert any(line.startswith('InputError') for line in compiled)  # and the input checks
    mismatch = [(i, c, p) for i, (c, p) in enumerate(zip(compiled, interpreted, strict=True))
                if i and c != p]
    assert not mismatch, mismatch[:3]
