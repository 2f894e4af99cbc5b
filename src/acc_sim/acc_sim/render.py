"""Stereo renderer of the road scene and the lead vehicle (numpy + OpenCV, no GPU).

What matters for headway estimation is modelled exactly: pinhole projection of every
vehicle corner (so the rear face is f * W / Z pixels wide and the disparity is
f * B / Z), size and detail falling off with distance, anti-aliased polygon edges at
1/16-pixel precision, and far-to-near painter's ordering (shadow, sides, roof, rear
window, rear face, then the details on it). Everything else (road, sky, markings,
light) is precomputed per camera and weather, so a frame costs a few OpenCV calls.

Weather and light change the scene the way the paper's OOD case does: ``ClearNoon``
(training condition), ``HardRainSunset`` (low warm sun, darker scene, long shadows, rain
streaks and drops on the lens), ``Fog`` (contrast falls off with depth) and
``ClearNight`` (headlight-lit road, bright tail lights). Per-frame randomness (sensor
noise, exposure, raindrops) comes from the caller's ``numpy.random.Generator``, so an
identical seed gives identical images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple, cast

import cv2
import numpy as np
import numpy.typing as npt

from acc_sim.camera import Side, StereoRig
from acc_sim.errors import RenderError

Image = npt.NDArray[np.uint8]
Colour = tuple[float, float, float]

_SHIFT = 4                   # fixed-point bits of polygon coordinates (1/16 px)
_SCALE = float(1 << _SHIFT)
_MARGIN = 8                  # spare background rows for vertical vibration
LANE_WIDTH_M = 3.7
DASH_M, GAP_M = 3.0, 9.0
MARK_HALF_WIDTH_M = 0.075


class VehicleModel(Enum):
    """Lead vehicle models: the paper's in-distribution sedan and its OOD firetruck."""

    SEDAN = 'sedan'
    FIRETRUCK = 'firetruck'


class WeatherName(Enum):
    """Weather and light conditions (names follow CARLA's presets where they exist)."""

    CLEAR_NOON = 'ClearNoon'
    HARD_RAIN_SUNSET = 'HardRainSunset'
    FOG = 'Fog'
    CLEAR_NIGHT = 'ClearNight'


@dataclass(frozen=True)
class Weather:
    """Light and atmosphere of one condition."""

    sky_top: Colour
    sky_horizon: Colour
    road: Colour
    light: Colour                # multiplies every lit surface colour (gain and tint)
    fog_visibility_m: float      # inf = no fog
    fog_colour: Colour
    noise_sigma: float           # sensor noise [grey levels]
    rain_streaks: int            # streaks per frame (0 = dry)
    lens_drops: int              # raindrops on the lens per frame
    shadow_length_m: float       # how far the lead's shadow reaches toward the ego
    shadow_lateral_m: float      # lateral shift of the shadow's far end
    shadow_darkness: float       # shadow = road * (1 - darkness)
    headlights: bool             # light falls off with distance (night)
    sun: tuple[float, float] | None = None   # sun disc (u, v) as fractions of the image


WEATHERS: dict[WeatherName, Weather] = {
    WeatherName.CLEAR_NOON: Weather(
        sky_top=(92, 150, 222), sky_horizon=(182, 208, 235), road=(98, 98, 102),
        light=(1.0, 1.0, 1.0), fog_visibility_m=math.inf, fog_colour=(200, 210, 220),
        noise_sigma=2.0, rain_streaks=0, lens_drops=0, shadow_length_m=0.3,
        shadow_lateral_m=0.0, shadow_darkness=0.55, headlights=False),
    WeatherName.HARD_RAIN_SUNSET: Weather(
        sky_top=(70, 62, 96), sky_horizon=(232, 136, 72), road=(58, 52, 52),
        light=(0.78, 0.55, 0.42), fog_visibility_m=120.0, fog_colour=(150, 110, 95),
        noise_sigma=5.0, rain_streaks=90, lens_drops=7, shadow_length_m=7.0,
        shadow_lateral_m=2.5, shadow_darkness=0.6, headlights=False, sun=(0.18, 0.47)),
    WeatherName.FOG: Weather(
        sky_top=(178, 180, 184), sky_horizon=(190, 192, 195), road=(110, 110, 112),
        light=(0.9, 0.9, 0.92), fog_visibility_m=28.0, fog_colour=(190, 192, 195),
        noise_sigma=3.0, rain_streaks=0, lens_drops=0, shadow_length_m=0.2,
        shadow_lateral_m=0.0, shadow_darkness=0.3, headlights=False),
    WeatherName.CLEAR_NIGHT: Weather(
        sky_top=(8, 10, 22), sky_horizon=(22, 26, 44), road=(70, 70, 74),
        light=(1.0, 0.97, 0.88), fog_visibility_m=math.inf, fog_colour=(20, 22, 30),
        noise_sigma=6.0, rain_streaks=0, lens_drops=0, shadow_length_m=0.3,
        shadow_lateral_m=0.0, shadow_darkness=0.5, headlights=True),
}


# OpenCV's anti-aliased fill spreads every edge outward by about this much (measured:
# a 10 px wide rectangle covers 11.4 px, a 25 px tall one 26.1 px); polygons are inset
# by it so that coverage matches the true projected area.
_AA_SPREAD_X, _AA_SPREAD_Y = 0.70, 0.55
_NEXT = np.array([1, 2, 3, 0])
_PREV = np.array([3, 0, 1, 2])


def _inset(u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Move every edge of each convex quad inward by the AA spread.

    ``u``, ``v``: corner coordinates (P, 4) [px], corners in order. Written on separate
    contiguous coordinate arrays with few numpy calls: it runs every frame on a few dozen
    quads, where numpy's per-call cost is the whole cost."""
    nu, nv = u[:, _NEXT], v[:, _NEXT]
    area = 0.5 * (u * nv - nu * v).sum(axis=1)
    sign = np.where(area >= 0, 1.0, -1.0)[:, None]
    eu, ev = nu - u, nv - v                            # edge i: p_i -> p_{i+1}
    length = np.maximum(np.hypot(eu, ev), 1e-9)
    # inward normal (for counter-clockwise order in a y-down image: (e_y, -e_x) * sign)
    n0, n1 = -ev / length * sign, eu / length * sign
    w = u.max(axis=1)[:, None] - u.min(axis=1)[:, None]
    h = v.max(axis=1)[:, None] - v.min(axis=1)[:, None]
    d = (np.minimum(_AA_SPREAD_X, 0.3 * w) * np.abs(n0)
         + np.minimum(_AA_SPREAD_Y, 0.3 * h) * np.abs(n1))
    c = (n0 * u + n1 * v) + d                          # offset lines n_i . x = c_i
    m0, m1, c_prev = n0[:, _PREV], n1[:, _PREV], c[:, _PREV]
    det = m0 * n1 - m1 * n0
    ok = np.abs(det) > 1e-6
    safe = np.where(ok, det, 1.0)
    return (np.where(ok, (c_prev * n1 - c * m1) / safe, u),
            np.where(ok, (m0 * c - n0 * c_prev) / safe, v))


class Part(NamedTuple):
    """A planar quad of the vehicle in its own frame (lateral, up, forward from the rear)."""

    name: str
    corners: tuple[tuple[float, float, float], ...]
    colour: Colour
    emissive: bool = False       # tail lights: not darkened by light or distance
    face: str = 'rear'           # rear | left | right | top | shadow (visibility test)


@dataclass(frozen=True)
class VehicleShape:
    """Dimensions [m] and parts of a lead vehicle model."""

    length_m: float
    width_m: float
    height_m: float
    parts: tuple[Part, ...]


def _rect(l0: float, l1: float, u0: float, u1: float,
          f: float) -> tuple[tuple[float, float, float], ...]:
    return ((l0, u0, f), (l1, u0, f), (l1, u1, f), (l0, u1, f))


def _side(lat: float, u0: float, u1: float, f0: float,
          f1: float) -> tuple[tuple[float, float, float], ...]:
    return ((lat, u0, f0), (lat, u0, f1), (lat, u1, f1), (lat, u1, f0))


def _top(l0: float, l1: float, u: float, f0: float,
         f1: float) -> tuple[tuple[float, float, float], ...]:
    return ((l0, u, f0), (l1, u, f0), (l1, u, f1), (l0, u, f1))


def _sedan() -> VehicleShape:
    length, width, height = 4.9, 1.86, 1.47
    w = width / 2
    body, body_top, glass = (34, 36, 40), (52, 55, 60), (20, 26, 36)
    cab0, cab1 = 0.35, 0.95      # rear window foot and top, forward of the rear face
    parts = [
        Part('left side', _side(-w, 0.2, 1.0, 0.0, length), (28, 30, 33), face='left'),
        Part('right side', _side(w, 0.2, 1.0, 0.0, length), (28, 30, 33), face='right'),
        Part('cabin left', ((-0.42 * width, 1.0, cab0), (-0.42 * width, 1.0, length - 1.3),
                            (-0.37 * width, height, length - 1.6),
                            (-0.37 * width, height, cab1)), glass, face='left'),
        Part('cabin right', ((0.42 * width, 1.0, cab0), (0.42 * width, 1.0, length - 1.3),
                             (0.37 * width, height, length - 1.6),
                             (0.37 * width, height, cab1)), glass, face='right'),
        Part('roof', _top(-0.37 * width, 0.37 * width, height, cab1, length - 1.6), body_top,
             face='top'),
        Part('trunk lid', _top(-w, w, 1.0, 0.0, cab0), body_top, face='top'),
        Part('rear window', ((-0.42 * width, 1.0, cab0), (0.42 * width, 1.0, cab0),
                             (0.37 * width, height, cab1), (-0.37 * width, height, cab1)),
             glass),
        Part('window glare', ((-0.2 * width, 1.12, cab0 + 0.12), (0.05 * width, 1.12, cab0 + 0.12),
                              (0.0, 1.3, cab0 + 0.35), (-0.22 * width, 1.3, cab0 + 0.35)),
             (46, 56, 70)),
        Part('left tyre', _rect(-w + 0.06, -w + 0.3, 0.0, 0.36, 0.9), (12, 12, 13)),
        Part('right tyre', _rect(w - 0.3, w - 0.06, 0.0, 0.36, 0.9), (12, 12, 13)),
        Part('underbody', _rect(-w + 0.3, w - 0.3, 0.1, 0.22, 0.5), (18, 18, 19)),
        Part('rear face', _rect(-w, w, 0.2, 1.0, 0.0), body),
        Part('bumper', _rect(-w, w, 0.2, 0.42, -0.02), (24, 25, 28)),
        Part('plate', _rect(-0.26, 0.26, 0.45, 0.56, -0.025), (215, 215, 205)),
        Part('left tail light', _rect(-w + 0.04, -w + 0.4, 0.72, 0.88, -0.01), (200, 20, 24),
             emissive=True),
        Part('right tail light', _rect(w - 0.4, w - 0.04, 0.72, 0.88, -0.01), (200, 20, 24),
             emissive=True),
        Part('badge', _rect(-0.06, 0.06, 0.74, 0.8, -0.012), (160, 160, 165)),
    ]
    return VehicleShape(length, width, height, tuple(parts))


def _firetruck() -> VehicleShape:
    length, width, height = 10.0, 2.5, 3.3
    w = width / 2
    red, dark_red, chrome = (190, 22, 20), (150, 16, 14), (170, 172, 176)
    parts = [
        Part('left side', _side(-w, 0.45, height, 0.0, length), dark_red, face='left'),
        Part('right side', _side(w, 0.45, height, 0.0, length), dark_red, face='right'),
        Part('left stripe', _side(-w, 1.1, 1.25, 0.0, length), (230, 220, 200), face='left'),
        Part('right stripe', _side(w, 1.1, 1.25, 0.0, length), (230, 220, 200), face='right'),
        Part('roof', _top(-w, w, height, 0.0, length), (160, 20, 18), face='top'),
        Part('left tyre', _rect(-w + 0.05, -w + 0.45, 0.0, 0.55, 1.6), (14, 14, 15)),
        Part('right tyre', _rect(w - 0.45, w - 0.05, 0.0, 0.55, 1.6), (14, 14, 15)),
        Part('underbody', _rect(-w + 0.45, w - 0.45, 0.15, 0.45, 1.0), (20, 20, 20)),
        Part('rear face', _rect(-w, w, 0.45, height, 0.0), red),
        Part('left door', _rect(-w + 0.12, -0.06, 0.8, 2.6, -0.01), chrome),
        Part('right door', _rect(0.06, w - 0.12, 0.8, 2.6, -0.01), chrome),
        Part('left rail', _rect(-0.5, -0.4, 1.0, height + 0.25, -0.06), (200, 200, 204)),
        Part('right rail', _rect(0.4, 0.5, 1.0, height + 0.25, -0.06), (200, 200, 204)),
        *[Part(f'rung {k}', _rect(-0.4, 0.4, 1.2 + 0.38 * k, 1.26 + 0.38 * k, -0.065),
               (200, 200, 204)) for k in range(6)],
        Part('bumper', _rect(-w, w, 0.45, 0.7, -0.03), (120, 122, 126)),
        Part('left tail light', _rect(-w + 0.05, -w + 0.35, 0.8, 1.1, -0.02), (230, 30, 24),
             emissive=True),
        Part('right tail light', _rect(w - 0.35, w - 0.05, 0.8, 1.1, -0.02), (230, 30, 24),
             emissive=True),
        Part('left amber', _rect(-w + 0.05, -w + 0.35, 2.9, 3.15, -0.02), (240, 160, 20),
             emissive=True),
        Part('right amber', _rect(w - 0.35, w - 0.05, 2.9, 3.15, -0.02), (240, 160, 20),
             emissive=True),
    ]
    return VehicleShape(length, width, height, tuple(parts))


SHAPES: dict[VehicleModel, VehicleShape] = {
    VehicleModel.SEDAN: _sedan(),
    VehicleModel.FIRETRUCK: _firetruck(),
}


class SceneState(NamedTuple):
    """What a frame shows: headway d [m] and the small per-frame pose changes."""

    headway_m: float
    lateral_offset_m: float = 0.0    # lead centre minus ego centre, right positive
    ego_position_m: float = 0.0      # ego odometer, moves the lane dashes
    pitch_jitter_deg: float = 0.0    # rig vibration / pose jitter
    lead_present: bool = True


class StereoRenderer:
    """Render stereo pairs for one rig, vehicle model and weather."""

    def __init__(self, rig: StereoRig | None = None, *,
                 vehicle: VehicleModel = VehicleModel.SEDAN,
                 weather: WeatherName = WeatherName.CLEAR_NOON,
                 noise: bool = True) -> None:
        """Precompute the per-camera backgrounds and noise banks."""
        self.rig = rig or StereoRig()
        self.vehicle = vehicle
        self.shape = SHAPES[vehicle]
        self.weather_name = weather
        self.weather = WEATHERS[weather]
        self.noise = noise
        self._bg = {side: self._background(side) for side in Side}
        parts = self.shape.parts
        self._part_corners = np.array([p.corners for p in parts], float).reshape(-1, 3)
        self._part_colours = np.array([p.colour for p in parts], float)
        self._part_emissive = np.array([p.emissive for p in parts], bool)
        self._dashes = {side: self._dash_pixels(side) for side in Side}
        bank_rng = np.random.default_rng(12345)
        h, w = self.rig.height_px, self.rig.width_px
        sigma = self.weather.noise_sigma
        self._noise_pos: list[Image] = []
        self._noise_neg: list[Image] = []
        for _ in range(6):
            n = bank_rng.normal(0.0, sigma, (2 * h, w, 3))
            self._noise_pos.append(np.clip(n, 0, 255).astype(np.uint8))
            self._noise_neg.append(np.clip(-n, 0, 255).astype(np.uint8))
        self._streaks = [self._streak_layer(bank_rng) for _ in range(4)] \
            if self.weather.rain_streaks else []
        self._drops = [self._drop_layer(bank_rng) for _ in range(4)] \
            if self.weather.lens_drops else []

    # ----------------------------------------------------------------- background
    def _road_geometry(self, side: Side, rows: np.ndarray, cols: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Forward distance and lateral position [m] of the road under each pixel centre."""
        rig = self.rig
        pitch = math.radians(rig.pitch_deg)
        # ray in camera frame, rotated back to road frame (y down, z forward)
        yc = (rows + 0.5 - rig.cy) / rig.fy
        xc = (cols + 0.5 - rig.cx) / rig.fx
        c, s = math.cos(pitch), math.sin(pitch)
        ry = c * yc + s
        rz = -s * yc + c
        with np.errstate(divide='ignore', invalid='ignore'):
            t = np.where(ry > 1e-6, rig.height_m / ry, np.inf)
        forward = t * rz
        lateral = t * xc + rig.camera_x_m(side)
        return forward, lateral

    def _background(self, side: Side) -> Image:
        rig, wx = self.rig, self.weather
        h, w = rig.height_px + 2 * _MARGIN, rig.width_px
        rows = np.arange(h, dtype=float)[:, None] - _MARGIN + np.zeros((1, w))
        cols = np.arange(w, dtype=float)[None, :] + np.zeros((h, 1))
        forward, lateral = self._road_geometry(side, rows, cols)
        img = np.zeros((h, w, 3), float)
        road = np.isfinite(forward) & (forward > 0)
        # sky: vertical gradient toward the horizon colour
        horizon_row = rig.cy - rig.fy * math.tan(math.radians(rig.pitch_deg)) + _MARGIN
        frac = np.clip((horizon_row - rows) / max(horizon_row, 1.0), 0, 1)[..., None]
        sky = (np.array(wx.sky_horizon) * (1 - frac) + np.array(wx.sky_top) * frac)
        img[:] = sky
        if wx.sun is not None:
            su, sv = wx.sun[0] * w, wx.sun[1] * rig.height_px + _MARGIN
            dist = np.hypot(cols - su, rows - sv)
            glow = np.exp(-dist / 18.0)[..., None]
            img = img * (1 - glow) + np.array((255, 205, 140)) * glow
        # road: asphalt, lit, with markings, fog and headlights
        tex = np.random.default_rng(7).normal(0, 4.0, (h, w, 1))
        asphalt = np.array(wx.road) * np.array(wx.light) + tex
        marks = np.zeros((h, w))
        footprint = np.where(road, forward / rig.fx, 1.0)
        for line in (-1.5 * LANE_WIDTH_M, 1.5 * LANE_WIDTH_M):   # solid road edges
            marks = np.maximum(marks, np.clip(
                0.5 + (MARK_HALF_WIDTH_M - np.abs(lateral - line)) / footprint, 0, 1))
        paint = np.array((225, 225, 220)) * np.array(wx.light)
        road_col = asphalt * (1 - marks[..., None]) + paint * marks[..., None]
        light = self._distance_light(np.where(road, forward, 1e9))[..., None]
        road_col = road_col * light
        road_col = self._fog(road_col, np.where(road, forward, 1e9)[..., None])
        img = np.where(road[..., None], road_col, img)
        return np.clip(img, 0, 255).astype(np.uint8)

    def _distance_light(self, forward: np.ndarray) -> np.ndarray:
        """Headlight illumination at forward distance [m] (1 by day)."""
        if not self.weather.headlights:
            return np.ones_like(forward)
        return cast(np.ndarray, np.clip((14.0 / np.maximum(forward, 1.0)) ** 1.5, 0.08, 1.25))

    def _fog(self, colour: np.ndarray, forward: np.ndarray | float) -> np.ndarray:
        vis = self.weather.fog_visibility_m
        if not math.isfinite(vis):
            return colour
        t = np.exp(-np.asarray(forward) / vis)
        return cast(np.ndarray, colour * t + np.array(self.weather.fog_colour) * (1 - t))

    def _dash_pixels(self, side: Side
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Pixels that may show a dashed lane line: flat index, forward, coverage,
        footprint, and the lit (and fogged) paint colour there."""
        rig = self.rig
        h, w = rig.height_px + 2 * _MARGIN, rig.width_px
        rows = np.arange(h, dtype=float)[:, None] - _MARGIN + np.zeros((1, w))
        cols = np.arange(w, dtype=float)[None, :] + np.zeros((h, 1))
        forward, lateral = self._road_geometry(side, rows, cols)
        road = np.isfinite(forward) & (forward > 0) & (forward < 200)
        footprint = np.where(road, forward / rig.fx, 1.0)
        cov = np.zeros((h, w))
        for line in (-0.5 * LANE_WIDTH_M, 0.5 * LANE_WIDTH_M):
            cov = np.maximum(cov, np.clip(
                0.5 + (MARK_HALF_WIDTH_M - np.abs(lateral - line)) / footprint, 0, 1))
        cov = np.where(road, cov, 0.0)
        idx = np.flatnonzero(cov > 0.02)
        depth_fp = np.where(road, forward ** 2 / (rig.fy * rig.height_m), 1.0)
        fwd = forward.ravel()[idx]
        paint = np.array((225, 225, 220)) * np.array(self.weather.light)
        paint = self._fog(paint * self._distance_light(fwd)[:, None], fwd[:, None])
        return idx, fwd, cov.ravel()[idx], depth_fp.ravel()[idx], paint

    def _streak_layer(self, rng: np.random.Generator) -> Image:
        h, w = self.rig.height_px, self.rig.width_px
        layer = np.zeros((2 * h, w), np.uint8)
        for _ in range(self.weather.rain_streaks * 2):
            x, y = rng.uniform(0, w), rng.uniform(0, 2 * h)
            length = rng.uniform(6, 16)
            p0 = (int(x * _SCALE), int(y * _SCALE))
            p1 = (int((x - 0.25 * length) * _SCALE), int((y + length) * _SCALE))
            cv2.line(layer, p0, p1, int(rng.uniform(40, 110)), 1, cv2.LINE_AA, _SHIFT)
        return cast(Image, cv2.merge([layer, layer, layer]))

    def _drop_layer(self, rng: np.random.Generator
                    ) -> list[tuple[int, int, int, int, npt.NDArray[np.float32],
                                    npt.NDArray[np.float32]]]:
        """Raindrops on the lens: per drop its box, blend weight w (1 inside, AA rim) and
        1 - w."""
        h, w = self.rig.height_px, self.rig.width_px
        drops = []
        for _ in range(self.weather.lens_drops):
            cx, cy, r = rng.uniform(0, w), rng.uniform(0, h), rng.uniform(4, 11)
            x0, y0 = max(int(cx - r) - 1, 0), max(int(cy - r) - 1, 0)
            x1, y1 = min(int(cx + r) + 2, w), min(int(cy + r) + 2, h)
            if x1 - x0 < 3 or y1 - y0 < 3:
                continue
            mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.circle(mask, (int((cx - x0) * _SCALE), int((cy - y0) * _SCALE)),
                       int(r * _SCALE), 255, -1, cv2.LINE_AA, _SHIFT)
            weight = (mask.astype(np.float32) / 255.0)[..., None]
            drops.append((y0, y1, x0, x1, weight, 1.0 - weight))
        return drops

    # ----------------------------------------------------------------- the lead
    def _visible_parts(self, side: Side, state: SceneState) -> list[int]:
        """Indices (drawing order) of the parts this camera can see."""
        cam_x = self.rig.camera_x_m(side)
        w = self.shape.width_m / 2
        visible = []
        for i, part in enumerate(self.shape.parts):
            if part.face == 'left' and not cam_x < state.lateral_offset_m - w * 0.74:
                continue
            if part.face == 'right' and not cam_x > state.lateral_offset_m + w * 0.74:
                continue
            if part.face == 'top' and part.corners[0][1] >= self.rig.height_m:
                continue
            visible.append(i)
        return visible

    def _to_fixed(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Continuous pixel coordinates -> cv2 fixed-point polygon vertices (int32).

        cv2 puts integer coordinates at pixel centres: shift by half a pixel."""
        pts = np.empty(u.shape + (2,), np.int32)
        pts[..., 0] = np.round((u - 0.5) * _SCALE)
        pts[..., 1] = np.round((v - 0.5 + _MARGIN) * _SCALE)
        return pts

    def _shadow_corners(self, state: SceneState) -> np.ndarray:
        """The lead's shadow on the road (4, 3) in the vehicle frame, kept in front of
        the cameras."""
        wx, shape = self.weather, self.shape
        w = shape.width_m / 2 + 0.08
        near = -wx.shadow_length_m
        lat = wx.shadow_lateral_m
        far = shape.length_m * 0.8
        corners: tuple[tuple[float, float, float], ...] = (
            (-w + lat, 0.0, near), (w + lat, 0.0, near), (w, 0.0, far), (-w, 0.0, far))
        z_near = state.headway_m + self.rig.camera_to_front_bumper_m + near
        if z_near < 0.3:
            corners = tuple((lx, 0.0, max(f, 0.3 - state.headway_m
                                         - self.rig.camera_to_front_bumper_m))
                            for lx, _u, f in corners)
        return np.array(corners, float)

    def _lighting(self, z: float) -> tuple[float, float]:
        """Headlight gain and fog transmission at forward distance z [m] (scalars)."""
        gain = float(self._distance_light(np.array([z]))[0])
        vis = self.weather.fog_visibility_m
        return gain, (math.exp(-z / vis) if math.isfinite(vis) else 1.0)

    def _shades(self, gain: float, fog_t: float) -> list[tuple[float, float, float]]:
        """Colour of every part (in ``shape.parts`` order) and, last, of the shadow."""
        wx = self.weather
        # the same operations, in the same order, as the scalar formula: bit-identical
        lit = np.where(self._part_emissive[:, None],
                       self._part_colours * (1.15 if wx.headlights else 1.0),
                       self._part_colours * np.array(wx.light) * gain)
        dark = 1 - wx.shadow_darkness
        shadow = np.array([c * dark for c in wx.road]) * np.array(wx.light) * gain
        lit = np.vstack([lit, shadow])
        fog = np.array(wx.fog_colour, float)
        out = np.minimum(255.0, np.maximum(0.0, lit * fog_t + fog * (1 - fog_t)))
        return [tuple(row) for row in out.tolist()]

    def _geometry(self, state: SceneState) -> dict[Side, tuple[list[int], np.ndarray]]:
        """For both cameras at once: indices of the visible parts (drawing order) and the
        fixed-point polygons (P + 1, 4, 2) of every part, inset for anti-aliasing, with
        the shadow (not inset) last."""
        rig = self.rig
        z0 = state.headway_m + rig.camera_to_front_bumper_m
        n_parts = len(self.shape.parts)
        pts = np.vstack([self._part_corners, self._shadow_corners(state)])
        us, v = rig.project_both(pts[:, 0] + state.lateral_offset_m, pts[:, 1],
                                 pts[:, 2] + z0, rig.pitch_deg + state.pitch_jitter_deg)
        quads = 4 * n_parts          # corners of the parts; the shadow's 4 follow
        # one inset call for the parts of both cameras (rows are the same in both)
        iu, iv = _inset(np.concatenate([us[side][:quads] for side in Side]).reshape(-1, 4),
                        np.tile(v[:quads], len(Side)).reshape(-1, 4))
        out = {}
        for k, side in enumerate(Side):
            pu = np.concatenate([iu[k * n_parts:(k + 1) * n_parts], us[side][quads:][None]])
            pv = np.concatenate([iv[k * n_parts:(k + 1) * n_parts], v[quads:][None]])
            out[side] = (self._visible_parts(side, state), self._to_fixed(pu, pv))
        return out

    def _polygons(self, side: Side, state: SceneState) -> tuple[list[Part], np.ndarray]:
        """Visible parts of one camera in drawing order and their projected corners
        (P, 4, 2) in cv2 fixed-point coordinates."""
        visible, polys = self._geometry(state)[side]
        return [self.shape.parts[i] for i in visible], polys[visible]

    def _draw_lead(self, img: Image, visible: list[int], polys: np.ndarray,
                   shades: list[tuple[float, float, float]]) -> None:
        """Fill the shadow, then the visible parts in order."""
        cv2.fillPoly(img, [polys[-1]], shades[-1], cv2.LINE_AA, _SHIFT)
        for i in visible:
            cv2.fillPoly(img, [polys[i]], shades[i], cv2.LINE_AA, _SHIFT)

    def lead_mask(self, side: Side, state: SceneState,
                  part_names: tuple[str, ...] = ()) -> np.ndarray:
        """Anti-aliased coverage in [0, 1] of the lead (or of the named parts), float32 H x W."""
        h, w = self.rig.height_px + 2 * _MARGIN, self.rig.width_px
        mask = np.zeros((h, w), np.uint8)
        parts, polys = self._polygons(side, state)
        for part, poly in zip(parts, polys, strict=True):
            if not part_names or part.name in part_names:
                cv2.fillPoly(mask, [poly], 255, cv2.LINE_AA, _SHIFT)
        return mask[_MARGIN:_MARGIN + self.rig.height_px].astype(np.float32) / 255.0

    def lead_bbox(self, side: Side, state: SceneState) -> tuple[float, float, float, float]:
        """Projected bounding box (u_min, v_min, u_max, v_max) of the whole lead [px]."""
        z0 = state.headway_m + self.rig.camera_to_front_bumper_m
        pts = np.array([c for i in self._visible_parts(side, state)
                        for c in self.shape.parts[i].corners])
        u, v = self.rig.project(side, pts[:, 0] + state.lateral_offset_m, pts[:, 1],
                                pts[:, 2] + z0, self.rig.pitch_deg + state.pitch_jitter_deg)
        return float(u.min()), float(v.min()), float(u.max()), float(v.max())

    # ----------------------------------------------------------------- frames
    def _frame(self, side: Side, state: SceneState, rng: np.random.Generator | None,
               lead: tuple[list[int], np.ndarray, list[tuple[float, float, float]]] | None
               ) -> Image:
        """One camera's image; ``lead`` = (visible parts, polygons, colours) or None."""
        rig = self.rig
        shift = int(round(rig.fy * math.tan(math.radians(state.pitch_jitter_deg))))
        shift = max(-_MARGIN, min(_MARGIN, shift))
        canvas = self._bg[side].copy()
        idx, forward, cov, fp, paint = self._dashes[side]
        phase = np.mod(forward + state.ego_position_m, DASH_M + GAP_M)
        cz = np.clip(0.5 + np.minimum(phase, DASH_M - phase) / fp, 0, 1)
        alpha = (cov * cz)[:, None]
        flat = canvas.reshape(-1, 3)
        flat[idx] = np.clip(flat[idx] * (1 - alpha) + paint * alpha, 0, 255).astype(np.uint8)
        if lead is not None:
            self._draw_lead(canvas, *lead)
        top = _MARGIN + shift
        img = canvas[top:top + rig.height_px]
        if rng is None or not self.noise:
            return np.ascontiguousarray(img)
        return self._sensor(np.ascontiguousarray(img), rng)

    def _sensor(self, img: Image, rng: np.random.Generator) -> Image:
        if self._streaks:
            layer = self._streaks[int(rng.integers(len(self._streaks)))]
            off = int(rng.integers(self.rig.height_px))
            img = cast(Image, cv2.add(img, layer[off:off + self.rig.height_px]))
        if self._drops:
            # a drop shows a blurred, inverted and brightened view of what lies behind it:
            # patch (1 - w) + (0.85 blur(flip(patch)) + 30) w in float32, truncated
            for y0, y1, x0, x1, weight, keep in self._drops[int(rng.integers(len(self._drops)))]:
                patch = img[y0:y1, x0:x1]
                seen = cv2.blur(cv2.flip(patch, 0), (5, 5)).astype(np.float32)
                seen *= 0.85
                seen += 30.0
                seen *= weight
                blend = patch * keep
                blend += seen
                patch[...] = blend
        k = int(rng.integers(len(self._noise_pos)))
        off = int(rng.integers(self.rig.height_px))
        rows = slice(off, off + self.rig.height_px)
        img = cast(Image, cv2.subtract(cv2.add(img, self._noise_pos[k][rows]),
                                       self._noise_neg[k][rows]))
        gain = float(rng.normal(1.0, 0.03))
        return cast(Image, cv2.convertScaleAbs(img, alpha=gain, beta=0.0))

    def render(self, state: SceneState, rng: np.random.Generator | None = None
               ) -> tuple[Image, Image]:
        """Render the (left, right) pair; ``rng=None`` gives noise-free images.

        Raises:
            RenderError: for a lead at headway <= 0 (the vehicles overlap).
        """
        leads: dict[Side, tuple[list[int], np.ndarray, list[tuple[float, float, float]]]] = {}
        if state.lead_present:
            if state.headway_m <= 0:
                raise RenderError(f'headway {state.headway_m} m: the vehicles overlap')
            # geometry and colours of both cameras in one pass (same distance, same light)
            shades = self._shades(*self._lighting(state.headway_m
                                                  + self.rig.camera_to_front_bumper_m))
            leads = {side: (visible, polys, shades)
                     for side, (visible, polys) in self._geometry(state).items()}
        return (self._frame(Side.LEFT, state, rng, leads.get(Side.LEFT)),
                self._frame(Side.RIGHT, state, rng, leads.get(Side.RIGHT)))
