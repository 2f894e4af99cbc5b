"""What DDS and the nodes add to a lockstep run's control loop, above inference.

In lockstep the simulator publishes a frame (images, odometry, truth), waits for that
frame's estimate and, on a control tick, for its command; ``sim_node``'s
``latency_log`` records both waits in wall-clock seconds from the moment it starts
publishing the frame. Perception reports each pair's own inference time
(``inference_latency_s`` in its diagnostics, stamped with the pair). The difference is
what the graph costs on top of the network: serialising and delivering the images,
converting them, delivering the estimate to the simulator, and on a tick the
controller's wake-up, solve and the command's delivery. Three processes take part
(simulator, perception, controller; the recorder listens too), all on this machine.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, NamedTuple

from acc_bringup.summary import describe


def read_waits(path: Path | str) -> list[dict[str, Any]]:
    """The simulator's per-frame waits (``latency_log`` JSON lines)."""
    rows = []
    for line in Path(path).read_text().splitlines():
        if line.strip():
            rows.append(json.loads(line))
    return rows


def _key(stamp_ns: float) -> int:
    """Stamps to microseconds: the bag's diagnostics carry them as float seconds."""
    return int(round(stamp_ns / 1e3))


def pipeline_overhead(waits: list[dict[str, Any]],
                      perception_diagnostics: list[dict[str, str]],
                      published: tuple[dict[int, dict[str, int]],
                                       dict[int, dict[str, int]]] | None = None,
                      ) -> dict[str, Any]:
    """The distributions [ms] (:func:`acc_bringup.summary.describe`) of: the estimate's
    wait and the command's wait, each minus that frame's inference time, and the
    inference time itself, over the frames
    whose estimate and inference time are both known. The first frame is left out (it
    may include the graph's first delivery on a new connection).

    With ``published`` (perception's and the controller's publication logs, stamp ->
    field -> monotonic ns, :func:`acc_msgs_py.publish_log.read_publish_rows`) and the
    frames' ``frame_mono_ns`` (the same clock), also
    ``estimate_published_above_inference_ms`` and ``command_published_above_inference_ms``:
    from the frame's publication to the estimate's and the command's ``publish()``
    returning, minus inference, without their delivery back to the simulator (a lockstep
    controller solves its tick once the estimate and odometry are in, without waiting
    for the simulated clock: :mod:`acc_controller.lockstep`). ``budget`` then breaks the
    path down
    (:func:`latency_budget`)."""
    inference: dict[int, float] = {}
    for row in perception_diagnostics:
        try:
            inference[_key(float(row['t']) * 1e9)] = float(row['inference_latency_s'])
        except (KeyError, ValueError):
            continue
    est: list[float] = []
    cmd: list[float] = []
    inf: list[float] = []
    est_pub: list[float] = []
    cmd_pub: list[float] = []
    rows = published if published is not None else ({}, {})
    for w in waits[1:]:
        took = inference.get(_key(float(w['stamp_ns'])))
        if took is None or w.get('estimate_s') is None:
            continue
        inf.append(1e3 * took)
        est.append(1e3 * (float(w['estimate_s']) - took))
        if w.get('command_s') is not None:
            cmd.append(1e3 * (float(w['command_s']) - took))
        marks = _frame_marks(w, *rows)
        if 'frame' not in marks:
            continue
        for what, out_list in (('estimate', est_pub), ('command', cmd_pub)):
            if f'{what}_returned' in marks:
                out_list.append((marks[f'{what}_returned'] - marks['frame']) / 1e6
                                - 1e3 * took)
    out = {'estimate_above_inference_ms': describe(est),
           'command_above_inference_ms': describe(cmd),
           'inference_ms': describe(inf),
           'frames_joined': len(est), 'frames_logged': len(waits)}
    if published is not None:
        out.update(estimate_published_above_inference_ms=describe(est_pub),
                   command_published_above_inference_ms=describe(cmd_pub),
                   budget=latency_budget(waits, rows[0], rows[1],
                                         {k: 1e3 * v for k, v in inference.items()}))
    return out


def _frame_marks(w: dict[str, Any], estimates: dict[int, dict[str, int]],
                 commands: dict[int, dict[str, int]]) -> dict[str, int]:
    """One frame's marks [monotonic ns] by name: the simulator's (``frame``,
    ``image_called``) from its wait ``w``, and ``<kind>_<field>`` from perception's and
    the controller's publication logs; the command's only where it came back to the
    simulator (``command_s``), so every figure counts the same ticks."""
    marks: dict[str, int] = {}
    for name in ('frame', 'image_called'):
        value = w.get(f'{name}_mono_ns')
        if value:
            marks[name] = int(value)
    stamp = int(w['stamp_ns'])
    marks.update((f'estimate_{field}', ns) for field, ns in estimates.get(stamp, {}).items())
    if w.get('command_s') is not None:
        marks.update((f'command_{field}', ns) for field, ns in commands.get(stamp, {}).items())
    return marks


class BudgetStage(NamedTuple):
    """One stage of the latency budget: between the marks ``start`` and ``end``."""

    label: str
    short: str
    start: str
    end: str


BUDGET_STAGES: tuple[BudgetStage, ...] = (
    BudgetStage('simulator: frame messages built, up to the last image\'s publish()',
                'frame built', 'frame', 'image_called'),
    BudgetStage('last image publish() -> perception callback (DDS delivery, executor)',
                'image delivery', 'image_called', 'estimate_received'),
    BudgetStage('perception: image conversion', 'conversion', 'estimate_received',
                'estimate_converted'),
    BudgetStage('perception: stereo pairing and the hand-over to the inference worker',
                'hand-over', 'estimate_converted', 'estimate_taken'),
    BudgetStage('perception: inference (preprocessing, ensemble, mixture)', 'inference',
                'estimate_taken', 'estimate_inferred'),
    BudgetStage('perception: estimate messages built', 'estimate built',
                'estimate_inferred', 'estimate_called'),
    BudgetStage('perception: estimate publish()', 'estimate publish()', 'estimate_called',
                'estimate_returned'),
    BudgetStage('estimate publish() -> controller callback (DDS delivery, executor)',
                'estimate delivery', 'estimate_called', 'command_received'),
    BudgetStage('controller: from the estimate to its tick (its fusion first; a tick '
                'whose odometry is late waits for it)', 'tick wait',
                'command_received', 'command_solving'),
    BudgetStage('controller: tick (fusion, MPC)', 'tick', 'command_solving', 'command_called'),
    BudgetStage('controller: command publish()', 'command publish()', 'command_called',
                'command_returned'),
)
"""The latency budget's stages, in path order, their marks named by
the simulator's waits (``frame``, ``image_called``) and the nodes' publication logs
(``<kind>_<field>``, :data:`acc_msgs_py.publish_log.FIELDS`). The first seven make up
the image -> estimate publication path; the last four start at the estimate's
``publish()`` call (a subscriber may wake before that call returns) and end at the
command's publication."""


def latency_budget(waits: list[dict[str, Any]],
                   estimates: dict[int, dict[str, int]],
                   commands: dict[int, dict[str, int]],
                   inference_ms: dict[int, float] | None = None) -> dict[str, Any]:
    """Where a lockstep frame's time goes: per :data:`BUDGET_STAGES` stage, the
    distribution [ms] over the frames that have both of its marks (the first frame left
    out, as in :func:`pipeline_overhead`). ``estimates`` and ``commands`` are perception's
    and the controller's publication logs (:func:`acc_msgs_py.publish_log.
    read_publish_rows`). With ``inference_ms`` (perception's own figure per frame, keyed
    by :func:`_key` of the stamp) it also gives ``inference_mark_minus_reported_ms``: the
    inference stage between the marks minus that figure, a check that the marks and the
    node's own timing agree (the marks also hold the call around the timed code)."""
    stages: list[list[float]] = [[] for _ in BUDGET_STAGES]
    check: list[float] = []
    for w in waits[1:]:
        stamp = int(w['stamp_ns'])
        marks = _frame_marks(w, estimates, commands)
        for values, stage in zip(stages, BUDGET_STAGES, strict=True):
            if stage.start in marks and stage.end in marks:
                values.append((marks[stage.end] - marks[stage.start]) / 1e6)
        reported = None if inference_ms is None else inference_ms.get(_key(stamp))
        if reported is not None and 'estimate_taken' in marks and 'estimate_inferred' in marks:
            check.append((marks['estimate_inferred'] - marks['estimate_taken']) / 1e6
                         - reported)
    out: dict[str, Any] = {'stages': [{'stage': stage.label, 'short': stage.short,
                                       **describe(values)}
                                      for stage, values in zip(BUDGET_STAGES, stages,
                                                               strict=True)]}
    if inference_ms is not None:
        out['inference_mark_minus_reported_ms'] = describe(check)
    return out
