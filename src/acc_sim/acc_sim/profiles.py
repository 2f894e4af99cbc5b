"""Lead-vehicle speed profiles: v_lead(t) [m/s] for t >= 0.

``constant``, ``step`` (the paper's Fig. 5 example), ``sine``, ``csv`` (a user file),
``highd`` (real highD recordings, when a user has them) and ``synthetic`` (a seeded
generator of naturalistic highway traces, used when no highD data is present and
labelled synthetic wherever it is used).
"""

from __future__ import annotations

import csv
import math
import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

from acc_sim.errors import ProfileError

SPEED_MIN_MPS, SPEED_MAX_MPS = 0.0, 34.0
HIGHD_MIN_STD_MPS = 4.0


class SpeedProfile(Protocol):
    """Anything that gives the lead's speed at a time."""

    def speed_at(self, time_s: float) -> float:
        """Return the lead speed [m/s] at ``time_s``."""


@dataclass(frozen=True)
class Constant:
    """A constant speed."""

    speed_mps: float

    def speed_at(self, time_s: float) -> float:
        """Return the lead speed [m/s]."""
        return self.speed_mps


@dataclass(frozen=True)
class Step:
    """``speed_mps`` until ``step_time_s``, then a ramp at ``accel_mps2`` to ``speed_after_mps``."""

    speed_mps: float
    speed_after_mps: float
    step_time_s: float
    accel_mps2: float = 2.0

    def speed_at(self, time_s: float) -> float:
        """Return the lead speed [m/s]."""
        if time_s <= self.step_time_s:
            return self.speed_mps
        dv = self.speed_after_mps - self.speed_mps
        ramp = abs(dv) / self.accel_mps2 if self.accel_mps2 > 0 else 0.0
        if ramp == 0.0 or time_s >= self.step_time_s + ramp:
            return self.speed_after_mps
        return self.speed_mps + dv * (time_s - self.step_time_s) / ramp


@dataclass(frozen=True)
class Sine:
    """``mean_mps + amplitude_mps * sin(2 pi t / period_s)``."""

    mean_mps: float
    amplitude_mps: float
    period_s: float

    def speed_at(self, time_s: float) -> float:
        """Return the lead speed [m/s]."""
        return max(0.0, self.mean_mps + self.amplitude_mps * math.sin(2 * math.pi * time_s
                                                                       / self.period_s))


MAX_TRACE_SPEED_MPS = 100.0
"""The fastest lead speed a trace may hold [m/s] (360 km/h; more is a unit error)."""


@dataclass(frozen=True)
class Trace:
    """A sampled speed trace, linearly interpolated and held at its last value."""

    times_s: npt.NDArray[np.float64]
    speeds_mps: npt.NDArray[np.float64]
    label: str = ''

    def __post_init__(self) -> None:
        """Validate the samples."""
        if self.times_s.size < 1 or self.times_s.shape != self.speeds_mps.shape:
            raise ProfileError('a trace needs at least one (time, speed) sample')
        if not np.all(np.isfinite(self.times_s)) or np.any(self.times_s < 0):
            raise ProfileError('trace times must be finite and >= 0')
        if np.any(np.diff(self.times_s) <= 0):
            raise ProfileError('trace times must be strictly increasing')
        if (not np.all(np.isfinite(self.speeds_mps)) or np.any(self.speeds_mps < 0)
                or np.any(self.speeds_mps > MAX_TRACE_SPEED_MPS)):
            raise ProfileError(f'trace speeds must be finite and within [0, '
                               f'{MAX_TRACE_SPEED_MPS:g}] m/s')

    @property
    def duration_s(self) -> float:
        """Length of the trace [s]."""
        return float(self.times_s[-1] - self.times_s[0])

    def speed_at(self, time_s: float) -> float:
        """Return the lead speed [m/s]."""
        return float(np.interp(time_s + self.times_s[0], self.times_s, self.speeds_mps))

    @property
    def mean_mps(self) -> float:
        """Mean speed of the trace (the paper's set speed for highD cases)."""
        return float(np.mean(self.speeds_mps))


def load_csv(path: Path | str) -> Trace:
    """Read a ``time_s,speed_mps`` CSV file.

    Raises:
        ProfileError: if the file is missing, lacks the columns or has bad values.
    """
    path = Path(path)
    try:
        with path.open(newline='') as f:
            reader = csv.DictReader(f)
            if reader.fieldnames is None or not {'time_s', 'speed_mps'} <= set(reader.fieldnames):
                raise ProfileError(f'{path}: needs columns time_s,speed_mps')
            rows = [(float(r['time_s']), float(r['speed_mps'])) for r in reader]
    except OSError as exc:
        raise ProfileError(f'cannot read {path}: {exc}') from exc
    except ValueError as exc:
        raise ProfileError(f'{path}: non-numeric value ({exc})') from exc
    arr = np.array(rows, float).reshape(-1, 2)
    return Trace(arr[:, 0], arr[:, 1], label=f'csv:{path.name}')


def load_highd(directory: Path | str, recording: int | None = None, *,
               min_std_mps: float = HIGHD_MIN_STD_MPS) -> list[Trace]:
    """Read highD recordings and return the lead-speed traces worth testing on.

    Reads ``NN_tracks.csv``, ``NN_tracksMeta.csv`` and ``NN_recordingMeta.csv`` for each
    recording NN in ``directory`` (or only ``recording``), takes every vehicle's
    longitudinal speed |xVelocity| at the recording's ``frameRate`` and keeps, as the
    paper does, the traces whose standard deviation exceeds ``min_std_mps``.

    Raises:
        ProfileError: if no recording is found or a file lacks a needed column.
    """
    directory = Path(directory)
    ids = [recording] if recording is not None else sorted(
        int(p.name.split('_')[0]) for p in directory.glob('*_tracks.csv'))
    if not ids:
        raise ProfileError(f'no highD recordings (NN_tracks.csv) in {directory}')
    traces: list[Trace] = []
    for rec in ids:
        stem = f'{rec:02d}'
        meta = _read_csv(directory / f'{stem}_recordingMeta.csv', ('frameRate',))
        rate = float(meta[0]['frameRate'])
        tracks = _read_csv(directory / f'{stem}_tracks.csv', ('frame', 'id', 'xVelocity'))
        by_id: dict[int, list[tuple[int, float]]] = {}
        for row in tracks:
            by_id.setdefault(int(row['id']), []).append((int(row['frame']),
                                                         abs(float(row['xVelocity']))))
        for vid, samples in sorted(by_id.items()):
            samples.sort()
            frames = np.array([s[0] for s in samples], float)
            speeds = np.array([s[1] for s in samples], float)
            if speeds.size < 2 or float(np.std(speeds)) <= min_std_mps:
                continue
            traces.append(Trace((frames - frames[0]) / rate, speeds,
                                label=f'highD:{stem}:{vid}'))
    return traces


def _read_csv(path: Path, needed: tuple[str, ...]) -> list[dict[str, str]]:
    try:
        with path.open(newline='') as f:
            reader = csv.DictReader(f)
            missing = set(needed) - set(reader.fieldnames or ())
            if missing:
                raise ProfileError(f'{path}: missing columns {sorted(missing)}')
            return list(reader)
    except OSError as exc:
        raise ProfileError(f'cannot read {path}: {exc}') from exc


SYNTHETIC_MANOEUVRES: dict[str, float] = {
    'cruise': 0.30, 'change': 0.45, 'slowdown': 0.17, 'firm_brake': 0.06, 'hard_brake': 0.02,
}
"""Probabilities of the synthetic generator's manoeuvres (see :func:`synthetic_trace`)."""
SYNTHETIC_SMOOTHING_S = 1.0
"""Width of the moving average that turns the generator's acceleration steps into ramps
[s]: a change of acceleration a is spread over this time, so the jerk stays near a / 1 s."""


def synthetic_trace(seed: int, *, duration_s: float = 120.0, rate_hz: float = 25.0,
                    mean_speed_mps: float | None = None) -> Trace:
    """Generate a naturalistic highway lead-speed trace (SYNTHETIC, not highD data).

    Calibrated to resemble naturalistic highway traffic as the paper describes highD
    (its Fig. 6a): accelerations concentrated within +-2 m/s^2, hard braking rare. The
    trace strings together manoeuvres drawn with the probabilities of
    :data:`SYNTHETIC_MANOEUVRES`:

    * ``cruise``: hold the speed with small Ornstein-Uhlenbeck-like noise, 3-10 s;
    * ``change``: a speed change of up to +-8 m/s at 0.3-1.5 m/s^2;
    * ``slowdown``: congestion: down to 3-12 m/s at 0.8-2 m/s^2, hold, back up at
      0.5-1.5 m/s^2;
    * ``firm_brake``: 4-10 m/s off at 2-3 m/s^2, then back at 0.8-1.5 m/s^2;
    * ``hard_brake``: 6-12 m/s off at 3-5 m/s^2, then back.

    The piecewise-constant accelerations are smoothed over
    :data:`SYNTHETIC_SMOOTHING_S` (real drivers ramp their acceleration); speeds stay in
    [0, 34] m/s. Same seed, same trace.
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz
    n = int(round(duration_s * rate_hz)) + 1
    v = float(mean_speed_mps if mean_speed_mps is not None else rng.uniform(12, 28))
    cruise = v
    kinds = list(SYNTHETIC_MANOEUVRES)
    probs = np.array([SYNTHETIC_MANOEUVRES[k] for k in kinds])
    pad = int(round(SYNTHETIC_SMOOTHING_S * rate_hz))
    speeds = np.empty(n + pad)
    i = 0
    while i < n + pad:
        kind = kinds[int(rng.choice(len(kinds), p=probs / probs.sum()))]
        targets: list[tuple[float, float, float]] = []   # (target speed, accel, hold s)
        if kind == 'cruise':
            targets = [(v, 1.0, rng.uniform(3, 10))]
        elif kind == 'change':
            tgt = float(np.clip(cruise + rng.uniform(-8, 8), 5, SPEED_MAX_MPS))
            targets = [(tgt, rng.uniform(0.3, 1.5), rng.uniform(1, 5))]
        elif kind == 'slowdown':
            low = min(v, rng.uniform(3, 12))
            targets = [(low, rng.uniform(0.8, 2.0), rng.uniform(1, 6)),
                       (cruise, rng.uniform(0.5, 1.5), 1.0)]
        else:
            hard = kind == 'hard_brake'
            drop = rng.uniform(6, 12) if hard else rng.uniform(4, 10)
            decel = rng.uniform(3.0, 5.0) if hard else rng.uniform(2.0, 3.0)
            targets = [(max(0.0, v - drop), decel, rng.uniform(1, 3)),
                       (cruise, rng.uniform(0.8, 1.5), 1.0)]
        for tgt, acc, hold in targets:
            while i < n + pad and abs(v - tgt) > 1e-9:
                step = min(acc * dt, abs(tgt - v))
                v += step if tgt > v else -step
                speeds[i] = v
                i += 1
            for _ in range(int(hold * rate_hz)):
                if i >= n + pad:
                    break
                v = float(np.clip(v + rng.normal(0, 0.02), SPEED_MIN_MPS, SPEED_MAX_MPS))
                speeds[i] = v
                i += 1
    # moving average of the speeds = the accelerations averaged over the window: ramps
    kernel = np.ones(pad + 1) / (pad + 1)
    speeds = np.convolve(speeds, kernel, mode='valid')[:n]
    speeds = np.clip(speeds, SPEED_MIN_MPS, SPEED_MAX_MPS)
    return Trace(np.arange(n, dtype=np.float64) * np.float64(dt), speeds, label=f'synthetic:{seed}')


class TraceStatistics(NamedTuple):
    """Statistics of a set of lead-speed traces (what the evaluation's lead source is)."""

    traces: int
    duration_s: float
    speed_mean_mps: float
    speed_std_mean_mps: float       # the mean over traces of each trace's speed std
    accel_within_2_share: float     # share of samples with |a| <= 2 m/s^2
    accel_within_1_share: float
    braking_below_3_share: float    # share of samples with a < -3 m/s^2
    accel_p01_mps2: float
    accel_p99_mps2: float
    accel_min_mps2: float
    accel_max_mps2: float


def trace_accels(trace: Trace) -> npt.NDArray[np.float64]:
    """Accelerations of a trace [m/s^2], the speed's central difference at its samples
    (its resolution: a 1 Hz trace such as WLTC gives 1 s differences)."""
    if trace.times_s.size < 2:
        return np.zeros(0)
    return np.gradient(trace.speeds_mps, trace.times_s)


def trace_statistics(traces: list[Trace]) -> TraceStatistics:
    """Pooled statistics of ``traces``.

    Raises:
        ProfileError: for an empty list.
    """
    if not traces:
        raise ProfileError('no traces to describe')
    acc = np.concatenate([trace_accels(t) for t in traces])
    speeds = np.concatenate([t.speeds_mps for t in traces])
    return TraceStatistics(
        len(traces), float(sum(t.duration_s for t in traces)), float(speeds.mean()),
        float(np.mean([np.std(t.speeds_mps) for t in traces])),
        float(np.mean(np.abs(acc) <= 2.0)), float(np.mean(np.abs(acc) <= 1.0)),
        float(np.mean(acc < -3.0)), float(np.percentile(acc, 1)),
        float(np.percentile(acc, 99)), float(acc.min()), float(acc.max()))


SYNTHETIC_MAX_DRAWS_PER_TRACE = 200
"""How many draws :func:`synthetic_batch` tries per trace asked for before it gives up."""


def synthetic_batch(count: int, seed: int, *, duration_s: float = 120.0,
                    min_std_mps: float = HIGHD_MIN_STD_MPS) -> list[Trace]:
    """Draw ``count`` synthetic traces with std > ``min_std_mps``, as the paper selects
    highD traces.

    Raises:
        ProfileError: when fewer than ``count`` of ``SYNTHETIC_MAX_DRAWS_PER_TRACE *
            count`` draws qualify (a short duration rarely varies by that much).
    """
    out: list[Trace] = []
    k = 0
    while len(out) < count:
        if k >= SYNTHETIC_MAX_DRAWS_PER_TRACE * count:
            raise ProfileError(f'only {len(out)} of {k} synthetic traces of {duration_s:g} s '
                               f'have a speed std above {min_std_mps} m/s; asked for {count} '
                               '(a lower minimum std or longer traces)')
        trace = synthetic_trace(seed * 100_003 + k, duration_s=duration_s)
        k += 1
        if float(np.std(trace.speeds_mps)) > min_std_mps:
            out.append(trace)
    return out


def wltc_class3() -> Trace:
    """The WLTC class 3b cycle (1800 s at 1 Hz, up to 131 km/h), a driving cycle built
    from real-world driving data (UN GTR 15), as the ``wltp`` package ships it.

    Raises:
        ProfileError: when the ``wltp`` package is not installed.
    """
    try:
        from wltp.cycles.class3 import class_data_b
    except ImportError as exc:
        raise ProfileError('the WLTC cycle needs the wltp package (make setup installs it; '
                           'pip install --no-deps wltp==0.1.2a0)') from exc
    kmh = np.asarray(class_data_b()['cycle'], dtype=float)
    return Trace(np.arange(kmh.size, dtype=float), kmh / 3.6, 'WLTC class 3b')


def wltc_window(start_s: float, duration_s: float) -> Trace:
    """The WLTC class 3b cycle from ``start_s`` for ``duration_s``, times from 0.

    Raises:
        ProfileError: for a window outside the cycle.
    """
    cycle = wltc_class3()
    if not (0 <= start_s and duration_s > 0 and start_s + duration_s <= cycle.duration_s):
        raise ProfileError(f'WLTC window {start_s}+{duration_s} s outside the '
                           f'{cycle.duration_s:.0f} s cycle')
    t = np.arange(0.0, duration_s + 1e-9, 1.0)
    speeds = np.array([cycle.speed_at(start_s + x) for x in t])
    return Trace(t, speeds, f'WLTC class 3b, {start_s:.0f}-{start_s + duration_s:.0f} s')


def wltc_batch(count: int, seed: int, *, duration_s: float = 30.0,
               min_std_mps: float = HIGHD_MIN_STD_MPS) -> list[Trace]:
    """``count`` windows of the WLTC class 3b cycle with speed std > ``min_std_mps`` (the
    paper's highD selection rule), drawn without replacement from the whole-second
    starts that qualify, in a seeded order.

    Raises:
        ProfileError: if fewer windows qualify than asked for.
    """
    cycle = wltc_class3()
    starts = [float(k) for k in range(int(cycle.duration_s - duration_s) + 1)
              if float(np.std(cycle.speeds_mps[k:k + int(duration_s) + 1])) > min_std_mps]
    if len(starts) < count:
        raise ProfileError(f'only {len(starts)} WLTC windows of {duration_s:g} s have a '
                           f'speed std above {min_std_mps} m/s; asked for {count}')
    rng = np.random.default_rng(seed)
    chosen = sorted(rng.choice(len(starts), size=count, replace=False).tolist())
    return [wltc_window(starts[i], duration_s) for i in chosen]


PROFILE_KINDS = ('constant', 'step', 'sine', 'csv', 'highd', 'synthetic', 'wltc')


def build_profile(spec: dict[str, Any], *, base_dir: Path | None = None) -> SpeedProfile:
    """Build a profile from a scenario's ``lead`` mapping.

    Raises:
        ProfileError: on an unknown kind, a missing or unknown key or a bad value.
    """
    spec = dict(spec)
    kind = spec.pop('profile', None)
    if kind not in PROFILE_KINDS:
        raise ProfileError(f'lead.profile must be one of {PROFILE_KINDS}, got {kind!r}')

    def take(key: str, default: Any = ...) -> Any:
        if key not in spec:
            if default is ...:
                raise ProfileError(f'lead.{key} is required for profile {kind!r}')
            return default
        return spec.pop(key)

    def num(key: str, default: Any = ...) -> float:
        val = take(key, default)
        if isinstance(val, bool) or not isinstance(val, numbers.Real):
            raise ProfileError(f'lead.{key} must be a number, got {val!r}')
        return float(val)

    def integer(key: str, default: int) -> int:
        val = take(key, default)
        if isinstance(val, bool) or not isinstance(val, numbers.Integral):
            raise ProfileError(f'lead.{key} must be an integer, got {val!r}')
        return int(val)

    def path(key: str) -> Path:
        p = Path(str(take(key)))
        return p if p.is_absolute() or base_dir is None else base_dir / p

    profile: SpeedProfile
    if kind == 'constant':
        profile = Constant(num('speed_mps'))
    elif kind == 'step':
        profile = Step(num('speed_mps'), num('speed_after_mps'), num('step_time_s'),
                       num('accel_mps2', 2.0))
    elif kind == 'sine':
        profile = Sine(num('mean_mps'), num('amplitude_mps'), num('period_s'))
    elif kind == 'csv':
        profile = load_csv(path('csv'))
    elif kind == 'highd':
        traces = load_highd(path('directory'), take('recording', None))
        index = integer('index', 0)
        if not 0 <= index < len(traces):
            raise ProfileError(f'lead.index {index} outside the {len(traces)} selected traces')
        profile = traces[index]
    elif kind == 'wltc':
        profile = wltc_window(num('start_s', 0.0), num('duration_s', 1800.0))
    else:
        profile = synthetic_trace(integer('seed', 0), duration_s=num('duration_s', 120.0))
    if spec:
        raise ProfileError(f'unknown key(s) lead.{", lead.".join(sorted(spec))} '
                           f'for profile {kind!r}')
    return profile
