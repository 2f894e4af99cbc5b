"""Renderer geometry (exact widths and disparity), determinism and conditions."""

from __future__ import annotations

import numpy as np
import pytest

from acc_sim.camera import RIGS, Side, StereoRig, rig_by_name
from acc_sim.errors import RenderError
from acc_sim.render import SHAPES, SceneState, StereoRenderer, VehicleModel, WeatherName

RIG = StereoRig()


GEOMETRY_CASES = [
    *[('default', v, d) for v in VehicleModel for d in (1.0, 2.0, 5.0, 10.0, 20.0, 35.0, 50.0)],
    # the long-range rig: the sedan from 1 m (it fits the width) to 100 m; the wider
    # firetruck from 2 m
    *[('long_range', VehicleModel.SEDAN, d) for d in (1.0, 5.0, 25.0, 60.0, 100.0)],
    *[('long_range', VehicleModel.FIRETRUCK, d) for d in (3.0, 30.0, 100.0)],
]


@pytest.mark.parametrize(('rig_name', 'vehicle', 'headway'), GEOMETRY_CASES)
def test_rear_face_width_and_disparity(rig_name: str, vehicle: VehicleModel,
                                       headway: float) -> None:
    """Rear-face width is f W / Z within 1 px in both cameras; disparity is f B / Z."""
    rig = rig_by_name(rig_name)
    renderer = StereoRenderer(rig, vehicle=vehicle, noise=False)
    state = SceneState(headway)
    z = headway + rig.camera_to_front_bumper_m
    width = SHAPES[vehicle].width_m
    centres = {}
    for side in Side:
        mask = renderer.lead_mask(side, state, ('rear face',))
        row = int(np.argmax(mask.sum(axis=1)))
        coverage = mask[row]
        assert coverage.sum() == pytest.approx(rig.fx * width / z, abs=1.0)
        cols = np.arange(coverage.size) + 0.5
        centres[side] = float((coverage * cols).sum() / coverage.sum())
    disparity = centres[Side.LEFT] - centres[Side.RIGHT]
    assert disparity == pytest.approx(rig.fx * rig.baseline_m / z, abs=0.25)


def test_long_range_rig_geometry() -> None:
    """448 x 224 px at 60 deg: f = 224 / tan(30 deg); the sedan at 1 m lies whole inside
    both images, and at 100 m it is still 7 px wide with a 3 px disparity."""
    rig = RIGS['long_range']
    assert (rig.width_px, rig.height_px) == (448, 224)
    assert rig.fx == pytest.approx(224 / np.tan(np.radians(30.0)))
    renderer = StereoRenderer(rig, noise=False)
    for side in Side:
        u0, _v0, u1, _v1 = renderer.lead_bbox(side, SceneState(1.0))
        assert 0 < u0 < u1 < rig.width_px
    assert rig.fx * SHAPES[VehicleModel.SEDAN].width_m / 101.5 > 7.0
    assert rig.fx * rig.baseline_m / 101.5 > 3.0
    with pytest.raises(RenderError, match='unknown rig'):
        rig_by_name('fisheye')


def test_lead_changes_only_pixels_it_covers() -> None:
    """Without noise, the lead's image differs from the empty road only near its mask."""
    renderer = StereoRenderer(RIG, noise=False)
    state = SceneState(8.0)
    left, _ = renderer.render(state)
    empty, _ = renderer.render(state._replace(lead_present=False))
    changed = np.any(left != empty, axis=2)
    mask = renderer.lead_mask(Side.LEFT, state) > 0
    # the shadow under the car also changes road pixels: allow a band below the body
    u0, v0, u1, v1 = renderer.lead_bbox(Side.LEFT, state)
    allowed = np.zeros_like(changed)
    allowed[int(v0) - 1:int(v1) + 6, int(u0) - 3:int(u1) + 4] = True
    assert changed.any() and mask.any()
    assert not np.any(changed & ~allowed)


def test_same_seed_same_images_other_seed_other_noise() -> None:
    """Identical seeds give identical frames; another seed gives other noise."""
    renderer = StereoRenderer(RIG, weather=WeatherName.HARD_RAIN_SUNSET)
    state = SceneState(12.0, 0.2, 3.0, 0.1)
    a = renderer.render(state, np.random.default_rng(5))
    b = renderer.render(state, np.random.default_rng(5))
    c = renderer.render(state, np.random.default_rng(6))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert np.any(a[0] != c[0])


@pytest.mark.parametrize('weather', [w for w in WeatherName if w is not WeatherName.CLEAR_NOON])
def test_weathers_differ_from_clear_noon(weather: WeatherName) -> None:
    """Every other condition changes the image markedly."""
    state = SceneState(10.0)
    clear = StereoRenderer(RIG, noise=False).render(state)[0].astype(float)
    other = StereoRenderer(RIG, weather=weather, noise=False).render(state)[0].astype(float)
    assert np.mean(np.abs(clear - other)) > 10


def test_hard_rain_sunset_is_darker_and_noisier() -> None:
    """The OOD weather is darker and adds streaks and drops."""
    state = SceneState(10.0)
    rng = np.random.default_rng(1)
    clear = StereoRenderer(RIG).render(state, rng)[0].astype(float)
    rain_r = StereoRenderer(RIG, weather=WeatherName.HARD_RAIN_SUNSET)
    rain = rain_r.render(state, rng)[0].astype(float)
    rain_clean = rain_r.render(state)[0].astype(float)
    assert rain[112:].mean() < clear[112:].mean()
    assert np.mean(np.abs(rain - rain_clean)) > 3


def test_intrinsics_and_projection_matrix() -> None:
    """90 degree FOV at 224 px gives f = 112; the right P carries -f B."""
    assert RIG.fx == pytest.approx(112.0)
    assert RIG.projection_matrix(Side.RIGHT)[3] == pytest.approx(-112.0 * RIG.baseline_m)
    assert RIG.intrinsics()['camera_to_front_bumper_m'] == RIG.camera_to_front_bumper_m


def test_bad_geometry_raises() -> None:
    """Impossible rigs and overlapping vehicles raise RenderError."""
    with pytest.raises(RenderError):
        StereoRig(hfov_deg=200.0)
    with pytest.raises(RenderError):
        StereoRenderer(RIG, noise=False).render(SceneState(0.0))


# SHA-256 of the images below, rendered by the renderer the shipped model was trained on
# (ClearNoon sedan) and its OOD evaluation used (HardRainSunset firetruck). Speed work on
# the renderer must leave them unchanged; a deliberate change of the pictures means
# regenerating the data and retraining (scripts/make_*_model.sh) and new values.
PINNED = {
    (VehicleModel.SEDAN, WeatherName.CLEAR_NOON):
        'ea4159688e621cc8fee7d922a952e6764af0a6711b81a5159be71ce8beeda5c9',
    (VehicleModel.FIRETRUCK, WeatherName.HARD_RAIN_SUNSET):
        'c89ca9d8fdfbd7d3a5495e642f0c047ccbaad0528a51c8dfb25ed7248e468607',
}


@pytest.mark.parametrize(('vehicle', 'weather'), list(PINNED))
def test_rendered_pixels_are_pinned(vehicle: VehicleModel, weather: WeatherName) -> None:
    """The exact pixels (noise, rain and lens drops included) for a fixed seed."""
    import hashlib

    renderer = StereoRenderer(vehicle=vehicle, weather=weather)
    rng = np.random.default_rng(42)
    digest = hashlib.sha256()
    for d in (1.5, 7.0, 19.0):
        for img in renderer.render(SceneState(d, 0.4, 3.0 * d, 0.1), rng):
            digest.update(img.tobytes())
    assert digest.hexdigest() == PINNED[(vehicle, weather)]
