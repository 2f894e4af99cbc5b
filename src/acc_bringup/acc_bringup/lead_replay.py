"""``acc lead-replay``: a recorded run's estimates and odometry replayed through the
controller's lead-state filter with other settings, scored against the run's truth.

A filter setting changes the commands and so the run itself. Replaying the bag keeps the
recorded trajectory (open loop), so two settings are compared on the very same
estimates; the closed-loop effect is what ``acc batch`` measures. The replay drives the
controller's own :class:`~acc_controller.supervisor.Supervisor` the way the in-process
engine does (per frame: the estimate, then the odometry, then every estimate the
odometry covers is fused), so with the run's own settings it gives back the recorded
``/acc/lead`` exactly; a test holds it to that.

The score is :func:`acc_bringup.report.lead_state_metrics` (the frames the filter calls
in range whose true gap lies inside the trained range): gap and relative-speed RMSE and
the relative speed's 2-sigma coverage, per bag and pooled over bags.

``--error-scale A`` asks what a better perception would give: each estimate whose true
gap lies inside the trained range is moved to ``truth + A (mean - truth)`` and its
variance scaled by ``A^2`` before the replay, so the errors keep their shape in time
(their correlation, the range edge's bias) and their calibration, at A times the size.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import Any

import yaml

from acc_bringup.errors import RunError
from acc_bringup.report import (
    RunSeries,
    frame_metrics,
    last_diagnostic_value,
    lead_state_metrics,
    read_series,
    run_params,
)
from acc_bringup.summary import LeadStateMetrics
from acc_controller.diagnostics import lead_message
from acc_controller.lead_filter import LeadFilterParams
from acc_controller.params import typed_settings
from acc_controller.profiles import profile_params
from acc_controller.supervisor import Supervisor, SupervisorParams
from acc_msgs_py import contract, convert
from acc_msgs_py.bag import read_messages

NO_LEAD_PER_RANGE = 3.0
"""Without ``no_lead_min_m`` in the bag's diagnostics (bags before this release), the
no-lead distance is taken as this many ranges, the rule of every shipped model."""


def supervisor_params_of(series: RunSeries) -> SupervisorParams:
    """The supervisor settings that decide how a run's estimates were read: its
    perception range and no-lead distance, from the controller's diagnostics.

    Raises:
        RunError: when the bag has no controller diagnostics naming the range.
    """
    range_m = last_diagnostic_value(series, contract.DIAG_CONTROLLER, 'lead_range_max_m')
    if range_m is None:
        raise RunError('the bag has no controller diagnostics with lead_range_max_m: '
                       'record the controller, or it is not a run of this stack')
    no_lead = last_diagnostic_value(series, contract.DIAG_CONTROLLER, 'no_lead_min_m')
    return SupervisorParams(lead_range_max_m=range_m,
                            no_lead_min_m=no_lead if no_lead is not None
                            else NO_LEAD_PER_RANGE * range_m)


def scaled_error(mean_m: float, var_m2: float, truth_m: float, scale: float
                 ) -> tuple[float, float]:
    """An estimate ``scale`` times as far from ``truth_m``, with its variance scaled by
    ``scale^2`` (the ``--error-scale`` what-if)."""
    return truth_m + scale * (mean_m - truth_m), scale * scale * var_m2


def replay_lead(bag: Path | str, filter_params: LeadFilterParams,
                sup_params: SupervisorParams, *, error_scale: float = 1.0,
                trained_max_m: float = math.inf) -> list[convert.LeadEstimate]:
    """The ``/acc/lead`` states the controller would have published on the bag's
    estimates and odometry with ``filter_params``; with ``error_scale`` other than 1, on
    estimates whose errors against the truth are scaled (the module docstring) where the
    true gap is at most ``trained_max_m``.

    Raises:
        RunError: for a non-positive or non-finite ``error_scale``, or, when it is not 1,
            an estimate without a true gap of the same stamp in the bag.
    """
    if not (math.isfinite(error_scale) and error_scale > 0):
        raise RunError(f'--error-scale must be a finite number > 0, got {error_scale}')
    sup = Supervisor(profile_params('safe'), sup_params, filter_params)
    frames: dict[int, dict[str, Any]] = {}
    topics = [contract.HEADWAY.name, contract.EGO_ODOM.name]
    if error_scale != 1.0:
        topics.append(contract.GT_HEADWAY.name)
    for topic, _log_ns, msg in read_messages(bag, topics):
        # grouped by header stamp: a recorder over DDS logs receive times
        stamp = convert.stamp_to_ns(msg.header.stamp)
        frame = frames.setdefault(stamp, {})
        if topic == contract.HEADWAY.name:
            frame['estimate'] = convert.headway_from_msg(msg)
        elif topic == contract.GT_HEADWAY.name:
            frame['truth'] = float(msg.range)
        else:
            frame['speed'] = float(msg.twist.twist.linear.x)
    out: list[convert.LeadEstimate] = []
    for stamp in sorted(frames):
        frame = frames[stamp]
        if 'estimate' in frame:
            est = frame['estimate']
            mean, var = est.mean_m, est.var_m2
            if error_scale != 1.0:
                if 'truth' not in frame:
                    raise RunError(f'{bag}: no true gap stamped {stamp} ns for the estimate '
                                   'of that stamp, which --error-scale needs')
                if frame['truth'] <= trained_max_m:
                    mean, var = scaled_error(mean, var, frame['truth'], error_scale)
            sup.add_estimate(stamp, mean, var)
        if 'speed' in frame:
            sup.set_speed(stamp, frame['speed'])
        out.extend(convert.lead_from_msg(lead_message(r)) for r in sup.fuse_ready())
    return out


def with_lead_states(series: RunSeries, states: list[convert.LeadEstimate],
                     t0_ns: int) -> RunSeries:
    """``series`` with its ``/acc/lead`` series replaced by ``states`` (on the series'
    time axis, which starts at ``t0_ns``)."""
    return replace(series, lead_est_t=[(s.stamp_ns - t0_ns) / 1e9 for s in states],
                   lead_est_gap=[s.gap_m for s in states],
                   lead_est_gap_var=[s.gap_var_m2 for s in states],
                   lead_est_rel=[s.rel_speed_mps for s in states],
                   lead_est_rel_var=[s.rel_speed_var_m2s2 for s in states],
                   lead_est_in_range=[s.in_range for s in states])


def lead_states_from(series: RunSeries, start_s: float) -> RunSeries:
    """``series`` with only the ``/acc/lead`` states at or after ``start_s`` (scenario
    time): a score without the filter's first seconds, while it acquires the lead."""
    keep = [i for i, t in enumerate(series.lead_est_t) if t >= start_s]
    s = series
    return replace(s, lead_est_t=[s.lead_est_t[i] for i in keep],
                   lead_est_gap=[s.lead_est_gap[i] for i in keep],
                   lead_est_gap_var=[s.lead_est_gap_var[i] for i in keep],
                   lead_est_rel=[s.lead_est_rel[i] for i in keep],
                   lead_est_rel_var=[s.lead_est_rel_var[i] for i in keep],
                   lead_est_in_range=[s.lead_est_in_range[i] for i in keep])


def _first_truth_ns(bag: Path | str) -> int:
    for _topic, _log_ns, msg in read_messages(bag, [contract.GT_HEADWAY.name]):
        return int(convert.stamp_to_ns(msg.header.stamp))
    raise RunError(f'{bag}: no ground truth ({contract.GT_HEADWAY.name}) to score against')


def score_bag(bag: Path | str, filter_params: LeadFilterParams, start_s: float = 0.0, *,
              error_scale: float = 1.0) -> tuple[LeadStateMetrics, LeadStateMetrics]:
    """(the recorded ``/acc/lead``'s metrics, the replay's with ``filter_params``), over
    the states from ``start_s`` of scenario time on; ``error_scale``: the replay's
    what-if (:func:`replay_lead`).

    Raises:
        RunError: for a bag without controller diagnostics or ground truth.
    """
    series = read_series(bag)
    rp = run_params(series)
    fm = frame_metrics(series, stop_distance_m=rp.stop_distance_m,
                       time_headway_s=rp.time_headway_s)
    states = replay_lead(bag, filter_params, supervisor_params_of(series),
                         error_scale=error_scale, trained_max_m=rp.trained_range_m[1])
    replayed = with_lead_states(series, states, _first_truth_ns(bag))
    return (lead_state_metrics(lead_states_from(series, start_s), fm, rp.trained_range_m[1]),
            lead_state_metrics(lead_states_from(replayed, start_s), fm,
                               rp.trained_range_m[1]))


def pooled(scores: list[LeadStateMetrics]) -> dict[str, float]:
    """Frame-weighted pool of per-bag metrics: RMSEs from the summed squares, the
    coverage from the summed hits, over every in-range frame of every bag."""
    n = sum(s.get('in_range_count', 0) for s in scores)
    if n == 0:
        return {'in_range_count': 0}
    def pool(key: str, squared: bool) -> float:
        total = sum(s['in_range_count'] * (s[key] ** 2 if squared else s[key])  # type: ignore[literal-required]
                    for s in scores if s.get('in_range_count', 0))
        return math.sqrt(total / n) if squared else total / n
    return {'in_range_count': n,
            'gap_rmse_in_range_m': pool('gap_rmse_in_range_m', True),
            'rel_speed_rmse_in_range_mps': pool('rel_speed_rmse_in_range_mps', True),
            'rel_speed_coverage_2sigma_in_range': pool('rel_speed_coverage_2sigma_in_range',
                                                       False)}


def find_bags(paths: list[Path]) -> list[Path]:
    """Every bag named: a bag folder itself, or every ``bag`` folder below a folder.

    Raises:
        RunError: for a path that holds no bag.
    """
    out: list[Path] = []
    for p in paths:
        if (p / 'metadata.yaml').exists():
            out.append(p)
            continue
        found = sorted(q.parent for q in p.glob('**/bag/metadata.yaml'))
        if not found:
            raise RunError(f'{p}: no bag (a folder with metadata.yaml) in it')
        out.extend(found)
    return out


def filter_settings(assignments: list[str]) -> LeadFilterParams:
    """The default filter settings with ``KEY=VALUE`` overrides (VALUE is YAML).

    Raises:
        RunError: for an unknown key or a malformed assignment (a bad value, or one of
            the wrong type, raises the filter's own ParameterError).
    """
    known = {f.name for f in fields(LeadFilterParams)}
    values: dict[str, Any] = {}
    for item in assignments:
        key, sep, value = item.partition('=')
        if not sep or key not in known:
            raise RunError(f'--set {item!r}: expected KEY=VALUE with KEY one of '
                           f'{", ".join(sorted(known))}')
        values[key] = yaml.safe_load(value)
    return LeadFilterParams(**typed_settings(LeadFilterParams, values))


def main(args: argparse.Namespace) -> int:
    """``acc lead-replay``: print the recorded and replayed scores, optionally as JSON."""
    params = filter_settings(args.set or [])
    bags = find_bags([Path(p) for p in args.bags])
    rows: list[dict[str, Any]] = []
    recorded: list[LeadStateMetrics] = []
    replayed: list[LeadStateMetrics] = []
    for bag in bags:
        rec, rep = score_bag(bag, params, args.skip_first, error_scale=args.error_scale)
        recorded.append(rec)
        replayed.append(rep)
        rows.append({'bag': str(bag), 'recorded': rec, 'replayed': rep})
        print(f'{bag}: in range {rep.get("in_range_count", 0)} frames; relative-speed '
              f'RMSE recorded {rec.get("rel_speed_rmse_in_range_mps", math.nan):.3f}, '
              f'replayed {rep.get("rel_speed_rmse_in_range_mps", math.nan):.3f} m/s')
    pools = {'recorded': pooled(recorded), 'replayed': pooled(replayed)}
    out = {'filter': asdict(params), 'skip_first_s': args.skip_first,
           'error_scale': args.error_scale, 'bags': rows, 'pooled': pools}
    for what, p in pools.items():
        if p['in_range_count']:
            print(f'pooled, {what}: relative-speed RMSE {p["rel_speed_rmse_in_range_mps"]:.3f}'
                  f' m/s, 2-sigma coverage {p["rel_speed_coverage_2sigma_in_range"]:.3f}, '
                  f'gap RMSE {p["gap_rmse_in_range_m"]:.3f} m over {p["in_range_count"]} '
                  f'frames of {len(bags)} bags')
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1, sort_keys=True) + '\n')
    return 0
