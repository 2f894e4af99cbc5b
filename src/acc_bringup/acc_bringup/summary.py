"""The types of ``summary.json`` and ``cases.json``, and the one place each is written
and read.

This module deliberately has no ``from __future__ import annotations``: on Python 3.11
a TypedDict with string annotations loses its ``NotRequired`` marks at run time, and a
test checks the summaries against these types at run time.
"""

import json
import math
from pathlib import Path
from typing import Any, NotRequired, TypedDict, cast

import numpy as np

__all__ = ['CommandStats', 'EstimationMetrics', 'LeadStateMetrics', 'MissedDeadlines',
           'RunSummary', 'Spacing', 'Stats',
           'TrainedRange', 'describe', 'read_case_results', 'read_summary', 'write_case_results',
           'write_summary']


class Stats(TypedDict):
    """Distribution of a per-message quantity (only ``count`` when there is none)."""

    count: int
    median: NotRequired[float]
    p95: NotRequired[float]
    p99: NotRequired[float]
    max: NotRequired[float]


def describe(values: list[float]) -> Stats:
    """The :class:`Stats` of ``values`` (non-finite ones left out), in their unit."""
    arr = np.array([v for v in values if math.isfinite(v)], float)
    if arr.size == 0:
        return {'count': 0}
    return {'count': int(arr.size), 'median': float(np.median(arr)),
            'p95': float(np.percentile(arr, 95)), 'p99': float(np.percentile(arr, 99)),
            'max': float(arr.max())}


Spacing = TypedDict('Spacing', {'stop_distance_m': float, 'time_headway_s': float,
                                'from': str})
Spacing.__doc__ = 'd_s and T_s the metrics used, and where they came from (RunParams).'
TrainedRange = TypedDict('TrainedRange', {'min': float, 'max': float, 'from': str})
TrainedRange.__doc__ = "The model's trained range [m] the metrics used, and its source."


class CommandStats(TypedDict):
    """The acceleration commands of a run."""

    count: int
    min_mps2: float
    max_mps2: float


class EstimationMetrics(TypedDict):
    """The headway estimates against the truth: all of them, those in the trained
    range (``in_range_*``, present when any estimate's truth lies there), and those
    beyond it (``beyond_range_*``: the share whose estimate put P(d > R) at or above
    0.9, and the share of truths inside p +- 3 sigma)."""

    count: int
    rmse_m: float
    mean_sigma_m: float
    coverage_1sigma: float
    coverage_2sigma: float
    in_range_count: NotRequired[int]
    in_range_rmse_m: NotRequired[float]
    in_range_mean_sigma_m: NotRequired[float]
    in_range_coverage_1sigma: NotRequired[float]
    in_range_coverage_2sigma: NotRequired[float]
    beyond_range_count: NotRequired[int]
    beyond_range_p_beyond_ge_0_9: NotRequired[float]
    beyond_range_coverage_3sigma: NotRequired[float]
    beyond_range_mean_sigma_m: NotRequired[float]


class LeadStateMetrics(TypedDict):
    """The controller's ``/acc/lead`` against the truth (see :func:`lead_state_metrics`)."""

    count: int
    in_range_count: int
    gap_rmse_in_range_m: NotRequired[float]
    rel_speed_rmse_in_range_mps: NotRequired[float]
    rel_speed_coverage_2sigma_in_range: NotRequired[float]


class MissedDeadlines(TypedDict):
    """Lockstep deadlines the simulator reported missed."""

    estimates: int
    commands: int


class RunSummary(TypedDict):
    """``summary.json``: the metrics of one run (see the module docstring). Keys marked
    NotRequired are absent when the run has no data for them (no frames, fewer than
    three frames, no commands, no estimates, no lead states)."""

    duration_s: float
    samples: int
    bag_truncated: bool
    spacing: Spacing
    trained_range_m: TrainedRange
    collision: bool
    collision_time_s: float | None
    min_headway_m: NotRequired[float]
    min_ttc_s: NotRequired[float | None]
    ttc_below_2s_share: NotRequired[float]
    ttc_below_4s_share: NotRequired[float]
    time_to_safety_s: NotRequired[float | None]
    unsafe_share: NotRequired[float]
    jerk_max_abs_mps3: NotRequired[float]
    jerk_p95_abs_mps3: NotRequired[float]
    accel_max_abs_mps2: NotRequired[float]
    set_speed_mps: NotRequired[float | None]
    speed_tracking_rmse_mps: NotRequired[float | None]
    command: NotRequired[CommandStats]
    estimation: NotRequired[EstimationMetrics]
    lead_state: NotRequired[LeadStateMetrics]
    missed_deadlines: MissedDeadlines
    inference_latency_s: Stats
    estimates_outside_trained_range: int | None
    solve_time_us: Stats
    controller_fallback_ticks: int
    wall_s: NotRequired[float | None]    # acc cases: wall time of the run [s]
    # lockstep over DDS: what the graph adds above inference (acc_bringup.latency)
    dds_overhead: NotRequired[dict[str, Any]]


def write_summary(path: Path | str, summary: RunSummary) -> None:
    """Write ``summary`` as JSON (the one place a summary is serialised)."""
    Path(path).write_text(json.dumps(summary, indent=2, sort_keys=True))


def read_summary(path: Path | str) -> RunSummary:
    """Read a summary written by :func:`write_summary`."""
    return cast(RunSummary, json.loads(Path(path).read_text()))


def write_case_results(path: Path | str, results: dict[str, object]) -> None:
    """Write ``cases.json``: per study, the ``results.json`` of its batch
    (:func:`acc_bringup.batch.write_outputs`)."""
    Path(path).write_text(json.dumps(results, indent=2, sort_keys=True))


def read_case_results(path: Path | str) -> dict[str, object]:
    """Read ``cases.json`` (empty when there is none yet)."""
    p = Path(path)
    return cast(dict[str, object], json.loads(p.read_text())) if p.exists() else {}
