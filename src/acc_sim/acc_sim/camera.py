"""Stereo pinhole camera rig: intrinsics, mounting and exact projection.

Camera frame: x right, y down, z forward (optical frame). The rig sits on the ego's
centre line at ``height_m`` above the road, the two cameras ``baseline_m`` apart, and
looks forward pitched down by ``pitch_deg``. The ego's front bumper is
``camera_to_front_bumper_m`` ahead of the cameras, so a lead at headway d has its rear
face at forward distance Z = d + camera_to_front_bumper_m.

Pixel convention: pixel (i, j) covers [i, i+1) x [j, j+1); ``cx, cy`` are in these
continuous coordinates (cx = W/2 for a centred principal point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
import numpy.typing as npt

from acc_sim.errors import RenderError


class Side(Enum):
    """Which camera of the rig."""

    LEFT = 'left'
    RIGHT = 'right'


@dataclass(frozen=True)
class StereoRig:
    """Geometry of the stereo pair (all lengths in metres, angles in degrees)."""

    width_px: int = 224
    height_px: int = 224
    hfov_deg: float = 90.0
    baseline_m: float = 0.8
    height_m: float = 1.4
    pitch_deg: float = 0.0
    camera_to_front_bumper_m: float = 1.5

    def __post_init__(self) -> None:
        """Validate the rig."""
        if self.width_px < 8 or self.height_px < 8:
            raise RenderError(f'image {self.width_px}x{self.height_px} is too small')
        if not 10.0 <= self.hfov_deg <= 150.0:
            raise RenderError(f'hfov_deg {self.hfov_deg} outside [10, 150]')
        if self.baseline_m <= 0 or self.height_m <= 0 or self.camera_to_front_bumper_m < 0:
            raise RenderError('baseline_m and height_m must be > 0, '
                              'camera_to_front_bumper_m >= 0')
        if abs(self.pitch_deg) > 20:
            raise RenderError(f'pitch_deg {self.pitch_deg} outside [-20, 20]')

    @property
    def fx(self) -> float:
        """Focal length in pixels (square pixels: fy = fx)."""
        return (self.width_px / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def fy(self) -> float:
        """Vertical focal length in pixels."""
        return self.fx

    @property
    def cx(self) -> float:
        """Principal point column (continuous pixel coordinates)."""
        return self.width_px / 2.0

    @property
    def cy(self) -> float:
        """Principal point row (continuous pixel coordinates)."""
        return self.height_px / 2.0

    def camera_x_m(self, side: Side) -> float:
        """Lateral position of a camera on the rig [m], right positive."""
        return -self.baseline_m / 2 if side is Side.LEFT else self.baseline_m / 2

    def intrinsics(self) -> dict[str, float]:
        """Return the intrinsics a user needs (as printed by ``acc render``)."""
        return {'fx': self.fx, 'fy': self.fy, 'cx': self.cx, 'cy': self.cy,
                'width': self.width_px, 'height': self.height_px,
                'baseline_m': self.baseline_m,
                'camera_to_front_bumper_m': self.camera_to_front_bumper_m}

    def world_to_camera(
            self, side: Side, lateral_m: npt.ArrayLike, up_m: npt.ArrayLike,
            forward_m: npt.ArrayLike,
            pitch_deg: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Transform road-frame points (lateral right, height above road, forward from the
        cameras) into the camera's optical frame."""
        pitch = math.radians(self.pitch_deg if pitch_deg is None else pitch_deg)
        x = np.asarray(lateral_m, float) - self.camera_x_m(side)
        y0 = self.height_m - np.asarray(up_m, float)
        z0 = np.asarray(forward_m, float)
        c, s = math.cos(pitch), math.sin(pitch)
        return x, c * y0 - s * z0, s * y0 + c * z0

    def project(self, side: Side, lateral_m: npt.ArrayLike, up_m: npt.ArrayLike,
                forward_m: npt.ArrayLike,
                pitch_deg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Project road-frame points to continuous pixel coordinates (u, v)."""
        x, y, z = self.world_to_camera(side, lateral_m, up_m, forward_m, pitch_deg)
        _check_in_front(z)
        return self.fx * x / z + self.cx, self.fy * y / z + self.cy

    def project_both(self, lateral_m: npt.ArrayLike, up_m: npt.ArrayLike,
                     forward_m: npt.ArrayLike, pitch_deg: float | None = None
                     ) -> tuple[dict[Side, np.ndarray], np.ndarray]:
        """:meth:`project` into both cameras at once: ({side: u}, v). The cameras differ
        only in their lateral position, so rows and depths are computed once (the same
        arithmetic, the same values)."""
        _x, y, z = self.world_to_camera(Side.LEFT, lateral_m, up_m, forward_m, pitch_deg)
        _check_in_front(z)
        lateral = np.asarray(lateral_m, float)
        us = {side: self.fx * (lateral - self.camera_x_m(side)) / z + self.cx for side in Side}
        return us, self.fy * y / z + self.cy

    def projection_matrix(self, side: Side) -> list[float]:
        """3x4 row-major P as in sensor_msgs/CameraInfo (right: P[3] = -fx * B)."""
        tx = 0.0 if side is Side.LEFT else -self.fx * self.baseline_m
        return [self.fx, 0.0, self.cx, tx, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0]


def _check_in_front(z: np.ndarray) -> None:
    """Raise :class:`RenderError` unless every depth is in front of the camera."""
    if np.any(z <= 1e-3):
        raise RenderError('a point lies behind the camera')


RIGS: dict[str, StereoRig] = {
    # The paper's camera: 224 x 224 px, 90 deg HFOV (f = 112 px).
    'default': StereoRig(),
    # A narrower, wider-than-tall camera for highway headways (docs/perception_range.md):
    # f = 224 / tan(30 deg) = 388 px, 3.46x the default rig's, so a lead at 100 m has
    # the pixel footprint a lead at 28 m has on the default rig. 60 deg is about the
    # narrowest field of view that keeps a centred sedan at d = 1 m (Z = 2.5 m) whole
    # in both cameras: each camera sits B/2 = 0.4 m off the centre line, so the far
    # side lies 0.93 + 0.4 m off its axis, at column 224 + 388 * 1.33 / 2.5 = 430 of 448
    # (50 deg would put it at 479).
    'long_range': StereoRig(width_px=448, height_px=224, hfov_deg=60.0),
}
"""The simulator's named stereo rigs (``acc dataset --rig``, a scenario's
``camera.rig``)."""


def rig_by_name(name: str) -> StereoRig:
    """The named rig of :data:`RIGS`.

    Raises:
        RenderError: for an unknown name.
    """
    try:
        return RIGS[name]
    except KeyError:
        raise RenderError(f'unknown rig {name!r}; known: {", ".join(RIGS)}') from None
