"""The controller's compiled core: the modules every control tick runs through (the
prediction, the lead filter, the MPC and the supervisor), compiled by mypyc from these
same sources.

On this 3-step horizon a ``safe`` tick is mostly Python glue around one small OSQP solve,
so compiling that glue is what moves it (``acc bench`` measures both in one run: the
``tick_*`` entries and their ``*_pure_python`` baselines). There is one implementation:
mypyc compiles the ``.py`` files as they are, and a test compares the compiled and the
interpreted modules' plans to the bit.

Where it lives and when it is used:

- ``acc mpc native build`` (``make setup`` runs it) writes the
  extensions and a manifest to ``src/acc_controller/native/acc_controller/`` (git-ignored).
  It needs a C compiler and Python's headers; without them it fails with
  :class:`NativeBuildError` and everything runs interpreted.
- At import, ``acc_controller/__init__.py`` calls :func:`activate`: the compiled
  modules are put first on the package's search path only if the manifest names this
  interpreter's ABI, each source still has the digest it was compiled from (an edited
  ``.py`` is never shadowed by an old build), and the shared library loads. Otherwise the
  ``.py`` modules are used, and :data:`acc_controller.NATIVE` says why.
- ``ACC_CONTROLLER_NATIVE=0`` in the environment keeps the interpreted modules (the
  benchmark's baseline, and the test that both agree).

``controller_node`` logs which core it runs and its diagnostics carry it
(``controller_core``).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.machinery
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from acc_controller.errors import ControllerError

PACKAGE = 'acc_controller'
NATIVE_MODULES = ('prediction', 'lead_filter', 'mpc', 'supervisor')
"""The modules compiled (in import order). Everything else in the package stays Python."""

GROUP = f'{PACKAGE}._native'
"""mypyc's group name: its shared library is ``acc_controller._native__mypyc``, inside the
package, so nothing is added to ``sys.path``."""

ENV_SWITCH = 'ACC_CONTROLLER_NATIVE'
"""Environment variable: ``0`` keeps the interpreted modules even where a build exists."""

MANIFEST = 'manifest.json'


class NativeBuildError(ControllerError):
    """The compiled core could not be built (no C compiler, no Python headers, or mypyc
    rejected a module); the message carries the end of mypyc's output."""


@dataclass(frozen=True)
class NativeState:
    """Which core the package runs: ``active`` (compiled) or not, and why, in words."""

    active: bool
    reason: str

    @property
    def core(self) -> str:
        """``native`` or ``python``: the diagnostics' ``controller_core`` value."""
        return 'native' if self.active else 'python'


def package_dir() -> Path:
    """The package's source directory (where the ``.py`` files are)."""
    return Path(__file__).resolve().parent


def default_native_dir() -> Path:
    """Where the build goes and :func:`activate` looks: ``src/acc_controller/native/
    acc_controller`` beside the package's sources."""
    return package_dir().parent / 'native' / PACKAGE


def source_digests(src: Path | None = None) -> dict[str, str]:
    """SHA-256 of each compiled module's source, by module name."""
    src = src or package_dir()
    return {name: hashlib.sha256((src / f'{name}.py').read_bytes()).hexdigest()
            for name in NATIVE_MODULES}


def _abi_tag() -> str:
    """The extension suffix of this interpreter (e.g. ``.cpython-311-x86_64-linux-gnu.so``):
    a build for another Python or platform is not loaded."""
    return importlib.machinery.EXTENSION_SUFFIXES[0]


def activate(package_path: list[str], native: Path | None = None) -> NativeState:
    """Put the compiled modules first on ``package_path`` (the package's ``__path__``)
    when they are present, current and loadable; else leave it and say why. Never
    raises: any failure means the interpreted modules."""
    if os.environ.get(ENV_SWITCH, '1').strip() == '0':
        return NativeState(False, f'interpreted: {ENV_SWITCH}=0')
    native = native or default_native_dir()
    try:
        manifest = json.loads((native / MANIFEST).read_text())
    except FileNotFoundError:
        return NativeState(False, 'interpreted: no compiled core built '
                                  '(acc mpc native build)')
    except (OSError, ValueError) as exc:
        return NativeState(False, f'interpreted: unreadable manifest ({exc})')
    if manifest.get('abi') != _abi_tag():
        return NativeState(False, f"interpreted: compiled for {manifest.get('abi')}, "
                                  f'this interpreter loads {_abi_tag()}')
    try:
        current = source_digests()
    except OSError as exc:
        return NativeState(False, f'interpreted: sources unreadable ({exc})')
    stale = [name for name in NATIVE_MODULES
             if manifest.get('sources', {}).get(name) != current[name]]
    if stale:
        return NativeState(False, 'interpreted: the compiled core is stale '
                                  f"({', '.join(f'{n}.py' for n in stale)} changed since "
                                  'its build; rebuild with acc mpc native build)')
    missing = [n for n in (*NATIVE_MODULES, '_native__mypyc')
               if not (native / f'{n}{_abi_tag()}').is_file()]
    if missing:
        return NativeState(False, f"interpreted: build incomplete ({', '.join(missing)})")
    package_path.insert(0, str(native))
    try:
        importlib.import_module(f'{GROUP}__mypyc')
    except ImportError as exc:
        package_path.remove(str(native))
        return NativeState(False, f'interpreted: the compiled core does not load ({exc})')
    return NativeState(True, f"native: {', '.join(NATIVE_MODULES)} compiled by mypyc "
                             f"{manifest.get('mypy', '?')}")


_SETUP = '''
import sys
from setuptools import setup
from mypyc.build import mypycify
setup(name="acc_controller_native", script_args=["build_ext", "--inplace"],
      ext_modules=mypycify(sys.argv[1:], opt_level="3", group_name="{group}"))
'''

_MYPY_INI = '''[mypy]
ignore_missing_imports = True
'''


def build(out: Path | None = None, *, log: Path | None = None) -> Path:
    """Compile :data:`NATIVE_MODULES` from the current sources into ``out`` (default
    :func:`default_native_dir`), replacing what is there only once the build succeeded;
    return ``out``. mypyc's output goes to ``log`` when given.

    Raises:
        NativeBuildError: when mypyc or the C compiler fails.
    """
    out = out or default_native_dir()
    import mypy.version  # the build tool, not needed at run time

    msgs_src = Path(importlib.import_module('acc_msgs_py').__file__ or '').resolve().parents[1]
    with tempfile.TemporaryDirectory(prefix='acc_native_') as tmp:
        work = Path(tmp)
        shutil.copytree(package_dir(), work / PACKAGE,
                        ignore=shutil.ignore_patterns('__pycache__', '*.so'))
        (work / 'mypy.ini').write_text(_MYPY_INI)
        args = ['--config-file', 'mypy.ini', *(f'{PACKAGE}/{n}.py' for n in NATIVE_MODULES)]
        env = {**os.environ, 'MYPYPATH': str(msgs_src), ENV_SWITCH: '0'}
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, '-c', _SETUP.format(group=GROUP), *args],
                              cwd=work, env=env, capture_output=True, text=True, check=False)
        if log is not None:
            log.write_text(proc.stdout + proc.stderr)
        if proc.returncode != 0:
            tail = '\n'.join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
            raise NativeBuildError(f'mypyc failed (exit {proc.returncode}):\n{tail}')
        staged = out.with_name(out.name + '.new')
        shutil.rmtree(staged, ignore_errors=True)
        staged.mkdir(parents=True)
        for name in (*NATIVE_MODULES, '_native__mypyc'):
            built = work / PACKAGE / f'{name}{_abi_tag()}'
            if not built.is_file():
                raise NativeBuildError(f'mypyc reported success but wrote no {built.name}')
            shutil.copy2(built, staged / built.name)
        manifest = {'abi': _abi_tag(), 'mypy': mypy.version.__version__,
                    'python': sys.version.split()[0], 'sources': source_digests(),
                    'build_s': round(time.monotonic() - t0, 1)}
        (staged / MANIFEST).write_text(json.dumps(manifest, indent=1) + '\n')
    shutil.rmtree(out, ignore_errors=True)
    staged.rename(out)
    return out


def run_cli(action: str, *, allow_failure: bool = False) -> int:
    """``acc mpc native build|status``: build the core, or print which one this process
    runs. A failed build exits 1, or 0 with ``allow_failure`` (``make setup``: the
    interpreted modules then run, and say so)."""
    if action == 'status':
        from acc_controller import NATIVE
        print(NATIVE.reason)
        return 0
    try:
        where = build()
    except NativeBuildError as exc:
        print(f'acc mpc native: {exc}\nThe controller runs its interpreted modules.',
              file=sys.stderr)
        return 0 if allow_failure else 1
    print(f'acc mpc native: compiled core built in {where}')
    return 0
