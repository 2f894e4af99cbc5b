"""Evaluation of an ensemble on a dataset: accuracy, likelihood and calibration.

Metrics, for the ensemble and every member, over the frames whose lead lies inside
the dataset's range, overall and per distance bin (:func:`distance_bins`: 1-5, ...,
20-25 m for the default camera, 10 m bins for a 100 m one): RMSE, MAE, relative RMSE
(RMSE / mean true distance of the bin), the Gaussian negative log-likelihood per sample
0.5 log(2 pi sigma^2) + (d - p)^2 / (2 sigma^2), mean predicted sigma, and the share of
truths inside p +- k sigma for k = 1, 2, 3 (a calibrated Gaussian gives 0.683, 0.954,
0.997).

Frames with the lead beyond the range and frames without a lead get rows of their
own (:func:`censored_rows`): the share whose estimate puts P(d > R) at or above 0.9,
how the estimates read (:func:`acc_msgs_py.lead_status.lead_status`), their mean
sigma against the last in-range bin's, and for far leads the share of truths inside
p +- k sigma (the simulator knows their distance; training saw only "d > R").
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from acc_msgs_py.dataset import (
    LABEL_BEYOND_RANGE,
    LABEL_IN_RANGE,
    LABEL_KINDS,
    LABEL_NO_LEAD,
    Dataset,
    load_dataset,
)
from acc_msgs_py.lead_status import LeadStatus, lead_status, prob_beyond
from acc_perception.calibration import distance_bins

if TYPE_CHECKING:       # torch is imported where a model runs: the metrics stay light
    from acc_perception.inference import HeadwayEstimator

BINS_M: tuple[tuple[float, float], ...] = distance_bins(1.0, 25.0)
"""The default camera's bins."""
Array = npt.NDArray[np.float64]
CONFIDENT_BEYOND = 0.9
"""P(d > R) a beyond-range or empty frame's estimate should reach."""


def gaussian_metrics(truth: Array, mean: Array, var: Array) -> dict[str, float]:
    """Accuracy and calibration metrics of Gaussian predictions."""
    if truth.size == 0:
        return {'count': 0}
    err = mean - truth
    sd = np.sqrt(np.maximum(var, 1e-12))
    z = np.abs(err) / sd
    rmse = float(np.sqrt(np.mean(err ** 2)))
    return {
        'count': int(truth.size), 'rmse_m': rmse, 'mae_m': float(np.mean(np.abs(err))),
        'rel_rmse': rmse / float(np.mean(truth)), 'bias_m': float(np.mean(err)),
        'nll': float(np.mean(0.5 * np.log(2 * math.pi * sd ** 2) + 0.5 * z ** 2)),
        'mean_sigma_m': float(np.mean(sd)),
        'coverage_1sigma': float(np.mean(z <= 1)), 'coverage_2sigma': float(np.mean(z <= 2)),
        'coverage_3sigma': float(np.mean(z <= 3)),
    }


def binned(truth: Array, mean: Array, var: Array,
           bins: tuple[tuple[float, float], ...] = BINS_M) -> dict[str, Any]:
    """Overall metrics plus one entry per distance bin (the last bin closed above)."""
    out: dict[str, Any] = {'overall': gaussian_metrics(truth, mean, var)}
    for lo, hi in bins:
        sel = (truth >= lo) & (truth < hi if hi < bins[-1][1] else truth <= hi)
        out[f'{lo:g}-{hi:g}m'] = gaussian_metrics(truth[sel], mean[sel], var[sel])
    return out


def read_as(mean: Array, var: Array, range_m: float, no_lead_m: float) -> dict[str, float]:
    """The share of estimates read as each :class:`LeadStatus`."""
    status = [lead_status(a, b, range_m, no_lead_m) for a, b in zip(mean, var, strict=True)]
    return {s.value: float(np.mean([x is s for x in status])) if status else math.nan
            for s in LeadStatus}


def censored_rows(truth: Array, mean: Array, var: Array, kind: npt.NDArray[np.int64],
                  range_m: float, no_lead_m: float, last_bin_sigma_m: float
                  ) -> dict[str, Any]:
    """The beyond-range and no-lead rows (module docstring); R = ``range_m`` is the
    model's range, ``no_lead_m`` its no-lead distance."""
    out: dict[str, Any] = {}
    for name, code in (('beyond_range', LABEL_BEYOND_RANGE), ('no_lead', LABEL_NO_LEAD)):
        sel = kind == code
        n = int(sel.sum())
        if not n:
            out[name] = {'count': 0}
            continue
        m, v = mean[sel], var[sel]
        p_beyond = np.array([prob_beyond(a, b, range_m) for a, b in zip(m, v, strict=True)])
        sd = np.sqrt(np.maximum(v, 1e-12))
        row: dict[str, Any] = {
            'count': n, 'share_p_beyond_ge_0.9': float(np.mean(p_beyond >= CONFIDENT_BEYOND)),
            'mean_p_beyond': float(np.mean(p_beyond)), 'mean_m': float(np.mean(m)),
            'mean_sigma_m': float(np.mean(sd)),
            'sigma_ratio_to_last_bin': float(np.mean(sd)) / last_bin_sigma_m
            if last_bin_sigma_m > 0 else math.nan,
            'read_as': read_as(m, v, range_m, no_lead_m),
        }
        if code == LABEL_BEYOND_RANGE:
            z = np.abs(m - truth[sel]) / sd
            row.update({f'coverage_{k}sigma': float(np.mean(z <= k)) for k in (1, 2, 3)})
            row['true_range_m'] = [float(truth[sel].min()), float(truth[sel].max())]
        out[name] = row
    return out


def predict_dataset(estimator: HeadwayEstimator, ds: Dataset, *, batch: int = 64
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Member means and variances (n, N) over a whole dataset."""
    means, variances = [], []
    for s in range(0, len(ds), batch):
        m, v = estimator.predict_batch(np.asarray(ds.left[s:s + batch]),
                                       np.asarray(ds.right[s:s + batch]))
        means.append(m.numpy())
        variances.append(v.numpy())
    return (np.concatenate(means, 1).astype(np.float64),
            np.concatenate(variances, 1).astype(np.float64))


def evaluate(estimator: HeadwayEstimator,
             ds: Dataset) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Metrics of the ensemble and each member on ``ds``, and the raw predictions."""
    import torch

    from acc_perception.model import mixture

    means, variances = predict_dataset(estimator, ds)
    mix = mixture(torch.from_numpy(means), torch.from_numpy(variances))
    truth = np.asarray(ds.headway_m, np.float64)
    kind = ds.label_kind
    preds = {'truth': truth, 'mean': mix.mean_m.numpy(), 'var': mix.var_m2.numpy(),
             'aleatoric': mix.aleatoric_m2.numpy(), 'epistemic': mix.epistemic_m2.numpy(),
             'member_means': means, 'member_vars': variances, 'kind': kind}
    settings = ds.manifest.get('settings', {})
    bins = distance_bins(float(settings.get('min_distance_m', 1.0)), ds.range_m)
    inr = kind == LABEL_IN_RANGE
    ensemble = binned(truth[inr], preds['mean'][inr], preds['var'][inr], bins)
    lo, hi = bins[-1]
    last = ensemble[f'{lo:g}-{hi:g}m'].get('mean_sigma_m', math.nan)
    model_range = estimator.range.range_m if estimator.range else ds.range_m
    no_lead_m = estimator.range.no_lead_m if estimator.range else 3.0 * model_range
    metrics: dict[str, Any] = {
        'dataset': str(ds.path), 'dataset_settings': settings,
        'ensemble': ensemble,
        'members': {name: binned(truth[inr], means[i][inr], variances[i][inr], bins)
                    for i, name in enumerate(estimator.names)},
        **censored_rows(truth, preds['mean'], preds['var'], kind, model_range, no_lead_m,
                        last),
        # the unsafe error of censored training: a lead in range read as far or absent
        'in_range_read_as': read_as(preds['mean'][inr], preds['var'][inr], model_range,
                                    no_lead_m),
        'model_range_m': model_range, 'model_no_lead_m': no_lead_m,
        'mean_aleatoric_m2': float(np.mean(preds['aleatoric'][inr])),
        'mean_epistemic_m2': float(np.mean(preds['epistemic'][inr])),
    }
    return metrics, preds


def write_predictions(path: Path, preds: dict[str, np.ndarray], names: tuple[str, ...]) -> None:
    """One CSV row per sample: truth (``inf`` where there is no lead), label kind
    (in_range, beyond_range, no_lead), ensemble mean/var, then each member's mean/var."""
    with path.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['d_true_m', 'label', 'mean_m', 'var_m2',
                    *[c for n in names for c in (f'{n}_mean_m', f'{n}_var_m2')]])
        mm, mv = preds['member_means'], preds['member_vars']
        for k in range(preds['truth'].size):
            w.writerow([f'{preds["truth"][k]:.6f}', LABEL_KINDS[int(preds['kind'][k])],
                        f'{preds["mean"][k]:.6f}', f'{preds["var"][k]:.6f}',
                        *[f'{x:.6f}' for i in range(len(names)) for x in (mm[i, k], mv[i, k])]])


def plot_evaluation(path: Path, traj: dict[str, np.ndarray] | None, names: tuple[str, ...],
                    preds: dict[str, np.ndarray], ood: dict[str, np.ndarray] | None,
                    bins: tuple[tuple[float, float], ...] = BINS_M) -> None:
    """Fig. 3 of the paper (members overlaid, then the ensemble, along a test trajectory)
    and, with OOD predictions, predicted sigma in and out of distribution per bin."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    rows = 3 if ood is not None else 2
    fig, ax = plt.subplots(rows, 1, figsize=(8, 3.2 * rows))
    src = traj if traj is not None else preds
    t = src.get('time', np.arange(src['truth'].size) * 0.1)
    order = np.argsort(t)
    t = t[order]
    colours = plt.cm.tab10(np.arange(len(names)))
    for i, name in enumerate(names):
        m = src['member_means'][i][order]
        sd = np.sqrt(src['member_vars'][i][order])
        ax[0].fill_between(t, m - sd, m + sd, color=colours[i], alpha=0.12, lw=0)
        ax[0].plot(t, m, color=colours[i], lw=0.9, label=name)
    ax[0].plot(t, src['truth'][order], color='tab:red', lw=1.5, label='true $d_k$')
    ax[0].set_title('(a) members, $p_i \\pm \\sigma_i$', fontsize=10)
    ax[0].legend(fontsize=6, ncol=4)
    m, sd = src['mean'][order], np.sqrt(src['var'][order])
    for k, alpha in ((3, 0.15), (2, 0.25), (1, 0.4)):
        ax[1].fill_between(t, m - k * sd, m + k * sd, color='tab:purple', alpha=alpha, lw=0,
                           label=f'{k}$\\sigma$')
    ax[1].plot(t, m, color='tab:blue', lw=1.2, label='ensemble $p_k$')
    ax[1].plot(t, src['truth'][order], color='tab:red', lw=1.5, label='true $d_k$')
    ax[1].set_title('(b) deep ensemble', fontsize=10)
    ax[1].legend(fontsize=7, ncol=5)
    for a in ax[:2]:
        a.set_xlabel('time [s]' if traj is not None else 'sample')
        a.set_ylabel('headway [m]')
    if ood is not None:
        centers, ind, out = [], [], []
        for lo, hi in bins:
            si = (preds['truth'] >= lo) & (preds['truth'] < hi)
            so = (ood['truth'] >= lo) & (ood['truth'] < hi)
            centers.append((lo + hi) / 2)
            ind.append(float(np.mean(np.sqrt(preds['var'][si]))) if si.any() else np.nan)
            out.append(float(np.mean(np.sqrt(ood['var'][so]))) if so.any() else np.nan)
        x = np.arange(len(centers))
        ax[2].bar(x - 0.2, ind, 0.4, label='in distribution (sedan, ClearNoon)')
        ax[2].bar(x + 0.2, out, 0.4, label='OOD (firetruck, HardRainSunset)')
        ax[2].set_xticks(x, [f'{lo:g}-{hi:g} m' for lo, hi in bins], fontsize=7)
        ax[2].set_ylabel('mean predicted $\\sigma$ [m]')
        ax[2].set_title('(c) predicted uncertainty in and out of distribution', fontsize=10)
        ax[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def evaluate_cli(args: Any) -> int:
    """``acc evaluate``."""
    from acc_perception.inference import HeadwayEstimator

    estimator = HeadwayEstimator(args.checkpoint)
    ds = load_dataset(args.data)
    metrics, preds = evaluate(estimator, ds)
    settings = ds.manifest.get('settings', {})
    bins = distance_bins(float(settings.get('min_distance_m', 1.0)), ds.range_m)
    metrics['checkpoint'] = str(args.checkpoint or 'shipped default')
    ood_preds = None
    if args.ood_data:
        ood_metrics, ood_preds = evaluate(estimator, load_dataset(args.ood_data))
        metrics['ood'] = ood_metrics
        metrics['ood_sigma_ratio'] = (ood_metrics['ensemble']['overall']['mean_sigma_m']
                                      / metrics['ensemble']['overall']['mean_sigma_m'])
    traj = None
    if args.trajectory_data:
        tds = load_dataset(args.trajectory_data)
        traj_metrics, traj = evaluate(estimator, tds)
        traj['time'] = np.asarray(tds.labels[:, 3], np.float64)
        metrics['trajectory'] = traj_metrics['ensemble']['overall']
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(metrics, indent=2, sort_keys=True))
    if args.predictions:
        write_predictions(args.predictions, preds, estimator.names)
    if args.plot:
        plot_evaluation(args.plot, traj, estimator.names, preds, ood_preds, bins)
    e = metrics['ensemble']
    print(f'ensemble: RMSE {e["overall"]["rmse_m"]:.3f} m, NLL {e["overall"]["nll"]:.3f}, '
          f'coverage 1/2/3 sigma {e["overall"]["coverage_1sigma"]:.3f}/'
          f'{e["overall"]["coverage_2sigma"]:.3f}/{e["overall"]["coverage_3sigma"]:.3f}')
    for lo, hi in bins:
        b = e[f'{lo:g}-{hi:g}m']
        if b.get('count'):
            print(f'  {lo:>4g}-{hi:<4g} m: RMSE {b["rmse_m"]:.3f} m ({b["rel_rmse"]:.1%}), '
                  f'sigma {b["mean_sigma_m"]:.3f} m, 1/2-sigma coverage '
                  f'{b["coverage_1sigma"]:.2f}/{b["coverage_2sigma"]:.2f}')
    for name in ('beyond_range', 'no_lead'):
        r = metrics[name]
        if r.get('count'):
            cover = f', 3-sigma coverage {r["coverage_3sigma"]:.2f}' \
                if 'coverage_3sigma' in r else ''
            print(f'  {name} ({r["count"]}): P(d > R) >= 0.9 in {r["share_p_beyond_ge_0.9"]:.1%}, '
                  f'sigma {r["mean_sigma_m"]:.2f} m ({r["sigma_ratio_to_last_bin"]:.1f}x the '
                  f'last bin){cover}, read as {r["read_as"]}')
    print(f'  in-range leads read as {metrics["in_range_read_as"]}')
    if 'ood_sigma_ratio' in metrics:
        print(f'OOD / in-distribution mean sigma: {metrics["ood_sigma_ratio"]:.2f}x; '
              f'OOD in-range leads read as {metrics["ood"]["in_range_read_as"]}')
    return 0
