"""Write docs/foxglove_layout.json, the viewer layout for a recorded bag, from the panel
description below (its topics named by acc_msgs_py.contract) and the user scripts in
docs/foxglove/*.ts.

    .venv/bin/python scripts/foxglove_layout.py [--check]

``--check`` writes nothing and exits 1 when the committed file is not what this script
writes (a test runs it). The layout is in the classic JSON form that both Foxglove
("Import from file" under Layouts) and Lichtblick, its open-source fork, read: panels by
id in ``configById``, the split tree in ``layout``, user scripts in ``userNodes``. Panel
titles are set under both apps' keys (``foxglovePanelTitle``, ``lichtblickPanelTitle``).
The user scripts compute what a plot cannot read off one message: the 2-sigma bands
from the covariances, and the true relative speed from two odometry topics.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from acc_msgs_py import contract

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / 'docs' / 'foxglove_layout.json'
SCRIPTS = ROOT / 'docs' / 'foxglove'

BLUE, BLUE_LIGHT = '#1f77b4', '#9ecae1'
RED, RED_LIGHT = '#d62728', '#f4a3a3'
GOLD, GREEN, GREY = '#b8860b', '#2ca02c', '#7f7f7f'


def _title(text: str) -> dict[str, str]:
    """A panel's title under Foxglove's key and under its fork Lichtblick's."""
    return {'foxglovePanelTitle': text, 'lichtblickPanelTitle': text}


def _series(path: str, label: str, color: str, width: float = 1.0) -> dict[str, Any]:
    """One plotted message path. Every series sits on its header stamp (the sim's time,
    one clock for all topics). Lines are thin because Lichtblick draws each sample as a
    dark dot of 1.2x the line width, which at 10 Hz hides a wide line's colour."""
    return {'value': path, 'enabled': True, 'timestampMethod': 'headerStamp',
            'label': label, 'color': color, 'lineSize': width}


def _plot(title: str, series: list[dict[str, Any]], y_range: tuple[float, float] | None
          ) -> dict[str, Any]:
    cfg: dict[str, Any] = {**_title(title), 'paths': series, 'showLegend': True,
                           'legendDisplay': 'left', 'showXAxisLabels': True,
                           'showYAxisLabels': True, 'isSynced': True,
                           'xAxisVal': 'timestamp'}
    if y_range is not None:
        cfg['minYValue'], cfg['maxYValue'] = y_range
    return cfg


def layout() -> dict[str, Any]:
    """The layout as a JSON-ready dict."""
    panels = {
        'Image!left': {**_title('left camera'),
                       'imageMode': {'imageTopic': contract.LEFT_IMAGE.name}},
        # 0-40 m: the perception's range and a margin; beyond it the estimate's band is
        # tens of metres wide and would flatten the in-range part
        'Plot!headway': _plot(
            'headway [m]: estimate with its 2-sigma band, lead state, truth', [
                _series(f'{contract.HEADWAY.name}.pose.pose.position.x', 'estimate p_k', BLUE),
                _series('/studio_script/headway_band.lower', 'estimate - 2 sigma', BLUE_LIGHT,
                        0.75),
                _series('/studio_script/headway_band.upper', 'estimate + 2 sigma', BLUE_LIGHT,
                        0.75),
                _series(f'{contract.LEAD_STATE.name}.pose.pose.position.x',
                        'lead state (filter)', RED),
                _series('/studio_script/lead_band.gap_lower', 'lead state - 2 sigma', RED_LIGHT,
                        0.75),
                _series('/studio_script/lead_band.gap_upper', 'lead state + 2 sigma', RED_LIGHT,
                        0.75),
                _series(f'{contract.GT_HEADWAY.name}.range', 'truth (simulation only)', GREEN),
            ], (0.0, 40.0)),
        'Plot!relspeed': _plot(
            'relative speed, lead minus ego [m/s]: lead state with its 2-sigma band, truth', [
                _series(f'{contract.LEAD_STATE.name}.twist.twist.linear.x',
                        'lead state (filter)', RED),
                _series('/studio_script/lead_band.relative_speed_lower',
                        'lead state - 2 sigma', RED_LIGHT, 0.75),
                _series('/studio_script/lead_band.relative_speed_upper',
                        'lead state + 2 sigma', RED_LIGHT, 0.75),
                _series('/studio_script/truth_relative_speed.relative_speed',
                        'truth (simulation only)', GREEN),
            ], (-10.0, 6.0)),
        'Plot!commands': _plot(
            'commands and ego speed: a_k [m/s^2], target speed and ego speed [m/s]', [
                _series(f'{contract.ACCEL_CMD.name}.accel.linear.x', 'a_k', BLUE),
                _series(f'{contract.SPEED_CMD.name}.twist.linear.x', 'target speed', GOLD),
                _series(f'{contract.EGO_ODOM.name}.twist.twist.linear.x', 'ego speed', GREY),
            ], None),
        'RawMessages!diag': {**_title('diagnostics'), 'topicPath': contract.DIAGNOSTICS.name,
                             'diffEnabled': False, 'expansion': 'all'},
    }
    scripts = {f'acc-{p.stem.replace("_", "-")}': {'name': p.stem, 'sourceCode': p.read_text()}
               for p in sorted(SCRIPTS.glob('*.ts'))}
    tree = {
        'direction': 'row',
        'first': {'direction': 'column', 'first': 'Image!left', 'second': 'RawMessages!diag',
                  'splitPercentage': 45},
        'second': {'direction': 'column', 'first': 'Plot!headway',
                   'second': {'direction': 'column', 'first': 'Plot!relspeed',
                              'second': 'Plot!commands'},
                   'splitPercentage': 36},
        'splitPercentage': 38,
    }
    return {'configById': panels, 'globalVariables': {}, 'userNodes': scripts,
            'linkedGlobalVariables': [],
            'playbackConfig': {'speed': 1, 'messageOrder': 'receiveTime'}, 'layout': tree}


def render() -> str:
    """The file's text."""
    return json.dumps(layout(), indent=2) + '\n'


def main(argv: list[str]) -> int:
    text = render()
    if argv == ['--check']:
        if LAYOUT.read_text() != text:
            print(f'{LAYOUT.relative_to(ROOT)} is stale: run scripts/foxglove_layout.py')
            return 1
        return 0
    if argv:
        raise SystemExit(__doc__)
    LAYOUT.write_text(text)
    print(f'wrote {LAYOUT.relative_to(ROOT)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
