"""The compiled controller core (``acc_controller.native``): built where a C compiler
exists, never used when stale or foreign, and giving the interpreted modules' plans to
the bit."""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from acc_controller import NATIVE, native
from acc_controller.native import (
    DEPENDENCIES,
    ENV_SWITCH,
    MANIFEST,
    NATIVE_MODULES,
    PACKAGE,
    NativeBuildError,
    activate,
    digest_files,
    source_digests,
    source_root,
)

CAN_COMPILE = native.can_compile()
ROOT = Path(__file__).resolve().parents[2]


def test_the_core_is_compiled_wherever_it_can_be() -> None:
    """make setup builds it; on a machine with a C compiler and Python's headers (CI's)
    the tests must run the compiled core, or a failed build would pass unnoticed."""
    if os.environ.get(ENV_SWITCH, '1').lower() in native._OFF:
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
    and copies of the real libraries where they exist (else empty files)."""
    out = tmp_path / 'native'
    out.mkdir(parents=True)
    body = {'abi': native._abi_tag(), 'mypy': 'x', 'sources': source_digests()}
    body.update(manifest)
    (out / MANIFEST).write_text(json.dumps(body))
    for name in (*NATIVE_MODULES, '_native__mypyc'):
        real = native.default_native_dir() / f'{name}{native._abi_tag()}'
        (out / real.name).write_bytes(real.read_bytes() if real.is_file() else b'')
    return out


@pytest.mark.parametrize(('change', 'reason'), [
    ({'sources': {rel: '0' * 64 for rel in digest_files()}}, 'stale'),
    ({'abi': '.cpython-99-foreign.so'}, 'compiled for .cpython-99-foreign.so'),
])
def test_a_stale_or_foreign_build_is_never_loaded(tmp_path: Path, change: dict[str, object],
                                                  reason: str) -> None:
    path = ['/pkg']
    state = activate(path, _fake_build(tmp_path, **change))
    assert not state.active and reason in state.reason and path == ['/pkg']


def test_one_edited_source_is_named(tmp_path: Path) -> None:
    for edited in ('acc_controller/mpc.py', 'acc_msgs_py/validate.py'):
        digests = source_digests()
        digests[edited] = 'f' * 64
        state = activate([], _fake_build(tmp_path / edited.replace('/', '_'),
                                         sources=digests))
        assert not state.active and f'({edited} changed' in state.reason
        assert 'supervisor.py' not in state.reason


def test_the_digest_covers_every_project_module_the_core_imports() -> None:
    """mypyc compiles calls into these against their types: an edit there must make an
    old build stale. And make setup rebuilds on exactly the same files."""
    imported = set()
    for name in NATIVE_MODULES:
        tree = ast.parse((native.package_dir() / f'{name}.py').read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and \
                    node.module.split('.')[0] in ('acc_controller', 'acc_msgs_py'):
                parts = node.module.split('.')
                mod = f'{parts[0]}/{parts[1]}.py' if len(parts) > 1 else f'{parts[0]}/__init__.py'
                imported.add(mod)
                for alias in node.names:    # from acc_msgs_py import contract
                    sub = f'{parts[0]}/{alias.name}.py'
                    if len(parts) == 1 and (source_root(parts[0]) / sub).is_file():
                        imported.add(sub)
    compiled = {f'acc_controller/{n}.py' for n in NATIVE_MODULES}
    assert imported - compiled == set(DEPENDENCIES)
    make = (ROOT / 'Makefile').read_text()
    listed = re.search(r'^NATIVE_SOURCES := (.+?)\n\n', make, re.S | re.M)
    assert listed is not None
    files = set()
    for mods, folder in re.findall(r'\$\(foreach m,([^,]+),(src/[^)]+)/\$\(m\)\.py\)',
                                   listed.group(1)):
        files |= {f'{folder.split("/")[-1]}/{m}.py' for m in mods.split()}
    assert files == set(digest_files())


def test_missing_unreadable_incomplete_or_unloadable(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    path: list[str] = []
    assert 'no compiled core built' in activate(path, tmp_path / 'absent').reason
    bad = tmp_path / 'bad'
    bad.mkdir()
    for text, reason in (('{not json', 'unreadable manifest'), ('[]', 'malformed manifest'),
                         ('{"abi": "x", "sources": null}', 'malformed manifest')):
        (bad / MANIFEST).write_text(text)
        assert reason in activate(path, bad).reason
    out = _fake_build(tmp_path)
    (out / f'mpc{native._abi_tag()}').unlink()
    assert 'build incomplete (mpc' in activate(path, out).reason
    # every file present and current, but an empty mpc extension: it does not load
    (out / f'mpc{native._abi_tag()}').write_bytes(b'')
    state = activate(path, out)
    assert not state.active and 'does not load' in state.reason and path == []
    assert path == []
    for off in ('0', 'false', 'OFF'):
        monkeypatch.setenv(ENV_SWITCH, off)
        assert activate(path, out).reason == f'interpreted: {ENV_SWITCH}={off}'


def test_an_installed_copy_builds_inside_its_own_package(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """A colcon or pip install (no setup.py beside the package) keeps its build in the
    package's _native folder; until one is built there it runs interpreted and says how
    to build it."""
    monkeypatch.setattr(native, 'is_source_checkout', lambda: False)
    assert native.default_native_dir() == native.package_dir() / native.INSTALLED_DIR
    assert not native.default_native_dir().exists()
    path: list[str] = []
    state = activate(path)
    assert not state.active and path == []
    assert state.reason == 'interpreted: no compiled core built (acc mpc native build)'
    monkeypatch.setattr(native, 'is_source_checkout', lambda: True)
    assert native.default_native_dir() == ROOT / 'src' / 'acc_controller' / 'native' / PACKAGE


def test_a_build_without_mypy_is_a_named_error(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(native, 'can_compile', lambda: True)
    monkeypatch.setattr(importlib.util, 'find_spec',
                        lambda name, *a: None if name == 'mypy' else real(name, *a))
    with pytest.raises(NativeBuildError, match='mypy, the build tool, is not installed'):
        native.build(tmp_path / 'out')
    assert not (tmp_path / 'out').exists()


def test_a_library_that_fails_to_import_restores_the_path(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The real build's libraries pass the load check; a shared library that then fails
    to import as a module leaves the package path as it was."""
    if not NATIVE.active:
        pytest.skip(f'needs a compiled core: {NATIVE.reason}')
    monkeypatch.setattr(native, 'GROUP', 'acc_native_test_absent._native')
    path = ['/pkg']
    state = activate(path, native.default_native_dir())
    assert not state.active and 'does not load' in state.reason and path == ['/pkg']


def test_a_failed_build_is_a_named_error_and_keeps_the_old_build(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / 'native' / 'acc_controller'
    out.mkdir(parents=True)
    (out / 'keep').write_text('old build')

    def failing(*_a: object, **_k: object) -> subprocess.CompletedProcess[str]:
        return subprocess.CompletedProcess([], 1, 'compiling...\n', 'error: cc not found\n')

    monkeypatch.setattr(native, 'can_compile', lambda: True)
    monkeypatch.setattr(native.subprocess, 'run', failing)
    with pytest.raises(NativeBuildError, match='exit 1'):
        native.build(out)
    assert (out / 'keep').read_text() == 'old build'
    monkeypatch.setattr(native, 'can_compile', lambda: False)
    with pytest.raises(NativeBuildError, match='no C compiler'):
        native.build(out)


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
