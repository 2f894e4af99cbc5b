"""Generate (d_k, I_left, I_right) training triplets with the stereo renderer.

In ``trajectory`` mode the samples form a 10 Hz drive along a smooth headway sweep
(the paper's 20 s test trajectory of Fig. 3). Otherwise sample i is drawn from
``numpy.random.default_rng([seed, i])``, so the dataset is the same whatever the number
of workers and however often generation was interrupted and resumed. Headways are
uniform in [min_distance, max_distance]; ego speed, the lead's
lateral offset within the lane, the odometer (lane-dash phase) and the rig's pitch
jitter vary per sample.

Beyond the camera's trained range R = ``max_distance_m`` the generator can add frames
the camera really meets: ``beyond_range_fraction`` of the samples hold a lead at a
headway uniform in (R, ``beyond_max_distance_m``] (3 R unless set), labelled
"d > R", and ``no_lead_fraction`` show the empty road. Which kind a sample is comes from
its own generator, ``default_rng([seed, index, 7])``, so a dataset without such frames
draws exactly the samples it drew before they existed.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acc_msgs_py.dataset import LABEL_BEYOND_RANGE, LABEL_IN_RANGE, LABEL_NO_LEAD, DatasetWriter
from acc_msgs_py.version import code_version
from acc_sim.camera import StereoRig
from acc_sim.errors import SimError
from acc_sim.render import SceneState, StereoRenderer, VehicleModel, WeatherName

BLOCK = 256


@dataclass(frozen=True)
class DatasetSpec:
    """Every setting of a generated dataset (stored in its manifest)."""

    count: int
    seed: int
    vehicle: str = VehicleModel.SEDAN.value
    weather: str = WeatherName.CLEAR_NOON.value
    min_distance_m: float = 1.0
    max_distance_m: float = 25.0
    lateral_sigma_m: float = 0.25
    lateral_max_m: float = 0.6
    pitch_jitter_sigma_deg: float = 0.3
    ego_speed_max_mps: float = 34.0
    trajectory: bool = False     # a 10 Hz drive-by instead of independent samples
    no_lead_fraction: float = 0.0
    beyond_range_fraction: float = 0.0
    beyond_max_distance_m: float = 0.0   # 0: 3 x max_distance_m

    def __post_init__(self) -> None:
        """Validate the settings."""
        if self.count < 1:
            raise SimError(f'count must be >= 1, got {self.count}')
        if not 0 < self.min_distance_m < self.max_distance_m:
            raise SimError('need 0 < min_distance_m < max_distance_m')
        fractions = (self.no_lead_fraction, self.beyond_range_fraction)
        if not (all(0.0 <= f <= 1.0 for f in fractions) and sum(fractions) <= 1.0):
            raise SimError('no_lead_fraction and beyond_range_fraction must lie in [0, 1] '
                           f'and sum to at most 1, got {fractions}')
        if self.trajectory and sum(fractions) > 0:
            raise SimError('a trajectory dataset has no beyond-range or no-lead frames')
        if self.beyond_max_distance_m and self.beyond_max_distance_m <= self.max_distance_m:
            raise SimError('beyond_max_distance_m must exceed max_distance_m')
        VehicleModel(self.vehicle)
        WeatherName(self.weather)


    @property
    def beyond_limit_m(self) -> float:
        """The farthest beyond-range lead [m]."""
        return self.beyond_max_distance_m or 3.0 * self.max_distance_m


def sample_kind(spec: DatasetSpec, index: int) -> int:
    """The label kind of sample ``index`` (from its own generator)."""
    if not (spec.no_lead_fraction or spec.beyond_range_fraction):
        return LABEL_IN_RANGE
    u = np.random.default_rng([spec.seed, index, 7]).uniform()
    if u < spec.no_lead_fraction:
        return LABEL_NO_LEAD
    if u < spec.no_lead_fraction + spec.beyond_range_fraction:
        return LABEL_BEYOND_RANGE
    return LABEL_IN_RANGE


def sample_scene(spec: DatasetSpec, index: int
                 ) -> tuple[SceneState, float, np.random.Generator, int]:
    """Draw sample ``index``: its scene, ego speed, the generator for its noise and its
    label kind."""
    rng = np.random.default_rng([spec.seed, index])
    if spec.trajectory:
        # a smooth approach and retreat sweeping the whole range once per 20 s, at 10 Hz
        t = index * 0.1
        lo, hi = spec.min_distance_m, spec.max_distance_m
        d = lo + (hi - lo) * 0.5 * (1 - np.cos(2 * np.pi * t / 20.0))
        state = SceneState(headway_m=float(max(d, lo)), lateral_offset_m=0.1 * np.sin(t / 3),
                           ego_position_m=15.0 * t, pitch_jitter_deg=0.0)
        return state, 15.0, rng, LABEL_IN_RANGE
    kind = sample_kind(spec, index)
    d = rng.uniform(spec.min_distance_m, spec.max_distance_m)
    if kind == LABEL_BEYOND_RANGE:
        # the same draw, mapped onto (R, beyond_limit]: the other draws stay as they were
        u = (d - spec.min_distance_m) / (spec.max_distance_m - spec.min_distance_m)
        d = spec.max_distance_m + (1.0 - u) * (spec.beyond_limit_m - spec.max_distance_m)
    lateral = float(np.clip(rng.normal(0, spec.lateral_sigma_m), -spec.lateral_max_m,
                            spec.lateral_max_m))
    state = SceneState(headway_m=float(d), lateral_offset_m=lateral,
                       ego_position_m=float(rng.uniform(0, 12.0)),
                       pitch_jitter_deg=float(rng.normal(0, spec.pitch_jitter_sigma_deg)),
                       lead_present=kind != LABEL_NO_LEAD)
    return state, float(rng.uniform(0, spec.ego_speed_max_mps)), rng, kind


_WORKER: dict[str, Any] = {}


def _init_worker(spec: DatasetSpec, rig: StereoRig) -> None:
    _WORKER['spec'] = spec
    _WORKER['renderer'] = StereoRenderer(rig, vehicle=VehicleModel(spec.vehicle),
                                         weather=WeatherName(spec.weather))


def _render_block(start: int) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    spec: DatasetSpec = _WORKER['spec']
    renderer: StereoRenderer = _WORKER['renderer']
    stop = min(start + BLOCK, spec.count)
    h, w = renderer.rig.height_px, renderer.rig.width_px
    left = np.empty((stop - start, h, w, 3), np.uint8)
    right = np.empty_like(left)
    labels = np.empty((stop - start, 5), np.float32)
    for j, i in enumerate(range(start, stop)):
        state, speed, rng, kind = sample_scene(spec, i)
        left[j], right[j] = renderer.render(state, rng)
        headway = state.headway_m if kind != LABEL_NO_LEAD else np.inf
        labels[j] = (headway, speed, state.lateral_offset_m, i * 0.1, kind)
    return start, left, right, labels


def generate(out: Path | str, spec: DatasetSpec, *, rig: StereoRig | None = None,
             workers: int = 2, progress: Callable[[int, int], None] | None = None) -> Path:
    """Write (or resume) the dataset ``spec`` into ``out``; return its path."""
    rig = rig or StereoRig()
    settings = {**asdict(spec), 'rig': asdict(rig), 'code_version': code_version()}
    settings.pop('count')
    writer = DatasetWriter(out, capacity=spec.count, height=rig.height_px, width=rig.width_px,
                           settings=settings)
    starts = list(range(writer.done - writer.done % BLOCK, spec.count, BLOCK))
    if progress:
        progress(writer.done, spec.count)
    if starts:
        ctx = mp.get_context('fork')
        with ctx.Pool(max(1, workers), initializer=_init_worker, initargs=(spec, rig)) as pool:
            done = writer.done
            # imap keeps block order, so "done" is always a contiguous prefix
            for start, left, right, labels in pool.imap(_render_block, starts):
                stop = start + len(labels)
                writer.left[start:stop] = left
                writer.right[start:stop] = right
                writer.labels[start:stop] = labels
                writer.commit(stop)
                if progress:
                    progress(stop - done, spec.count)
                    done = stop
    writer.finish()
    return Path(out)
