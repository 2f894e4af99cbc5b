"""The controller's compiled core: the modules every control tick runs through (the
prediction, the lead filter, the MPC and the supervisor), compiled by mypyc from these
same sources.

On this 3-step horizon a ``safe`` tick is mostly Python glue around one small OSQP solve,
so compiling that glue is what moves it (``acc bench`` measures both in one run: the
``tick_*`` entries and their ``*_pure_python`` baselines). There is one implementation:
mypyc compiles the ``.py`` files as they are, and a test compares the compiled and the
interpreted modules' plans to the bit.

Where it lives and when it is used:

- ``acc mpc native build`` writes the extensions and a manifest to
  :func:`default_native_dir`: ``src/acc_controller/native/acc_controller/`` (git-ignored)
  in a source checkout, where ``make setup`` runs it, and ``acc_controller/_native/``
  inside an installed copy (a colcon or pip install, which copies only the ``.py``
  files), where the integrator runs it once after the install. It needs a C compiler,
  Python's headers and mypy (the build tool); without them, or without write access to
  that folder, it fails with :class:`NativeBuildError` and everything runs interpreted.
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

import contextlib
import ctypes
import fcntl
import hashlib
import importlib
import importlib.machinery
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from acc_controller.errors import ControllerError

PACKAGE = 'acc_controller'
NATIVE_MODULES = ('prediction', 'lead_filter', 'mpc', 'supervisor')
"""The modules compiled (in import order). Everything else in the package stays Python."""

GROUP = f'{PACKAGE}._native'
"""mypyc's group name: its shared library is ``acc_controller._native__mypyc``, inside the
package, so nothing is added to ``sys.path``."""

DEPENDENCIES = ('acc_controller/errors.py', 'acc_controller/idm.py', 'acc_controller/params.py',
                'acc_msgs_py/__init__.py', 'acc_msgs_py/contract.py',
                'acc_msgs_py/lead_status.py', 'acc_msgs_py/validate.py')
"""The project modules the compiled ones import: mypyc compiles calls into them against
their types, so their sources are part of the build's digest too (a test checks this
list against the compiled modules' imports)."""

ENV_SWITCH = 'ACC_CONTROLLER_NATIVE'
"""Environment variable: ``0`` (or ``false``, ``off``, ``no``) keeps the interpreted
modules even where a build exists."""

_OFF = ('0', 'false', 'off', 'no')

MANIFEST = 'manifest.json'

INSTALLED_DIR = '_native'
"""In an installed copy, the build's folder inside the package (see
:func:`default_native_dir`)."""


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
    """Where the build goes and :func:`activate` looks: in a source checkout
    ``src/acc_controller/native/acc_controller`` beside the package's sources (kept out of
    the package, which setup.py installs whole); in an installed copy the package's own
    :data:`INSTALLED_DIR` folder, so every install has a build of its own sources and
    removing the install removes it."""
    if is_source_checkout():
        return package_dir().parent / 'native' / PACKAGE
    return package_dir() / INSTALLED_DIR


def source_root(package: str) -> Path:
    """The folder holding ``package``'s source folder, found without importing it (for
    this package: its own, never the build folder :func:`activate` put first on its
    path)."""
    if package == PACKAGE:
        return package_dir().parent
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(f'no package {package}')
    return Path(next(iter(spec.submodule_search_locations))).resolve().parent


def digest_files() -> tuple[str, ...]:
    """Every source the build depends on, as ``package/module.py``."""
    return (*(f'{PACKAGE}/{n}.py' for n in NATIVE_MODULES), *DEPENDENCIES)


def source_digests(roots: dict[str, Path] | None = None) -> dict[str, str]:
    """SHA-256 of every file of :func:`digest_files`, by its ``package/module.py`` name;
    ``roots`` maps a package to the folder holding it (default: where it is installed)."""
    roots = roots or {}
    out = {}
    for rel in digest_files():
        package = rel.split('/')[0]
        root = roots.get(package) or source_root(package)
        out[rel] = hashlib.sha256((root / rel).read_bytes()).hexdigest()
    return out


def is_source_checkout() -> bool:
    """Whether the package runs from its source folder (an editable install, as ``make
    setup`` makes, or colcon's ``--symlink-install``) rather than from an installed copy
    of its ``.py`` files (a colcon or pip install)."""
    return (package_dir().parent / 'setup.py').is_file()


def compiler() -> str | None:
    """The C compiler setuptools will call (``sysconfig``'s ``CC``), if it is on PATH."""
    cc = (sysconfig.get_config_var('CC') or 'cc').split()
    return shutil.which(cc[0]) if cc else None


def can_compile() -> bool:
    """A C compiler and this Python's headers are present."""
    include = Path(sysconfig.get_paths()['include'])
    return compiler() is not None and (include / 'Python.h').is_file()


def _abi_tag() -> str:
    """The extension suffix of this interpreter (e.g. ``.cpython-311-x86_64-linux-gnu.so``):
    a build for another Python or platform is not loaded."""
    return importlib.machinery.EXTENSION_SUFFIXES[0]


def activate(package_path: list[str], native: Path | None = None) -> NativeState:
    """Put the compiled modules first on ``package_path`` (the package's ``__path__``)
    when they are present, current and loadable; else leave it and say why. Never
    raises: any failure means the interpreted modules."""
    if os.environ.get(ENV_SWITCH, '1').strip().lower() in _OFF:
        return NativeState(False, f'interpreted: {ENV_SWITCH}={os.environ[ENV_SWITCH]}')
    native = native or default_native_dir()
    try:
        problem = _check_build(native)
    except Exception as exc:        # noqa: BLE001 - whatever is wrong, run interpreted
        problem = f'the build cannot be checked ({type(exc).__name__}: {exc})'
    if problem is not None:
        return NativeState(False, f'interpreted: {problem}')
    entry = str(native)
    package_path.insert(0, entry)
    try:
        importlib.import_module(f'{GROUP}__mypyc')
    except Exception as exc:        # noqa: BLE001 - any failure: the interpreted modules
        package_path.remove(entry)
        return NativeState(False, f'interpreted: the compiled core does not load ({exc})')
    manifest = json.loads((native / MANIFEST).read_text())
    return NativeState(True, f"native: {', '.join(NATIVE_MODULES)} compiled by mypyc "
                             f"{manifest.get('mypy', '?')}")


def _check_build(native: Path) -> str | None:
    """Why the build in ``native`` must not be used, or None when it may."""
    try:
        manifest = json.loads((native / MANIFEST).read_text())
    except FileNotFoundError:
        return 'no compiled core built (acc mpc native build)'
    except (OSError, ValueError) as exc:
        return f'unreadable manifest ({exc})'
    if not isinstance(manifest, dict) or not isinstance(manifest.get('sources'), dict):
        return 'malformed manifest (rebuild with acc mpc native build)'
    if manifest.get('abi') != _abi_tag():
        return f"compiled for {manifest.get('abi')}, this interpreter loads {_abi_tag()}"
    current = source_digests()
    stale = [rel for rel in digest_files() if manifest['sources'].get(rel) != current[rel]]
    if stale:
        return (f"the compiled core is stale ({', '.join(stale)} changed since its build; "
                'rebuild with acc mpc native build)')
    libs = [native / f'{n}{_abi_tag()}' for n in (*NATIVE_MODULES, '_native__mypyc')]
    missing = [lib.name for lib in libs if not lib.is_file()]
    if missing:
        return f"build incomplete ({', '.join(missing)} missing)"
    for lib in libs:       # each loads as a shared object (its Python module is not run)
        try:
            ctypes.CDLL(str(lib), mode=os.RTLD_LAZY | os.RTLD_LOCAL)
        except OSError as exc:
            return f'{lib.name} does not load ({exc})'
    return None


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


@contextlib.contextmanager
def _build_lock(out: Path) -> Iterator[None]:
    """One build at a time per build folder (a second waits for the first)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.parent / '.build-lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def build(out: Path | None = None, *, log: Path | None = None) -> Path:
    """Compile :data:`NATIVE_MODULES` into ``out`` (default :func:`default_native_dir`)
    from a copy of the sources, whose digests the manifest records; replace what is
    there only once the build succeeded; return ``out``. mypyc's output goes to ``log``
    when given.

    Raises:
        NativeBuildError: without a C compiler, Python's headers or mypy, when ``out``
            cannot be written (a read-only install), or when mypyc or the compiler fails.
    """
    if not can_compile():
        raise NativeBuildError(f'no C compiler ({sysconfig.get_config_var("CC")}) or no '
                               f'Python.h under {sysconfig.get_paths()["include"]}')
    if importlib.util.find_spec('mypy') is None:
        raise NativeBuildError('mypy, the build tool, is not installed (pip install the '
                               'mypy of requirements.txt)')
    out = out or default_native_dir()
    try:
        with _build_lock(out):
            return _build(out, log)
    except OSError as exc:
        raise NativeBuildError(f'build failed: {exc}') from exc


def _build(out: Path, log: Path | None) -> Path:
    import mypy.version  # the build tool, not needed at run time

    with tempfile.TemporaryDirectory(prefix='acc_native_') as tmp:
        work = Path(tmp)
        for package in {rel.split('/')[0] for rel in digest_files()}:
            shutil.copytree(source_root(package) / package, work / package,
                            ignore=shutil.ignore_patterns('__pycache__', '*.so', INSTALLED_DIR,
                                                      f'{INSTALLED_DIR}.*', '.build-lock'))
        digests = source_digests({p: work for p in (PACKAGE, 'acc_msgs_py')})
        (work / 'mypy.ini').write_text(_MYPY_INI)
        args = ['--config-file', 'mypy.ini', *(f'{PACKAGE}/{n}.py' for n in NATIVE_MODULES)]
        # both packages are in the work folder; nothing else of the project is looked up
        env = {k: v for k, v in os.environ.items() if k != 'MYPYPATH'} | {ENV_SWITCH: '0'}
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, '-c', _SETUP.format(group=GROUP), *args],
                              cwd=work, env=env, capture_output=True, text=True, check=False)
        if log is not None:
            log.write_text(proc.stdout + proc.stderr)
        if proc.returncode != 0:
            tail = '\n'.join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
            raise NativeBuildError(f'mypyc failed (exit {proc.returncode}):\n{tail}')
        staged = Path(tempfile.mkdtemp(prefix=out.name + '.new.', dir=out.parent))
        try:
            for name in (*NATIVE_MODULES, '_native__mypyc'):
                built = work / PACKAGE / f'{name}{_abi_tag()}'
                if not built.is_file():
                    raise NativeBuildError(f'mypyc reported success but wrote no {built.name}')
                shutil.copy2(built, staged / built.name)
            manifest = {'abi': _abi_tag(), 'mypy': mypy.version.__version__,
                        'python': sys.version.split()[0], 'sources': digests,
                        'build_s': round(time.monotonic() - t0, 1)}
            (staged / MANIFEST).write_text(json.dumps(manifest, indent=1) + '\n')
            old = out.with_name(f'{out.name}.old.{os.getpid()}')
            if out.exists():
                out.rename(old)
            staged.rename(out)
        finally:
            shutil.rmtree(staged, ignore_errors=True)
        shutil.rmtree(out.with_name(f'{out.name}.old.{os.getpid()}'), ignore_errors=True)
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
