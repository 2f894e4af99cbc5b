"""The viewer layout (docs/foxglove_layout.json, written by scripts/foxglove_layout.py
from docs/foxglove/*.ts) and the range server its screenshot tool serves a bag with
(scripts/viewer_screenshot/serve_range.py). Opening the layout in the viewer needs a
Lichtblick build and Chromium, which CI does not have: docs/integration.md says how the
README's screenshot was made."""

from __future__ import annotations

import http.client
import importlib.util
import json
import re
import threading
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from acc_msgs_py import contract, convert

ROOT = Path(__file__).resolve().parents[1]


def _load(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope='module')
def layout() -> dict[str, Any]:
    data: dict[str, Any] = json.loads((ROOT / 'docs' / 'foxglove_layout.json').read_text())
    return data


def _leaves(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict)
    return _leaves(node['first']) + _leaves(node['second'])


def _script_topics(source: str) -> tuple[list[str], str]:
    inputs = re.search(r'export const inputs = \[(.*?)\];', source, re.S)
    output = re.search(r'export const output = "([^"]+)";', source)
    assert inputs and output, 'a user script exports its inputs and its output'
    return re.findall(r'"([^"]+)"', inputs.group(1)), output.group(1)


def test_layout_file_is_what_the_generator_writes() -> None:
    """The committed layout embeds the current docs/foxglove/*.ts (no hand edits that
    the generator would undo)."""
    gen = _load(ROOT / 'scripts' / 'foxglove_layout.py')
    assert gen.render() == (ROOT / 'docs' / 'foxglove_layout.json').read_text()
    assert gen.main(['--check']) == 0


def test_every_panel_is_placed_configured_and_titled(layout: dict[str, Any]) -> None:
    """Each leaf of the split tree has a configuration and a title both apps read."""
    panels = _leaves(layout['layout'])
    assert sorted(panels) == sorted(layout['configById'])
    for cfg in layout['configById'].values():
        # Foxglove's title key and its fork Lichtblick's, the same text
        assert cfg['foxglovePanelTitle'] and cfg['foxglovePanelTitle'] == cfg[
            'lichtblickPanelTitle']


def test_plotted_topics_are_contract_topics_or_script_outputs(layout: dict[str, Any]
                                                              ) -> None:
    """The layout names no topic the stack does not publish: plots read contract topics
    or the outputs of its own user scripts, whose inputs are contract topics. (The
    scripts' TypeScript is not run here: no TypeScript toolchain in CI. It ran in
    Lichtblick for the README's screenshot, whose values were checked against the bag.)"""
    outputs = {}
    for script in layout['userNodes'].values():
        inputs, output = _script_topics(script['sourceCode'])
        assert inputs and set(inputs) <= set(contract.TOPICS_BY_NAME), script['name']
        assert output.startswith('/studio_script/')
        outputs[output] = script['name']
    shown = set()
    for cfg in layout['configById'].values():
        for series in cfg.get('paths', []):
            shown.add(series['value'].split('.', 1)[0])
            assert series['timestampMethod'] == 'headerStamp'
        if 'topicPath' in cfg:                       # raw messages
            shown.add(cfg['topicPath'])
        if 'imageMode' in cfg:                       # image
            shown.add(cfg['imageMode']['imageTopic'])
    assert shown <= set(contract.TOPICS_BY_NAME) | set(outputs)
    assert set(outputs) <= shown, 'every script output is plotted'
    # what the layout is for: the images, the estimate with its band, the lead state
    # and the commands (issue #14)
    assert {contract.LEFT_IMAGE.name, contract.HEADWAY.name, contract.LEAD_STATE.name,
            contract.ACCEL_CMD.name, contract.SPEED_CMD.name,
            contract.DIAGNOSTICS.name} <= shown
    assert {'/studio_script/headway_band', '/studio_script/lead_band'} <= set(outputs)


def test_band_scripts_read_the_covariance_slots_the_contract_fills(layout: dict[str, Any]
                                                                   ) -> None:
    """The bands take the gap's variance from covariance[0] and the relative speed's
    from twist.covariance[0], the slots the headway and lead-state converters write."""
    sources = {s['name']: s['sourceCode'] for s in layout['userNodes'].values()}
    assert 'm.pose.covariance[0]' in sources['headway_band']
    assert 'm.pose.covariance[0]' in sources['lead_band']
    assert 'm.twist.covariance[0]' in sources['lead_band']
    est = convert.headway_to_msg(convert.HeadwayEstimate(1_500_000_000, 20.0, 4.0))
    assert (est.pose.pose.position.x, est.pose.covariance[0]) == (20.0, 4.0)
    lead = convert.lead_to_msg(convert.LeadEstimate(1_500_000_000, 20.0, 4.0, -3.0, 0.25))
    assert (lead.pose.pose.position.x, lead.pose.covariance[0]) == (20.0, 4.0)
    assert (lead.twist.twist.linear.x, lead.twist.covariance[0]) == (-3.0, 0.25)


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[int, bytes]]:
    server_mod = _load(ROOT / 'scripts' / 'viewer_screenshot' / 'serve_range.py')
    body = bytes(range(256)) * 4
    (tmp_path / 'bag.mcap').write_bytes(body)

    class Handler(server_mod.RangeHandler):  # type: ignore[misc,name-defined]
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, directory=str(tmp_path), **kwargs)

    import http.server
    server = http.server.ThreadingHTTPServer(('127.0.0.1', 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield server.server_address[1], body
    finally:
        server.shutdown()
        server.server_close()
        thread.join(5)


def _get(port: int, method: str = 'GET', rng: str | None = None
         ) -> tuple[int, dict[str, str], bytes]:
    conn = http.client.HTTPConnection('127.0.0.1', port, timeout=5)
    conn.request(method, '/bag.mcap', headers={'Range': rng} if rng else {})
    resp = conn.getresponse()
    data = resp.read()
    conn.close()
    return resp.status, dict(resp.getheaders()), data


@pytest.mark.parametrize(('rng', 'status', 'part'), [
    ('bytes=10-19', 206, slice(10, 20)),
    ('bytes=1000-', 206, slice(1000, None)),
    ('bytes=-5', 206, slice(-5, None)),
    ('bytes=1020-5000', 206, slice(1020, None)),     # clipped to the end
    ('bytes=-5000', 206, slice(None)),               # a suffix longer than the file
    ('bytes=0-0', 206, slice(0, 1)),
    ('bytes=19-10', 200, slice(None)),               # inverted: ignored (RFC 9110)
    ('bytes=0-1,5-6', 200, slice(None)),             # several ranges: not served
    ('items=0-1', 200, slice(None)),
    ('bytes=1024-', 416, slice(0, 0)),               # starts past the end
    ('bytes=-0', 416, slice(0, 0)),
])
def test_range_server_answers_byte_ranges(served: tuple[int, bytes], rng: str, status: int,
                                          part: slice) -> None:
    """One range gets 206 with its bytes and Content-Range, an unsatisfiable one 416
    with the size, anything else the whole file."""
    port, body = served
    got, headers, data = _get(port, rng=rng)
    assert got == status and data == body[part]
    assert headers['Accept-Ranges'] == 'bytes'
    if status == 206:
        start, stop, _ = part.indices(len(body))
        assert headers['Content-Range'] == f'bytes {start}-{stop - 1}/{len(body)}'
        assert headers['Content-Length'] == str(stop - start)
    elif status == 416:
        assert headers['Content-Range'] == f'bytes */{len(body)}'


def test_range_server_head_and_missing_files(served: tuple[int, bytes]) -> None:
    """HEAD advertises ranges (the viewer checks before reading), with or without a
    Range header, and exposes them to the page; a missing file is a 404."""
    port, body = served
    status, headers, data = _get(port, 'HEAD')
    assert (status, data) == (200, b'') and headers['Accept-Ranges'] == 'bytes'
    assert 'Accept-Ranges' in headers['Access-Control-Expose-Headers']
    status, headers, _ = _get(port, 'HEAD', rng='bytes=0-9')
    assert status == 206 and headers['Content-Length'] == '10'
    assert _get(port)[2] == body
    conn = http.client.HTTPConnection('127.0.0.1', port, timeout=5)
    conn.request('GET', '/missing.mcap', headers={'Range': 'bytes=0-9'})
    assert conn.getresponse().status == 404
    conn.close()
