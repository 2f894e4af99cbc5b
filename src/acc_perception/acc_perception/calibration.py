"""Post-hoc variance calibration of the ensemble, as a function of the predicted distance.

The members' variances are not equally wrong at every distance: measured on the
shipped default model before this calibration existed, the 1 sigma coverage was 0.94
at 1-5 m (too wide) and 0.59 at 15-25 m (too narrow), so one global scale cannot fix
both. The calibration therefore scales both parts of the mixture variance of Eq. (8)
by factors that depend on the ensemble's predicted distance p (the mixture mean, which
the calibration does not change): every member's sigma_i^2 by s(p) (the aleatoric
part) and every member's deviation p_i - p from the mixture mean by sqrt(e(p)) (the
epistemic part, the members' disagreement, which then becomes e(p) var_i p_i). Scaling
the aleatoric part alone, as the global fit of earlier versions did, cannot narrow a
bin whose members disagree more than they err (measured on the long-range model at
1-30 m: 1 sigma coverage 0.81-0.86 with s at 0.03).

s(p) is fitted on a calibration set of its own (neither training nor test data):

1. the samples are binned by predicted distance (:func:`calibration_edges`: the
   evaluation bins inside the range R, then R-1.5R, 1.5R-2R, 2R-3R and beyond), using
   every sample with a known true distance (far leads included: the simulator knows
   their distance even though training only saw "d > R"; empty frames have none);
2. in each bin holding at least ``min_count`` samples, the pair (s, e) that maximises
   the Gaussian likelihood of N(p, s mean_i sigma_i^2 + e var_i p_i) on a log grid;
3. log s and log e are smoothed across neighbouring bins (weights 0.2, 0.6, 0.2), but
   not across R: inside the range and beyond it are two regimes (a distance, and "d >
   R"), and smoothing across the edge widened the last in-range bin (measured on the
   default model: 1 sigma coverage 0.81 at 20-25 m); then interpolated linearly in p
   between the bins' median predictions, held flat beyond the first and the last, and
   on each side of R up to R (a step there).

The result is stored in the checkpoint manifest's ``calibration`` entry and applied by
:class:`~acc_perception.inference.HeadwayEstimator` (:meth:`VarianceCalibration.apply`).
A manifest holding only the former ``variance_scale`` still loads, as a constant s with
e = 1, and one without ``epistemic_scales`` has e = 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from acc_perception.errors import CheckpointError

Array = npt.NDArray[np.float64]
SCALE_GRID = np.exp(np.linspace(math.log(0.02), math.log(50.0), 1201))
"""Candidate scales of the one-scale likelihood fit (log-spaced)."""
PAIR_GRID = np.exp(np.linspace(math.log(0.01), math.log(100.0), 161))
"""Candidate values of s and of e in the per-bin fit (log-spaced, 2.5 % apart)."""
SMOOTHING = (0.2, 0.6, 0.2)
"""Weights of (previous, own, next) bin in the smoothing of log s."""


def distance_bins(min_m: float, range_m: float) -> tuple[tuple[float, float], ...]:
    """Evaluation bins inside a camera's range: 5 m wide up to 50 m ranges, else 10 m;
    the first starts at ``min_m`` (the default rig: 1-5, 5-10, ..., 20-25 m)."""
    step = 5.0 if range_m <= 50.0 else 10.0
    edges = [float(min_m), *np.arange(step, range_m, step).tolist(), float(range_m)]
    return tuple((lo, hi) for lo, hi in zip(edges[:-1], edges[1:], strict=True) if hi > lo)


def calibration_edges(min_m: float, range_m: float) -> tuple[float, ...]:
    """Bin edges in predicted distance [m]: the range's evaluation bins (the first one
    open below), then R, 1.5 R, 2 R, 3 R and an open last bin."""
    inner = [hi for _lo, hi in distance_bins(min_m, range_m)]
    return (-math.inf, *inner[:-1], float(range_m), 1.5 * range_m, 2.0 * range_m,
            3.0 * range_m, math.inf)


def fit_variance_scale(truth: Array, means: Array, variances: Array) -> float:
    """The s maximising the likelihood of N(p, s * aleatoric + epistemic): means and
    variances are the members' (n, N), truth the N true distances."""
    p = means.mean(0)
    alea = variances.mean(0)
    epi = ((means - p) ** 2).mean(0)
    err2 = (truth - p) ** 2
    total = SCALE_GRID[:, None] * alea[None, :] + epi[None, :]
    nll = np.mean(np.log(total) + err2[None, :] / total, axis=1)
    return float(SCALE_GRID[int(np.argmin(nll))])


def fit_scale_pair(truth: Array, means: Array, variances: Array) -> tuple[float, float]:
    """The (s, e) maximising the likelihood of N(p, s * aleatoric + e * epistemic) on
    :data:`PAIR_GRID` (means and variances (n, N), truth (N,))."""
    p = means.mean(0)
    alea = variances.mean(0)
    epi = ((means - p) ** 2).mean(0)
    err2 = (truth - p) ** 2
    best, arg = math.inf, (1.0, 1.0)
    for e in PAIR_GRID:
        total = PAIR_GRID[:, None] * alea[None, :] + e * epi[None, :] + 1e-12
        nll = np.mean(np.log(total) + err2[None, :] / total, axis=1)
        i = int(np.argmin(nll))
        if nll[i] < best:
            best, arg = float(nll[i]), (float(PAIR_GRID[i]), float(e))
    return arg


@dataclass(frozen=True)
class VarianceCalibration:
    """s(p) and e(p): the aleatoric and epistemic scales as functions of the predicted
    distance p [m] (module docstring)."""

    nodes_m: tuple[float, ...]
    scales: tuple[float, ...]
    epistemic_scales: tuple[float, ...] | None = None    # None: e = 1

    def __post_init__(self) -> None:
        """Validate: as many nodes as scales, nodes increasing, scales finite and > 0.

        Raises:
            CheckpointError: otherwise (it comes from a manifest).
        """
        nodes, scales = np.asarray(self.nodes_m, float), np.asarray(self.scales, float)
        epi = scales if self.epistemic_scales is None else np.asarray(self.epistemic_scales,
                                                                      float)
        if (nodes.size == 0 or nodes.shape != scales.shape or epi.shape != scales.shape
                or not np.all(np.isfinite(nodes)) or not np.all(np.diff(nodes) > 0)
                or not np.all(np.isfinite(scales)) or not np.all(scales > 0)
                or not np.all(np.isfinite(epi)) or not np.all(epi > 0)):
            raise CheckpointError(f'calibration: need increasing finite nodes and finite '
                                  f'positive scales of equal length, got {self.nodes_m}, '
                                  f'{self.scales} and {self.epistemic_scales}')

    def scale(self, mean_m: npt.ArrayLike) -> Array:
        """s at predicted distances ``mean_m`` (log-linear between nodes, flat outside)."""
        log_s = np.interp(np.asarray(mean_m, float), self.nodes_m, np.log(self.scales))
        return np.asarray(np.exp(log_s), np.float64)

    def epistemic_scale(self, mean_m: npt.ArrayLike) -> Array:
        """e at predicted distances ``mean_m`` (as :meth:`scale`; 1 when not fitted)."""
        if self.epistemic_scales is None:
            return np.ones_like(np.asarray(mean_m, float))
        log_e = np.interp(np.asarray(mean_m, float), self.nodes_m,
                          np.log(self.epistemic_scales))
        return np.asarray(np.exp(log_e), np.float64)

    def apply(self, means: Array, variances: Array) -> tuple[Array, Array]:
        """Calibrated member means and variances (n, B): variances times s(p), each
        member's deviation from the mixture mean p times sqrt(e(p)); p is unchanged."""
        p = means.mean(0)
        return (p + np.sqrt(self.epistemic_scale(p)) * (means - p),
                variances * self.scale(p))

    @classmethod
    def constant(cls, scale: float) -> VarianceCalibration:
        """One scale at every distance."""
        return cls((0.0,), (float(scale),))

    @classmethod
    def from_manifest(cls, entry: dict[str, Any] | None) -> VarianceCalibration:
        """The manifest's ``calibration`` entry (none: scale 1; only ``variance_scale``:
        that constant).

        Raises:
            CheckpointError: for a malformed entry.
        """
        if not entry:
            return cls.constant(1.0)
        if not isinstance(entry, dict):
            raise CheckpointError(f'calibration entry must be a mapping, got {entry!r}')
        try:
            if 'nodes_m' in entry:
                epi = entry.get('epistemic_scales')
                return cls(tuple(float(v) for v in entry['nodes_m']),
                           tuple(float(v) for v in entry['scales']),
                           None if epi is None else tuple(float(v) for v in epi))
            return cls.constant(float(entry['variance_scale']))
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f'calibration entry is malformed ({exc})') from exc

    def to_manifest(self) -> dict[str, Any]:
        """The fields the manifest stores."""
        out: dict[str, Any] = {'nodes_m': list(self.nodes_m), 'scales': list(self.scales)}
        if self.epistemic_scales is not None:
            out['epistemic_scales'] = list(self.epistemic_scales)
        return out


def fit_per_distance(truth: Array, means: Array, variances: Array,
                     edges: tuple[float, ...], *, min_count: int = 40,
                     range_m: float = math.inf
                     ) -> tuple[VarianceCalibration, list[dict[str, float]]]:
    """Fit s(p) and e(p) (module docstring) and return them with one record per fitted
    bin (edges, count, median p, raw and smoothed scales).

    ``truth`` may hold +inf (no lead): such samples carry no distance and are left out.
    Bins below and above ``range_m`` are smoothed separately.

    Raises:
        ValueError: when no bin holds ``min_count`` samples with a known distance.
    """
    known = np.isfinite(truth)
    truth, means, variances = truth[known], means[:, known], variances[:, known]
    p = means.mean(0)
    rows: list[dict[str, float]] = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (p >= lo) & (p < hi)
        if int(sel.sum()) < min_count:
            continue
        s_raw, e_raw = fit_scale_pair(truth[sel], means[:, sel], variances[:, sel])
        rows.append({'lo_m': lo, 'hi_m': hi, 'count': int(sel.sum()),
                     'node_m': float(np.median(p[sel])), 'raw_scale': s_raw,
                     'raw_epistemic_scale': e_raw})
    if not rows:
        raise ValueError(f'no distance bin holds {min_count} calibration samples')
    inside = [r for r in rows if r['hi_m'] <= range_m]
    beyond = [r for r in rows if r['hi_m'] > range_m]
    for group in (inside, beyond):
        for key in ('scale', 'epistemic_scale'):
            smooth = _smooth_log([r[f'raw_{key}'] for r in group]) if group else []
            for r, v in zip(group, smooth, strict=True):
                r[key] = v
    nodes = [r['node_m'] for r in rows]
    scales = [r['scale'] for r in rows]
    epis = [r['epistemic_scale'] for r in rows]
    if inside and beyond and inside[-1]['node_m'] < range_m < beyond[0]['node_m']:
        # no interpolation across R either: each regime's scales hold up to the edge
        k = len(inside)
        nodes[k:k] = [range_m, range_m * (1 + 1e-6)]
        scales[k:k] = [inside[-1]['scale'], beyond[0]['scale']]
        epis[k:k] = [inside[-1]['epistemic_scale'], beyond[0]['epistemic_scale']]
    return VarianceCalibration(tuple(nodes), tuple(scales), tuple(epis)), rows


def _smooth_log(values: list[float]) -> list[float]:
    """Values smoothed in log space with the :data:`SMOOTHING` weights (renormalised at
    the ends)."""
    logs = np.log(values)
    w_prev, w_own, w_next = SMOOTHING
    out = []
    for i in range(len(logs)):
        num, den = w_own * logs[i], w_own
        if i > 0:
            num, den = num + w_prev * logs[i - 1], den + w_prev
        if i + 1 < len(logs):
            num, den = num + w_next * logs[i + 1], den + w_next
        out.append(float(math.exp(num / den)))
    return out
