"""How well the relative speed can be read off a run's estimates at all: independent
estimators against the truth, over the same frames ``acc lead-replay`` scores.

    .venv/bin/python scripts/lead_speed_baselines.py BAG [BAG ...]

For every in-range estimate (read against the run's range as the controller reads it,
true gap inside the range) it fits a straight line to the in-range estimates of a time
window and takes its slope as the relative speed:

* causal windows (the past 0.5 / 1 / 1.5 / 2 s, as a filter must), on the gap itself and
  on the lead's position (gap plus the ego's travelled distance, whose slope minus the
  ego speed is the relative speed: the ego's own acceleration then does not bend the
  line);
* centred windows (+-0.5 / +-1 s): not causal, they use frames after the one scored, so
  they say what the estimates hold, not what a controller could know in time.

Prints the RMSE of each against the truth (lead speed minus ego speed), pooled over the
bags, and the autocorrelation of the estimates' errors over the scored frames (each
run's mean error removed first) at lags of 1-10 frames: the correlation time the lead
filter's error state models. None of this shares code with the lead filter.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from acc_msgs_py import contract, convert
from acc_msgs_py.bag import read_messages
from acc_msgs_py.lead_status import LeadStatus, lead_status


def _frames(bag: Path) -> dict[str, np.ndarray]:
    est, ego, gap, lead, rng = {}, {}, {}, {}, None
    for topic, _log, msg in read_messages(bag, [contract.HEADWAY.name, contract.EGO_ODOM.name,
                                                contract.GT_HEADWAY.name,
                                                contract.GT_LEAD_ODOM.name,
                                                contract.DIAGNOSTICS.name]):
        if topic == contract.DIAGNOSTICS.name:
            for st in msg.status:
                for kv in st.values:
                    if st.name == contract.DIAG_CONTROLLER and kv.key == 'lead_range_max_m':
                        rng = float(kv.value)
            continue
        s = convert.stamp_to_ns(msg.header.stamp)
        if topic == contract.HEADWAY.name:
            e = convert.headway_from_msg(msg)
            est[s] = (e.mean_m, e.var_m2)
        elif topic == contract.EGO_ODOM.name:
            ego[s] = float(msg.twist.twist.linear.x)
        elif topic == contract.GT_HEADWAY.name:
            gap[s] = float(msg.range)
        else:
            lead[s] = float(msg.twist.twist.linear.x)
    if rng is None:
        raise SystemExit(f'{bag}: no controller diagnostics with lead_range_max_m')
    stamps = sorted(set(est) & set(ego) & set(gap) & set(lead))
    t = np.array(stamps, float) / 1e9
    v = np.array([ego[s] for s in stamps])
    travelled = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    inside = np.array([lead_status(*est[s], rng, 3.0 * rng) is LeadStatus.IN_RANGE
                       for s in stamps])
    return {'t': t, 'z': np.array([est[s][0] for s in stamps]), 'v': v,
            'error': np.array([est[s][0] - gap[s] for s in stamps]),
            'x': travelled, 'truth': np.array([lead[s] - ego[s] for s in stamps]),
            'inside': inside, 'scored': inside & (np.array([gap[s] for s in stamps]) <= rng)}


def _errors(f: dict[str, np.ndarray], before: float, after: float, lead_frame: bool
            ) -> np.ndarray:
    out = []
    for k in np.flatnonzero(f['scored']):
        sel = f['inside'] & (f['t'] >= f['t'][k] - before - 1e-9) & (
            f['t'] <= f['t'][k] + after + 1e-9)
        if sel.sum() < 3:
            out.append(0.0 - f['truth'][k])      # no slope yet: a relative speed of 0
            continue
        y = f['z'][sel] + (f['x'][sel] if lead_frame else 0.0)
        slope = float(np.polyfit(f['t'][sel], y, 1)[0])
        out.append(slope - (f['v'][k] if lead_frame else 0.0) - f['truth'][k])
    return np.array(out)


def main(argv: list[str]) -> int:
    frames = [_frames(Path(b)) for b in argv]
    windows = [(f'past {w:g} s, {"lead position" if lead else "gap"}', w, 0.0, lead)
               for w in (0.5, 1.0, 1.5, 2.0) for lead in (False, True)]
    windows += [(f'centred +-{w:g} s (not causal), gap', w, w, False) for w in (0.5, 1.0)]
    for name, before, after, lead in windows:
        err = np.concatenate([_errors(f, before, after, lead) for f in frames])
        print(f'{name:40s} relative-speed RMSE {np.sqrt(np.mean(err ** 2)):.3f} m/s '
              f'over {err.size} frames')
    # the errors of the scored frames, each run's mean removed; NaN elsewhere
    resid = [np.where(f['scored'], f['error'] - f['error'][f['scored']].mean(), np.nan)
             for f in frames if f['scored'].any()]
    var = np.nanmean(np.concatenate(resid) ** 2)
    for lag in (1, 2, 3, 5, 10):
        prods = np.concatenate([r[:-lag] * r[lag:] for r in resid if r.size > lag])
        print(f'error autocorrelation at {lag * 0.1:.1f} s: {np.nanmean(prods) / var:.3f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
