"""The workspace as ROS 2 tools see it: colcon build, the ament index, ros2-run paths."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('acc_msgs_py', 'acc_sim', 'acc_perception', 'acc_controller', 'acc_bringup')
EXECUTABLES = {
    'acc_msgs_py': {'recorder_node'},
    'acc_sim': {'sim_node', 'replay_node'},
    'acc_perception': {'perception_node'},
    'acc_controller': {'controller_node'},
    'acc_bringup': {'acc'},
}


@pytest.fixture(scope='module')
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """colcon build of src/ into a temporary install tree."""
    base = tmp_path_factory.mktemp('colcon')
    colcon = Path(sys.executable).parent / 'colcon'
    proc = subprocess.run([str(colcon), '--log-base', str(base / 'log'), 'build',
                           '--base-paths', str(ROOT / 'src'), '--build-base', str(base / 'build'),
                           '--install-base', str(base / 'install')], cwd=base,
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return base / 'install'


def _env(install: Path) -> dict[str, str]:
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(str(install / p) for p in PACKAGES)
    site = [str(install / p / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}'
                / 'site-packages') for p in PACKAGES]
    env['PYTHONPATH'] = os.pathsep.join([*site, env.get('PYTHONPATH', '')])
    return env


def test_ament_index_finds_every_executable(install: Path) -> None:
    """Like ros2cli: package prefix from the ament index, executables in lib/<pkg>/."""
    code = (
        'import os, json\n'
        'from ament_index_python.packages import get_package_prefix, get_packages_with_prefixes\n'
        'pk = get_packages_with_prefixes()\n'
        f'out = {{p: sorted(os.listdir(os.path.join(get_package_prefix(p), "lib", p))) '
        f'for p in {PACKAGES!r}}}\n'
        'print(json.dumps(out))\n')
    proc = subprocess.run([sys.executable, '-c', code], env=_env(install), capture_output=True,
                          text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    import json
    found = {k: set(v) for k, v in json.loads(proc.stdout).items()}
    assert found == EXECUTABLES


@pytest.mark.parametrize(('package', 'executable'),
                         sorted((p, e) for p, es in EXECUTABLES.items() for e in es))
def test_executable_starts_from_the_install_tree(install: Path, package: str,
                                                 executable: str) -> None:
    """Each executable under <prefix>/lib/<pkg>/ starts (with --help) from the install tree."""
    exe = install / package / 'lib' / package / executable
    proc = subprocess.run([str(exe), '--help'], env=_env(install), capture_output=True,
                          text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'usage' in proc.stdout.lower()
    assert str(install) in subprocess.run(
        [sys.executable, '-c', f'import {package}; print({package}.__file__)'],
        env=_env(install), capture_output=True, text=True, timeout=60, check=False).stdout


def test_the_compiled_core_builds_in_the_install_tree(install: Path) -> None:
    """A colcon install copies only the .py files, so its controller first runs
    interpreted and says how to build the core; the installed acc builds it inside the
    installed package (where a C compiler exists, as on CI), and then the install runs its
    tick's modules compiled, from its own tree. Without a compiler the build is a named
    failure and the install stays interpreted."""
    from acc_controller import native

    env = _env(install) | {native.ENV_SWITCH: '1'}
    acc = install / 'acc_bringup' / 'lib' / 'acc_bringup' / 'acc'
    probe = ('from acc_controller import NATIVE; import acc_controller.mpc as m; '
             'print(NATIVE.reason); print(m.__file__)')

    def state() -> list[str]:
        proc = subprocess.run([sys.executable, '-c', probe], env=env, capture_output=True,
                              text=True, timeout=60, check=False)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout.splitlines()

    site = install / 'acc_controller' / 'lib' / f'python{sys.version_info.major}.' \
        f'{sys.version_info.minor}' / 'site-packages' / 'acc_controller'
    reason, module = state()
    assert reason == 'interpreted: no compiled core built (acc mpc native build)'
    assert module == str(site / 'mpc.py')
    proc = subprocess.run([str(acc), 'mpc', 'native', 'build'], env=env, capture_output=True,
                          text=True, timeout=600, check=False)
    if not native.can_compile():
        assert proc.returncode == 1 and 'no C compiler' in proc.stderr, proc.stderr
        return
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert str(site / native.INSTALLED_DIR) in proc.stdout
    reason, module = state()
    assert reason.startswith('native: prediction, lead_filter, mpc, supervisor'), reason
    assert module == str(site / native.INSTALLED_DIR / f'mpc{native._abi_tag()}')


def test_packages_are_ament_python() -> None:
    """package.xml format 3 with ament_python, setup.cfg script_dir, resource marker."""
    import xml.etree.ElementTree as ET
    for pkg in PACKAGES:
        root = ET.parse(ROOT / 'src' / pkg / 'package.xml').getroot()
        assert root.get('format') == '3'
        assert root.find('export/build_type').text == 'ament_python'  # type: ignore[union-attr]
        assert f'$base/lib/{pkg}' in (ROOT / 'src' / pkg / 'setup.cfg').read_text()
        assert (ROOT / 'src' / pkg / 'resource' / pkg).exists()
        assert list((ROOT / 'src' / pkg / 'config').glob('*.yaml')) or pkg in ('acc_msgs_py',
                                                                                'acc_bringup')


def test_packages_type_check(tmp_path: Path) -> None:
    """mypy --strict (with mypy.ini) finds no type error in the five packages (their own
    code; third-party libraries without type information are taken as they are)."""
    paths = [str(ROOT / 'src' / p / p) for p in PACKAGES]
    proc = subprocess.run([sys.executable, '-m', 'mypy', '--strict', '--config-file',
                           str(ROOT / 'mypy.ini'), '--cache-dir', str(tmp_path / 'cache'),
                           *paths],
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


def test_launch_file_parses_and_names_existing_executables() -> None:
    """ros2 launch is not on PyPI: check the file parses and names real executables."""
    tree = ast.parse((ROOT / 'src' / 'acc_bringup' / 'launch' / 'acc.launch.py').read_text())
    named = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', '') == 'Node':
            kw = {k.arg: k.value.value for k in node.keywords  # type: ignore[attr-defined]
                  if isinstance(k.value, ast.Constant)}
            named.add((kw['package'], kw['executable']))
    assert named == {('acc_perception', 'perception_node'),
                     ('acc_controller', 'controller_node'), ('acc_sim', 'sim_node')}
    assert all(exe in EXECUTABLES[pkg] for pkg, exe in named)


def test_lint_is_clean() -> None:
    """ruff (configured in ruff.toml) finds nothing in the sources, tests, benchmarks
    and scripts."""
    proc = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', 'src', 'tests',
                           'bench', 'scripts'], cwd=ROOT, capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


def test_cores_depend_only_on_the_contract() -> None:
    """The dependency arrows point one way: acc_sim, acc_perception and acc_controller
    import no other project package than acc_msgs_py, acc_msgs_py imports none, and
    acc_bringup is imported by nobody."""
    project = set(PACKAGES)
    allowed = {'acc_msgs_py': {'acc_msgs_py'}, 'acc_sim': {'acc_sim', 'acc_msgs_py'},
               'acc_perception': {'acc_perception', 'acc_msgs_py'},
               'acc_controller': {'acc_controller', 'acc_msgs_py'},
               'acc_bringup': project}
    bad = []
    for pkg, ok in allowed.items():
        for path in (ROOT / 'src' / pkg).rglob('*.py'):
            for node in ast.walk(ast.parse(path.read_text())):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                         [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
                for name in names:
                    top = name.split('.')[0]
                    if top in project and top not in ok:
                        bad.append(f'{path.relative_to(ROOT)} imports {name}')
    assert not bad, bad
