"""Scenario files: what a closed-loop run simulates.

A scenario is a YAML mapping with these keys (all SI units):

``name`` (str), ``duration_s`` (> 0), ``set_speed_mps`` (driver-set v_s, 0-40),
``initial_headway_m`` (> 0), ``initial_relative_speed_mps`` (lead minus ego),
``lead`` (a profile mapping, see :func:`acc_sim.profiles.build_profile`),
``camera`` (``vehicle``: sedan|firetruck, ``weather``: ClearNoon|HardRainSunset|Fog|
ClearNight) and ``seed`` (int). Unknown keys and out-of-range values are rejected with
:class:`~acc_sim.errors.ScenarioError` naming the key. Relative paths (``lead.csv``,
``lead.directory``) are resolved against the scenario file's folder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from acc_sim.errors import ProfileError, ScenarioError
from acc_sim.profiles import SpeedProfile, build_profile
from acc_sim.render import VehicleModel, WeatherName

SCENARIO_DIR = Path(__file__).resolve().parent / 'scenarios'
_KEYS = {'name', 'duration_s', 'set_speed_mps', 'initial_headway_m',
         'initial_relative_speed_mps', 'lead', 'camera', 'seed'}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    duration_s: float
    set_speed_mps: float
    initial_headway_m: float
    initial_relative_speed_mps: float
    lead: dict[str, Any]
    vehicle: VehicleModel = VehicleModel.SEDAN
    weather: WeatherName = WeatherName.CLEAR_NOON
    seed: int = 0
    base_dir: Path | None = None
    profile: SpeedProfile = field(default=None, compare=False, repr=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        """Validate ranges and build the lead profile."""
        def bad(key: str, why: str) -> ScenarioError:
            return ScenarioError(f'scenario {self.name!r}: {key} {why}')

        if not (math.isfinite(self.duration_s) and 0 < self.duration_s <= 3600):
            raise bad('duration_s', f'must be in (0, 3600], got {self.duration_s}')
        if not (math.isfinite(self.set_speed_mps) and 0 <= self.set_speed_mps <= 40):
            raise bad('set_speed_mps', f'must be in [0, 40], got {self.set_speed_mps}')
        if not (math.isfinite(self.initial_headway_m) and 0 < self.initial_headway_m <= 500):
            raise bad('initial_headway_m', f'must be in (0, 500], got {self.initial_headway_m}')
        if not math.isfinite(self.initial_relative_speed_mps) \
                or abs(self.initial_relative_speed_mps) > 40:
            raise bad('initial_relative_speed_mps', 'must be within [-40, 40]')
        if self.profile is None:
            try:
                object.__setattr__(self, 'profile', build_profile(self.lead,
                                                                   base_dir=self.base_dir))
            except ProfileError as exc:
                raise ScenarioError(f'scenario {self.name!r}: {exc}') from exc
        if self.initial_ego_speed_mps < 0:
            raise bad('initial_relative_speed_mps', 'makes the initial ego speed negative')

    @property
    def initial_lead_speed_mps(self) -> float:
        """Lead speed at t = 0 [m/s]."""
        return float(self.profile.speed_at(0.0))

    @property
    def initial_ego_speed_mps(self) -> float:
        """Ego speed at t = 0 [m/s]: lead speed minus the relative speed."""
        return self.initial_lead_speed_mps - self.initial_relative_speed_mps

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a YAML-ready mapping."""
        return {'name': self.name, 'duration_s': self.duration_s,
                'set_speed_mps': self.set_speed_mps,
                'initial_headway_m': self.initial_headway_m,
                'initial_relative_speed_mps': self.initial_relative_speed_mps,
                'lead': dict(self.lead),
                'camera': {'vehicle': self.vehicle.value, 'weather': self.weather.value},
                'seed': self.seed}


def scenario_from_dict(data: Any, *, base_dir: Path | None = None,
                       profile: SpeedProfile | None = None) -> Scenario:
    """Validate a scenario mapping.

    Raises:
        ScenarioError: naming the first unknown, missing or invalid key.
    """
    if not isinstance(data, dict):
        raise ScenarioError('a scenario must be a YAML mapping')
    unknown = set(data) - _KEYS
    if unknown:
        raise ScenarioError(f'unknown scenario key(s): {", ".join(sorted(unknown))}')
    for key in ('name', 'duration_s', 'set_speed_mps', 'initial_headway_m', 'lead'):
        if key not in data:
            raise ScenarioError(f'missing scenario key: {key}')
    camera = data.get('camera', {}) or {}
    if not isinstance(camera, dict) or set(camera) - {'vehicle', 'weather'}:
        raise ScenarioError('camera must be a mapping with keys vehicle and weather only')
    if not isinstance(data['lead'], dict):
        raise ScenarioError('lead must be a mapping with a profile key')
    try:
        vehicle = VehicleModel(camera.get('vehicle', 'sedan'))
    except ValueError as exc:
        raise ScenarioError(f'camera.vehicle must be one of '
                            f'{[v.value for v in VehicleModel]}') from exc
    try:
        weather = WeatherName(camera.get('weather', 'ClearNoon'))
    except ValueError as exc:
        raise ScenarioError(f'camera.weather must be one of '
                            f'{[w.value for w in WeatherName]}') from exc

    def num(key: str, default: float | None = None) -> float:
        val = data.get(key, default)
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise ScenarioError(f'{key} must be a number, got {val!r}')
        return float(val)

    seed = data.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ScenarioError(f'seed must be an integer, got {seed!r}')
    return Scenario(str(data['name']), num('duration_s'), num('set_speed_mps'),
                    num('initial_headway_m'), num('initial_relative_speed_mps', 0.0),
                    dict(data['lead']), vehicle, weather, seed, base_dir,
                    profile)  # type: ignore[arg-type]


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name (``step``) or any scenario file by path.

    Raises:
        ScenarioError: if the file is missing, unreadable or invalid.
    """
    path = Path(name_or_path)
    if not path.exists():
        shipped = SCENARIO_DIR / f'{name_or_path}.yaml'
        if not shipped.exists():
            names = ', '.join(sorted(p.stem for p in SCENARIO_DIR.glob('*.yaml')))
            raise ScenarioError(f'no scenario file {name_or_path!r} (shipped: {names})')
        path = shipped
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(f'cannot read scenario {path}: {exc}') from exc
    return scenario_from_dict(data, base_dir=path.parent)
