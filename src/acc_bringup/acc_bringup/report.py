"""Run metrics and the Fig. 5-style plot, computed from any bag with the contract topics.

``acc report BAG`` and ``acc run`` (over DDS or in process) all call :func:`summarize`
and :func:`plot_run`, so every run is judged by the same code.

Definitions (ground truth from ``/ground_truth/*`` and ``/vehicle/odom``, 10 Hz):

* time to collision: d / (v_ego - v_lead) while the ego is faster (closing);
* time to safety: the first time d >= d_s + T_s v (0 if it holds at the start);
* unsafe share: the fraction of samples with d < d_s + T_s v;
* jerk: second difference of the ego speed from odometry;
* speed-tracking RMSE: RMSE of v_ego - v_s over samples where the lead is faster than v_s.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from acc_bringup.summary import (
    LeadStateMetrics,
    RunSummary,
    describe,
    write_summary,
)
from acc_msgs_py import contract, convert
from acc_msgs_py.bag import BagReader
from acc_msgs_py.lead_status import prob_beyond
from acc_perception.evaluate import gaussian_metrics


@dataclass
class RunSeries:
    """Time series read from a bag (times in seconds)."""

    gt_t: list[float] = field(default_factory=list)
    gt_d: list[float] = field(default_factory=list)
    ego_t: list[float] = field(default_factory=list)
    ego_v: list[float] = field(default_factory=list)
    lead_t: list[float] = field(default_factory=list)
    lead_v: list[float] = field(default_factory=list)
    est_t: list[float] = field(default_factory=list)
    est_mean: list[float] = field(default_factory=list)
    est_var: list[float] = field(default_factory=list)
    cmd_t: list[float] = field(default_factory=list)
    cmd_a: list[float] = field(default_factory=list)
    lead_est_t: list[float] = field(default_factory=list)     # the controller's /acc/lead
    lead_est_gap: list[float] = field(default_factory=list)
    lead_est_gap_var: list[float] = field(default_factory=list)
    lead_est_rel: list[float] = field(default_factory=list)
    lead_est_rel_var: list[float] = field(default_factory=list)
    lead_est_in_range: list[bool] = field(default_factory=list)
    set_speed: float = math.nan
    diagnostics: dict[str, list[dict[str, str]]] = field(default_factory=dict)
    truncated: bool = False


def read_series(bag: Path | str) -> RunSeries:
    """Collect the series the metrics need from ``bag``."""
    reader = BagReader(bag)
    s = RunSeries()
    topics = [contract.GT_HEADWAY.name, contract.EGO_ODOM.name, contract.GT_LEAD_ODOM.name,
              contract.HEADWAY.name, contract.ACCEL_CMD.name, contract.SET_SPEED.name,
              contract.LEAD_STATE.name, contract.DIAGNOSTICS.name]
    for topic, stamp, msg in reader.messages(topics):
        t = stamp / 1e9
        if topic == contract.GT_HEADWAY.name:
            s.gt_t.append(convert.stamp_to_ns(msg.header.stamp) / 1e9)
            s.gt_d.append(float(msg.range))
        elif topic == contract.EGO_ODOM.name:
            s.ego_t.append(convert.stamp_to_ns(msg.header.stamp) / 1e9)
            s.ego_v.append(float(msg.twist.twist.linear.x))
        elif topic == contract.GT_LEAD_ODOM.name:
            s.lead_t.append(convert.stamp_to_ns(msg.header.stamp) / 1e9)
            s.lead_v.append(float(msg.twist.twist.linear.x))
        elif topic == contract.HEADWAY.name:
            est = convert.headway_from_msg(msg)
            s.est_t.append(est.stamp_ns / 1e9)
            s.est_mean.append(est.mean_m)
            s.est_var.append(est.var_m2)
        elif topic == contract.ACCEL_CMD.name:
            cmd = convert.accel_from_msg(msg)
            s.cmd_t.append(cmd.stamp_ns / 1e9)
            s.cmd_a.append(cmd.accel_mps2)
        elif topic == contract.SET_SPEED.name:
            s.set_speed = float(msg.data)
        elif topic == contract.LEAD_STATE.name:
            lead = convert.lead_from_msg(msg)
            s.lead_est_t.append(lead.stamp_ns / 1e9)
            s.lead_est_gap.append(lead.gap_m)
            s.lead_est_gap_var.append(lead.gap_var_m2)
            s.lead_est_rel.append(lead.rel_speed_mps)
            s.lead_est_rel_var.append(lead.rel_speed_var_m2s2)
            s.lead_est_in_range.append(lead.in_range)
        else:
            for st in msg.status:
                s.diagnostics.setdefault(st.name, []).append(
                    {'t': f'{t}', 'message': st.message,
                     **{kv.key: kv.value for kv in st.values}})
    s.truncated = reader.truncated
    # times relative to the first ground-truth sample (scenario time; the simulator's
    # stamps start one control period after 0)
    t0 = s.gt_t[0] if s.gt_t else (s.est_t[0] if s.est_t else 0.0)
    for name in ('gt_t', 'ego_t', 'lead_t', 'est_t', 'cmd_t', 'lead_est_t'):
        setattr(s, name, [x - t0 for x in getattr(s, name)])
    return s


def _diag_values(s: RunSeries, name: str, key: str) -> list[float]:
    out = []
    for row in s.diagnostics.get(name, []):
        try:
            out.append(float(row[key]))
        except (KeyError, ValueError):
            continue
    return out


DEFAULT_STOP_DISTANCE_M = 15.0
"""d_s assumed for a bag whose controller diagnostics do not carry it (the controller's
default)."""
DEFAULT_TIME_HEADWAY_S = 0.0
"""T_s assumed likewise."""
DEFAULT_TRAINED_RANGE_M = (1.0, 25.0)
"""The model's trained range assumed for a bag whose perception diagnostics do not carry
it (the shipped models' range)."""


@dataclass(frozen=True)
class RunParams:
    """The parameters a run's metrics depend on, as the run itself reported them."""

    stop_distance_m: float
    time_headway_s: float
    trained_range_m: tuple[float, float]
    spacing_from: str           # 'bag' (controller diagnostics), 'default' or 'argument'
    trained_range_from: str     # 'bag' (perception diagnostics) or 'default'


def last_diagnostic_value(s: RunSeries, name: str, key: str) -> float | None:
    """The newest finite value of ``key`` in the diagnostics of ``name``, or None."""
    values = [v for v in _diag_values(s, name, key) if math.isfinite(v)]
    return values[-1] if values else None


def run_params(series: RunSeries, *, stop_distance_m: float | None = None,
               time_headway_s: float | None = None) -> RunParams:
    """d_s, T_s and the trained range of the run in ``series``: given arguments win,
    then what the controller's and perception's diagnostics in the bag say, then the
    defaults above (and the result says which)."""
    ds = last_diagnostic_value(series, contract.DIAG_CONTROLLER, 'stop_distance_m')
    ts = last_diagnostic_value(series, contract.DIAG_CONTROLLER, 'time_headway_s')
    spacing_from = 'bag' if ds is not None and ts is not None else 'default'
    if stop_distance_m is not None or time_headway_s is not None:
        spacing_from = 'argument'
    ds = stop_distance_m if stop_distance_m is not None else (
        ds if ds is not None else DEFAULT_STOP_DISTANCE_M)
    ts = time_headway_s if time_headway_s is not None else (
        ts if ts is not None else DEFAULT_TIME_HEADWAY_S)
    lo = last_diagnostic_value(series, contract.DIAG_PERCEPTION, 'trained_min_m')
    hi = last_diagnostic_value(series, contract.DIAG_PERCEPTION, 'trained_max_m')
    if lo is not None and hi is not None and lo < hi:
        return RunParams(ds, ts, (lo, hi), spacing_from, 'bag')
    return RunParams(ds, ts, DEFAULT_TRAINED_RANGE_M, spacing_from, 'default')


@dataclass(frozen=True)
class FrameMetrics:
    """Per-frame safety and comfort quantities of a run (ground truth, 10 Hz frames)."""

    t: np.ndarray            # frame times [s]
    d: np.ndarray            # true headway [m]
    v: np.ndarray            # ego speed [m/s]
    v_lead: np.ndarray       # lead speed [m/s]
    ttc: np.ndarray          # time to collision [s] (inf while not closing)
    safe: np.ndarray         # d >= d_s + T_s v
    accel: np.ndarray        # ego acceleration between frames [m/s^2] (n - 1)
    jerk: np.ndarray         # its rate [m/s^3] (n - 2)


def frame_metrics(series: RunSeries, *, stop_distance_m: float = 15.0,
                  time_headway_s: float = 0.0) -> FrameMetrics:
    """The per-frame arrays :func:`summarize` and the batch pooling are computed from."""
    s = series
    n = min(len(s.gt_t), len(s.gt_d), len(s.ego_v), len(s.lead_v))
    t, d = np.array(s.gt_t[:n], float), np.array(s.gt_d[:n], float)
    v, vl = np.array(s.ego_v[:n], float), np.array(s.lead_v[:n], float)
    closing = v - vl
    ttc = np.where(closing > 1e-6, d / np.maximum(closing, 1e-9), np.inf)
    safe = d >= stop_distance_m + time_headway_s * v
    dt = np.diff(t)
    accel = np.diff(v) / dt if n >= 2 else np.zeros(0)
    jerk = np.diff(accel) / dt[1:] if n >= 3 else np.zeros(0)
    return FrameMetrics(t, d, v, vl, ttc, safe, accel, jerk)


def collision(series: RunSeries, fm: FrameMetrics | None = None) -> tuple[bool, float | None]:
    """Whether the run ended in a collision, and when [s].

    The episode ends at the contact, usually before a frame with d <= 0 is recorded, so
    the simulator's final diagnostics decide as well."""
    fm = fm or frame_metrics(series)
    t, d = fm.t, fm.d
    sim_final = (series.diagnostics.get(contract.DIAG_SIM) or [{}])[-1]
    touched = bool(d.size and d.min() <= 0)
    collided = touched or sim_final.get('message') == 'collision'
    if touched:
        return True, float(t[np.argmax(d <= 0)])
    if collided and 'collision_time_s' in sim_final:
        return True, float(sim_final['collision_time_s'])
    return collided, None


def lead_state_metrics(s: RunSeries, fm: FrameMetrics,
                       range_max_m: float = DEFAULT_TRAINED_RANGE_M[1]) -> LeadStateMetrics:
    """The controller's lead state (``/acc/lead``) against the truth: gap and relative
    speed errors over the frames it called in range (its gap within the perception's
    range, and the true gap within ``range_max_m``), and the 2-sigma coverage of the
    relative speed there."""
    t = np.array(s.lead_est_t)
    gap_true = np.interp(t, fm.t, fm.d)
    rel_true = np.interp(t, s.lead_t, s.lead_v) - np.interp(t, s.ego_t, s.ego_v)
    gap_err = np.array(s.lead_est_gap) - gap_true
    rel_err = np.array(s.lead_est_rel) - rel_true
    rel_sd = np.sqrt(np.maximum(np.array(s.lead_est_rel_var), 0.0))
    inside = np.array(s.lead_est_in_range, dtype=bool) & (gap_true <= range_max_m)
    out: LeadStateMetrics = {'count': int(t.size), 'in_range_count': int(inside.sum())}
    if inside.any():
        out['gap_rmse_in_range_m'] = float(np.sqrt(np.mean(gap_err[inside] ** 2)))
        out['rel_speed_rmse_in_range_mps'] = float(np.sqrt(np.mean(rel_err[inside] ** 2)))
        out['rel_speed_coverage_2sigma_in_range'] = float(
            np.mean(np.abs(rel_err[inside]) <= 2 * rel_sd[inside]))
    return out


def summarize(series: RunSeries, *, stop_distance_m: float | None = None,
              time_headway_s: float | None = None) -> RunSummary:
    """Compute the run metrics (see the module docstring) with the run's own d_s, T_s
    and trained range (:func:`run_params`)."""
    s = series
    rp = run_params(s, stop_distance_m=stop_distance_m, time_headway_s=time_headway_s)
    fm = frame_metrics(s, stop_distance_m=rp.stop_distance_m, time_headway_s=rp.time_headway_s)
    t, d, v, vl, n = fm.t, fm.d, fm.v, fm.v_lead, fm.t.size
    out: dict[str, Any] = {'duration_s': float(t[-1] - t[0]) if n else 0.0, 'samples': n,
                           'bag_truncated': s.truncated,
                           'spacing': {'stop_distance_m': rp.stop_distance_m,
                                       'time_headway_s': rp.time_headway_s,
                                       'from': rp.spacing_from},
                           'trained_range_m': {'min': rp.trained_range_m[0],
                                               'max': rp.trained_range_m[1],
                                               'from': rp.trained_range_from}}
    sim_final = (s.diagnostics.get(contract.DIAG_SIM) or [{}])[-1]
    out['collision'], out['collision_time_s'] = collision(s, fm)
    if n:
        ttc, safe = fm.ttc, fm.safe
        out['min_headway_m'] = float(d.min())
        out['min_ttc_s'] = float(ttc.min()) if np.isfinite(ttc).any() else None
        out['ttc_below_2s_share'] = float(np.mean(ttc < 2.0))
        out['ttc_below_4s_share'] = float(np.mean(ttc < 4.0))
        out['time_to_safety_s'] = float(t[np.argmax(safe)] - t[0]) if safe.any() else None
        out['unsafe_share'] = float(np.mean(~safe))
        if n >= 3:
            acc, jerk = fm.accel, fm.jerk
            out['jerk_max_abs_mps3'] = float(np.max(np.abs(jerk)))
            out['jerk_p95_abs_mps3'] = float(np.percentile(np.abs(jerk), 95))
            out['accel_max_abs_mps2'] = float(np.max(np.abs(acc)))
        vs = s.set_speed
        faster = vl > vs if math.isfinite(vs) else np.zeros(n, bool)
        out['set_speed_mps'] = vs if math.isfinite(vs) else None
        out['speed_tracking_rmse_mps'] = (float(np.sqrt(np.mean((v[faster] - vs) ** 2)))
                                          if faster.any() else None)
    if s.cmd_a:
        a = np.array(s.cmd_a)
        out['command'] = {'count': int(a.size), 'min_mps2': float(a.min()),
                          'max_mps2': float(a.max())}
    if s.est_t and n:
        truth = np.interp(s.est_t, t, d)
        mean, var = np.array(s.est_mean, float), np.array(s.est_var, float)
        keys = ('count', 'rmse_m', 'mean_sigma_m', 'coverage_1sigma', 'coverage_2sigma')
        g = gaussian_metrics(truth, mean, var)
        out['estimation'] = {k: g[k] for k in keys}
        # the model's trained range on its own as well
        lo, hi = rp.trained_range_m
        inside = (truth >= lo) & (truth <= hi)
        if inside.any():
            g = gaussian_metrics(truth[inside], mean[inside], var[inside])
            out['estimation'].update({f'in_range_{k}': g[k] for k in keys})
        beyond = truth > hi
        if beyond.any():
            g = gaussian_metrics(truth[beyond], mean[beyond], var[beyond])
            p_beyond = np.array([prob_beyond(m, v, hi) for m, v in
                                 zip(mean[beyond], var[beyond], strict=True)])
            out['estimation'].update(
                beyond_range_count=int(beyond.sum()),
                beyond_range_p_beyond_ge_0_9=float(np.mean(p_beyond >= 0.9)),
                beyond_range_coverage_3sigma=g['coverage_3sigma'],
                beyond_range_mean_sigma_m=g['mean_sigma_m'])
    if s.lead_est_t and n and len(s.lead_t) and len(s.ego_t):
        out['lead_state'] = lead_state_metrics(s, fm, rp.trained_range_m[1])
    out['missed_deadlines'] = {
        'estimates': int(float(sim_final.get('missed_estimate_deadlines', 0) or 0)),
        'commands': int(float(sim_final.get('missed_command_deadlines', 0) or 0))}
    out['inference_latency_s'] = describe(_diag_values(s, contract.DIAG_PERCEPTION,
                                                     'inference_latency_s'))
    # perception's count of estimates outside its model's training range (WARN status)
    outside = _diag_values(s, contract.DIAG_PERCEPTION, 'outside_trained_range_pairs')
    out['estimates_outside_trained_range'] = int(max(outside)) if outside else None
    out['solve_time_us'] = describe(_diag_values(s, contract.DIAG_CONTROLLER, 'solve_time_us'))
    statuses = [r.get('status', '') for r in s.diagnostics.get(contract.DIAG_CONTROLLER, [])]
    out['controller_fallback_ticks'] = int(sum(1 for x in statuses if x and x != 'solved'))
    # built key by key above; tests/acc_bringup/test_report.py checks it against the type
    return cast(RunSummary, out)


def plot_run(series: RunSeries, path: Path | str, *, title: str = '',
             stop_distance_m: float | None = None, time_headway_s: float | None = None) -> Path:
    """Draw the paper's Fig. 5 panels: (a) estimate vs truth with 1/2/3-sigma bands,
    (b) unsafe region and trajectory, (c) lead and ego speeds, (d) commanded acceleration."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    s = series
    rp = run_params(series, stop_distance_m=stop_distance_m, time_headway_s=time_headway_s)
    stop_distance_m, time_headway_s = rp.stop_distance_m, rp.time_headway_s
    lead_panel = bool(s.lead_est_t)
    fig, ax = plt.subplots(5 if lead_panel else 4, 1, figsize=(8, 13.5 if lead_panel else 11),
                           sharex=False)
    et, em = np.array(s.est_t), np.array(s.est_mean)
    sd = np.sqrt(np.maximum(np.array(s.est_var), 0.0))
    for k, alpha in ((3, 0.15), (2, 0.25), (1, 0.4)):
        ax[0].fill_between(et, em - k * sd, em + k * sd, color='tab:purple', alpha=alpha,
                           lw=0, label=f'{k}$\\sigma$')
    ax[0].plot(et, em, color='tab:blue', lw=1.2, label='estimate $p_k$')
    ax[0].plot(s.gt_t, s.gt_d, color='tab:red', lw=1.2, label='true $d_k$')
    ax[0].set_ylabel('headway [m]')
    ax[0].set_xlabel('time [s]')
    ax[0].legend(loc='upper right', fontsize=8, ncol=3)
    ax[0].set_title('(a) headway estimate', fontsize=10)
    n = min(len(s.gt_d), len(s.ego_v), len(s.lead_v))
    if n:
        dv = np.array(s.lead_v[:n]) - np.array(s.ego_v[:n])
        d = np.array(s.gt_d[:n])
        vmax = max(float(np.max(s.ego_v[:n])), 1.0)
        ax[1].fill_between([-12, 12], [0, 0],
                           [stop_distance_m + time_headway_s * vmax] * 2, color='tab:red',
                           alpha=0.2, label='unsafe: $d < d_s + T_s v$')
        ax[1].plot(dv, d, color='tab:blue', lw=1.2, label='trajectory')
        ax[1].plot(dv[:1], d[:1], 'o', color='tab:green', label='start')
        ax[1].set_xlabel('relative speed $v^{(l)} - v$ [m/s]')
        ax[1].set_ylabel('headway [m]')
        ax[1].set_xlim(min(-6, dv.min() - 1), max(6, dv.max() + 1))
        ax[1].legend(fontsize=8)
        ax[1].set_title('(b) unsafe region and trajectory', fontsize=10)
    ax[2].plot(s.lead_t, s.lead_v, color='tab:orange', label='lead')
    ax[2].plot(s.ego_t, s.ego_v, color='tab:blue', label='ego')
    if math.isfinite(s.set_speed):
        ax[2].axhline(s.set_speed, color='k', ls='--', lw=0.8, label='$v_s$')
    ax[2].set_ylabel('speed [m/s]')
    ax[2].set_xlabel('time [s]')
    ax[2].legend(fontsize=8)
    ax[2].set_title('(c) speeds', fontsize=10)
    ax[3].step(s.cmd_t, s.cmd_a, where='post', color='tab:blue')
    ax[3].set_ylabel('command [m/s$^2$]')
    ax[3].set_xlabel('time [s]')
    ax[3].set_title('(d) commanded acceleration', fontsize=10)
    if lead_panel:
        lt, lr = np.array(s.lead_est_t), np.array(s.lead_est_rel)
        lsd = np.sqrt(np.maximum(np.array(s.lead_est_rel_var), 0.0))
        ax[4].fill_between(lt, lr - 2 * lsd, lr + 2 * lsd, color='tab:purple', alpha=0.25,
                           lw=0, label='2$\\sigma$')
        ax[4].plot(lt, lr, color='tab:blue', lw=1.2, label='controller\'s lead state')
        m = min(len(s.lead_t), len(s.ego_t))
        if m:
            ax[4].plot(s.lead_t[:m], np.array(s.lead_v[:m]) - np.array(s.ego_v[:m]),
                       color='tab:red', lw=1.2, label='true')
        ax[4].set_ylabel('relative speed [m/s]')
        ax[4].set_xlabel('time [s]')
        ax[4].legend(fontsize=8)
        ax[4].set_title('(e) lead state (/acc/lead): relative speed', fontsize=10)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def report(bag: Path | str, *, out_dir: Path | str | None = None, title: str = '',
           stop_distance_m: float | None = None, time_headway_s: float | None = None,
           plot: bool = True, latency_log: Path | None = None,
           publish_logs: tuple[Path, Path] | None = None) -> RunSummary:
    """Write ``summary.json`` (and ``run.png``) for ``bag`` into ``out_dir``; return the
    summary. With a lockstep run's ``latency_log`` (the simulator's waits), the summary
    gets ``dds_overhead``: what the graph added above inference
    (:func:`acc_bringup.latency.pipeline_overhead`); with perception's and the
    controller's ``publish_logs`` (:mod:`acc_msgs_py.publish_log`) too, it also times the
    estimates' and commands' publication."""
    series = read_series(bag)
    summary = summarize(series, stop_distance_m=stop_distance_m, time_headway_s=time_headway_s)
    if latency_log is not None and latency_log.exists():
        from acc_bringup.latency import pipeline_overhead, read_waits
        from acc_msgs_py.publish_log import read_publish_rows

        published = None if publish_logs is None else (
            read_publish_rows(publish_logs[0], 'estimate'),
            read_publish_rows(publish_logs[1], 'command'))
        summary['dds_overhead'] = pipeline_overhead(
            read_waits(latency_log), series.diagnostics.get(contract.DIAG_PERCEPTION, []),
            published)
    out = Path(out_dir) if out_dir is not None else Path(bag).parent
    out.mkdir(parents=True, exist_ok=True)
    write_summary(out / 'summary.json', summary)
    if plot:
        plot_run(series, out / 'run.png', title=title, stop_distance_m=stop_distance_m,
                 time_headway_s=time_headway_s)
    return summary


BUDGET_LINE_STAGES = 3
"""How many of the latency budget's stages, largest median first, the summary names."""


def human_summary(summary: RunSummary) -> str:
    """A few lines for people."""
    def f(key: str, fmt: str = '{:.2f}') -> str:
        val = summary.get(key)
        return 'n/a' if val is None else fmt.format(val)

    est = summary.get('estimation', {})
    lines = [
        "collision: " + ('YES at ' + f('collision_time_s') + ' s'
                         if summary.get('collision') else 'no'),
        f"min headway {f('min_headway_m')} m, min TTC {f('min_ttc_s')} s, "
        f"time to safety {f('time_to_safety_s')} s, unsafe share {f('unsafe_share', '{:.1%}')}",
        f"jerk max {f('jerk_max_abs_mps3')} / p95 {f('jerk_p95_abs_mps3')} m/s^3, "
        f"speed-tracking RMSE {f('speed_tracking_rmse_mps')} m/s",
    ]
    if est:
        lines.append(f"estimate RMSE {est['rmse_m']:.2f} m, "
                     f"mean sigma {est['mean_sigma_m']:.2f} m, 1/2-sigma coverage "
                     f"{est['coverage_1sigma']:.0%}/{est['coverage_2sigma']:.0%}")
        lo, hi = summary['trained_range_m']['min'], summary['trained_range_m']['max']
        if 'in_range_rmse_m' in est:
            lines.append(f"  within the trained {lo:g}-{hi:g} m: RMSE "
                         f"{est['in_range_rmse_m']:.2f} m, mean "
                         f"sigma {est['in_range_mean_sigma_m']:.2f} m, 1/2-sigma coverage "
                         f"{est['in_range_coverage_1sigma']:.0%}/"
                         f"{est['in_range_coverage_2sigma']:.0%}")
        if 'beyond_range_count' in est:
            lines.append(f"  beyond {hi:g} m ({est['beyond_range_count']} estimates): "
                         f"P(d > {hi:g} m) >= 0.9 in "
                         f"{est['beyond_range_p_beyond_ge_0_9']:.0%}, truth within 3 sigma "
                         f"in {est['beyond_range_coverage_3sigma']:.0%}, mean sigma "
                         f"{est['beyond_range_mean_sigma_m']:.1f} m")
    if summary.get('estimates_outside_trained_range'):
        lines.append(f"  estimates outside the model's trained range: "
                     f"{summary['estimates_outside_trained_range']}")
    md = summary.get('missed_deadlines', {})
    lines.append(f"missed deadlines: {md.get('estimates', 0)} estimates, "
                 f"{md.get('commands', 0)} commands; fallback ticks "
                 f"{summary.get('controller_fallback_ticks', 0)}")
    dds = summary.get('dds_overhead', {})
    e = cast(dict[str, Any], dds.get('estimate_above_inference_ms', {}))
    c = cast(dict[str, Any], dds.get('command_above_inference_ms', {}))
    if e.get('count') and c.get('count'):
        lines.append(f"DDS and nodes above inference: estimate {e['median']:.2f} ms "
                     f"median / {e['p99']:.2f} ms p99, command {c['median']:.2f} / "
                     f"{c['p99']:.2f} ms ({dds['frames_joined']} frames)")
    pe = cast(dict[str, Any], dds.get('estimate_published_above_inference_ms', {}))
    pc = cast(dict[str, Any], dds.get('command_published_above_inference_ms', {}))
    if pe.get('count') and pc.get('count'):
        lines.append(f"  to their publication: estimate {pe['median']:.2f} / "
                     f"{pe['p99']:.2f} ms, command {pc['median']:.2f} / {pc['p99']:.2f} ms")
    stages = [row for row in cast(dict[str, Any], dds.get('budget', {})).get('stages', [])
              if row.get('count') and row.get('short') != 'inference']
    if stages:
        top = sorted(stages, key=lambda row: -float(row['median']))[:BUDGET_LINE_STAGES]
        lines.append('  largest stages (medians): ' + ', '.join(
            f"{row['short']} {row['median']:.2f} ms" for row in top)
            + ' (summary.json: dds_overhead.budget)')
    return '\n'.join(lines)


def _report_cmd(args: argparse.Namespace) -> int:
    summary = report(args.bag, out_dir=args.out, plot=not args.no_plot)
    print(json.dumps(summary, indent=2, sort_keys=True) if args.json else human_summary(summary))
    if summary['bag_truncated']:
        print(f'[acc report] {args.bag} was not closed by its recorder (killed?): read up to '
              f'its last complete chunk. `acc bag repair {args.bag}` rewrites it into a '
              'complete bag that ros2 bag and rosbags open.', file=sys.stderr)
    return 0


def register(sub: Any) -> None:
    """Add ``acc report``."""
    p = sub.add_parser('report', help='metrics and plot of a recorded run',
                       description='Compute summary.json and run.png from any bag carrying the '
                                   'contract topics.')
    p.add_argument('bag', type=Path)
    p.add_argument('--out', type=Path, help='output folder (default: next to the bag)')
    p.add_argument('--no-plot', action='store_true')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.set_defaults(func=_report_cmd)
