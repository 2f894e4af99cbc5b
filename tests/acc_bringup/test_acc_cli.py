"""The ``acc`` entry point (acc_bringup.cli): named errors end a command with one line
and status 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from acc_bringup.cli import NAMED_ERRORS, main
from acc_msgs_py.errors import ContractError


def test_named_errors_cover_every_package() -> None:
    """The base error of each of the five packages is recognised."""
    from acc_bringup.errors import BringupError, RunError
    from acc_controller.errors import ControllerError
    from acc_perception.errors import PerceptionError
    from acc_sim.errors import SimError
    assert set(NAMED_ERRORS) == {ContractError, SimError, PerceptionError, ControllerError,
                                 BringupError}
    assert issubclass(RunError, BringupError)


@pytest.mark.parametrize(('argv', 'message'), [
    (['run', '--scenario', 'nope'], "no scenario file 'nope'"),
    (['run', '--set', 'bogus=1'], 'unknown scenario key(s): bogus (ScenarioError)'),
    (['run', '--set', 'lead.speed_mps=fast'], 'lead.speed_mps must be a number'),
])
def test_bad_input_is_one_line_and_status_2(argv: list[str], message: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """A ScenarioError from ``acc run`` is printed on one line, nothing starts, nothing
    is written."""
    assert main([*argv, '--out', str(tmp_path / 'run')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('acc run: error: ') and message in err and len(err.splitlines()) == 1
    assert not (tmp_path / 'run').exists()


def test_other_exceptions_still_raise(monkeypatch: pytest.MonkeyPatch) -> None:
    """Only the named errors are turned into a message; a bug keeps its traceback."""
    import acc_bringup.run

    def boom(_args: object) -> int:
        raise ZeroDivisionError('a bug')
    monkeypatch.setattr(acc_bringup.run, 'run_cli', boom)
    with pytest.raises(ZeroDivisionError):
        main(['run'])


def test_external_command_inlines_the_parameter_files(tmp_path: Path) -> None:
    """acc run --external prints a command another host can run: the run's domain, the
    parameter file's values as -p (before the run's own -p, which win), shell-quoted."""
    import shlex

    from acc_bringup.launcher import Graph
    from acc_bringup.run import external_command

    params = tmp_path / 'p.yaml'
    params.write_text('perception_node:\n  ros__parameters:\n    checkpoint: ""\n'
                      '    jit: true\n    idle_report_s: 1.0\n    image_qos: sensor_data\n')
    cmd = external_command(Graph(tmp_path, domain_id=42), 'perception_node',
                           ['--params-file', str(params), '-p', 'image_qos:=reliable'])
    words = shlex.split(cmd)
    assert words[:3] == ['ROS_DOMAIN_ID=42', 'perception_node', '--ros-args']
    pairs = [words[i + 1] for i in range(3, len(words) - 1, 2)]
    assert words[3::2] == ['-p'] * len(pairs)
    assert pairs == ["checkpoint:=''", 'jit:=true', 'idle_report_s:=1.0',
                     'image_qos:=sensor_data', 'image_qos:=reliable']
    assert str(params) not in cmd


def test_external_command_carries_the_realtime_priority(tmp_path: Path) -> None:
    """With --realtime-priority the printed command starts the node under chrt --fifo."""
    import shlex

    from acc_bringup.launcher import Graph
    from acc_bringup.run import external_command

    words = shlex.split(external_command(Graph(tmp_path, domain_id=42), 'controller_node',
                                         ['-p', 'profile:=safe'], 20))
    assert words == ['ROS_DOMAIN_ID=42', 'chrt', '--fifo', '20', 'controller_node',
                     '--ros-args', '-p', 'profile:=safe']


@pytest.mark.parametrize(('extra', 'message'), [
    (['--realtime-priority', '98'],
     'real-time priority must be 0 (off) to 97 (the controller runs 2 above it), got 98'),
    (['--realtime-priority', '5', '--in-process'],
     "--realtime-priority schedules the DDS graph's node processes, not --in-process"),
])
def test_realtime_priority_refused_before_anything_starts(
        extra: list[str], message: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'run'
    assert main(['run', '--scenario', 'short', '--out', str(out), *extra]) == 1
    assert message in capsys.readouterr().out
    assert (out / 'error.txt').read_text() == message
    assert not (out / 'bag').exists() and not (out / 'logs').exists()


def test_only_perception_and_controller_run_elsewhere(capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    with pytest.raises(SystemExit):
        main(['run', '--external', 'sim_node'])
    assert "invalid choice: 'sim_node'" in capsys.readouterr().err


def test_the_parser_does_not_import_torch() -> None:
    """Building every subcommand's parser (``acc --help``) leaves torch unimported: a
    command that needs no model, an error in the arguments included, starts in about a
    second instead of the seven that importing torch and torchvision takes."""
    code = ('import sys\n'
            'from acc_bringup.cli import main\n'
            'try:\n'
            '    main(["--help"])\n'
            'except SystemExit:\n'
            '    pass\n'
            'assert "torch" not in sys.modules, "torch imported"\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert 'lead-replay' in out.stdout
