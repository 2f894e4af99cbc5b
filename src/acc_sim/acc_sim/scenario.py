"""Scenario files: what a closed-loop run simulates.

A scenario is a YAML mapping with these keys (all SI units):

``name`` (str), ``duration_s`` (> 0), ``set_speed_mps`` (driver-set v_s, 0-40),
``initial_headway_m`` (> 0), ``initial_relative_speed_mps`` (lead minus ego),
``lead`` (a profile mapping, see :func:`acc_sim.profiles.build_profile`),
``camera`` (``vehicle``: sedan|firetruck, ``weather``: ClearNoon|HardRainSunset|Fog|
ClearNight, ``rig``: a named stereo rig of :data:`acc_sim.camera.RIGS`, default
``default``), ``checkpoint`` (the perception model the scenario is meant for: a shipped
name such as ``long_range`` or a path; commands use it unless given another; default
none: the shipped default), ``seed`` (int) and ``controller`` (``profile``:
safe|paper|idm, the controller profile the run uses, default safe, see
:mod:`acc_controller.profiles`; optionally
``stop_distance_m`` d_s and ``time_headway_s`` T_s of the safe spacing d_s + T_s v, which
the run's metrics then use too). Unknown keys and out-of-range values are rejected with
:class:`~acc_sim.errors.ScenarioError` naming the key. Relative paths (``lead.csv``,
``lead.directory``) are resolved against the scenario file's folder.

Overrides change a loaded scenario without writing a new file: ``KEY=VALUE`` strings
(the sim node's ``scenario_set`` parameter, ``acc run --set``), where KEY is a top-level
key or ``camera.<key>``, ``controller.<key>`` or ``lead.<key>``, and VALUE is read as
YAML (``seed=3`` is an integer, ``camera.weather=Fog`` a string, ``lead={profile:
constant, speed_mps: 20}`` a mapping). ``lead.profile=...`` starts a new lead mapping
(the old profile's keys do not carry over) before the other ``lead.*`` overrides apply;
relative paths given in overrides are resolved against the current folder. The result
is validated like a file, so an unknown key or a bad value is a ScenarioError naming it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from acc_msgs_py.contract import CONTROLLER_PROFILES, DEFAULT_CONTROLLER_PROFILE
from acc_sim.camera import RIGS
from acc_sim.errors import ProfileError, ScenarioError
from acc_sim.profiles import SpeedProfile, build_profile
from acc_sim.render import VehicleModel, WeatherName

SCENARIO_DIR = Path(__file__).resolve().parent / 'scenarios'
_KEYS = {'name', 'duration_s', 'set_speed_mps', 'initial_headway_m',
         'initial_relative_speed_mps', 'lead', 'camera', 'seed', 'controller', 'checkpoint'}
_CAMERA_KEYS = {'vehicle', 'weather', 'rig'}
_CONTROLLER_KEYS = {'profile', 'stop_distance_m', 'time_headway_s'}
_PATH_KEYS = ('csv', 'directory')    # lead keys that name files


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
    controller_profile: str = DEFAULT_CONTROLLER_PROFILE
    stop_distance_m: float | None = None
    time_headway_s: float | None = None
    profile: SpeedProfile = field(default=None, compare=False, repr=False)  # type: ignore[assignment]
    rig: str = 'default'
    checkpoint: str | None = None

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
        if self.rig not in RIGS:
            raise bad('camera.rig', f'must be one of {", ".join(RIGS)}, got {self.rig!r}')
        if self.checkpoint is not None and (not isinstance(self.checkpoint, str)
                                            or not self.checkpoint):
            raise bad('checkpoint', f'must be a non-empty string, got {self.checkpoint!r}')
        if self.controller_profile not in CONTROLLER_PROFILES:
            raise bad('controller.profile', f'must be one of '
                      f'{", ".join(sorted(CONTROLLER_PROFILES))}, '
                      f'got {self.controller_profile!r}')
        for key in ('stop_distance_m', 'time_headway_s'):
            val = getattr(self, key)
            if val is not None and not (math.isfinite(val) and 0 <= val <= 100):
                raise bad(f'controller.{key}', f'must be in [0, 100], got {val}')
        if self.profile is None:
            try:
                object.__setattr__(self, 'profile', build_profile(self.lead,
                                                                   base_dir=self.base_dir))
            except ProfileError as exc:
                raise ScenarioError(f'scenario {self.name!r}: {exc}') from exc
        if self.initial_ego_speed_mps < 0:
            raise bad('initial_relative_speed_mps', 'makes the initial ego speed negative')

    def controller_overrides(self) -> dict[str, float]:
        """The controller parameters this scenario sets beyond its profile."""
        return {k: v for k, v in (('stop_distance_m', self.stop_distance_m),
                                  ('time_headway_s', self.time_headway_s)) if v is not None}

    @property
    def initial_lead_speed_mps(self) -> float:
        """Lead speed at t = 0 [m/s]."""
        return float(self.profile.speed_at(0.0))

    @property
    def initial_ego_speed_mps(self) -> float:
        """Ego speed at t = 0 [m/s]: lead speed minus the relative speed."""
        return self.initial_lead_speed_mps - self.initial_relative_speed_mps

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a YAML-ready mapping; file paths in ``lead`` are made absolute,
        so the mapping loads the same from any folder."""
        lead = {k: str(self.base_dir / v) if k in _PATH_KEYS and self.base_dir is not None
                and not Path(str(v)).is_absolute() else v for k, v in self.lead.items()}
        return {'name': self.name, 'duration_s': self.duration_s,
                'set_speed_mps': self.set_speed_mps,
                'initial_headway_m': self.initial_headway_m,
                'initial_relative_speed_mps': self.initial_relative_speed_mps,
                'lead': lead,
                'camera': {'vehicle': self.vehicle.value, 'weather': self.weather.value,
                           'rig': self.rig},
                'seed': self.seed,
                'controller': {'profile': self.controller_profile,
                               **self.controller_overrides()},
                **({'checkpoint': self.resolved_checkpoint} if self.checkpoint else {})}

    @property
    def resolved_checkpoint(self) -> str | None:
        """``checkpoint`` with a relative path made absolute against the scenario's
        folder (a shipped model's name stays a name)."""
        if self.checkpoint is None:
            return None
        path = Path(self.checkpoint)
        if self.base_dir is not None and not path.is_absolute() and \
                (self.base_dir / path).exists():
            return str(self.base_dir / path)
        return self.checkpoint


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
    if not isinstance(camera, dict) or set(camera) - _CAMERA_KEYS:
        raise ScenarioError('camera must be a mapping with keys vehicle, weather and rig only')
    if not isinstance(data['lead'], dict):
        raise ScenarioError('lead must be a mapping with a profile key')
    controller = data.get('controller', {}) or {}
    if not isinstance(controller, dict) or set(controller) - _CONTROLLER_KEYS:
        raise ScenarioError(f'controller must be a mapping with the keys '
                            f'{", ".join(sorted(_CONTROLLER_KEYS))} only')
    controller_profile = controller.get('profile', DEFAULT_CONTROLLER_PROFILE)
    if not isinstance(controller_profile, str):
        raise ScenarioError(f'controller.profile must be a string, got {controller_profile!r}')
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

    spacing: dict[str, float | None] = {}
    for key in ('stop_distance_m', 'time_headway_s'):
        val = controller.get(key)
        if val is not None and (isinstance(val, bool) or not isinstance(val, (int, float))):
            raise ScenarioError(f'controller.{key} must be a number, got {val!r}')
        spacing[key] = None if val is None else float(val)
    seed = data.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ScenarioError(f'seed must be an integer, got {seed!r}')
    return Scenario(str(data['name']), num('duration_s'), num('set_speed_mps'),
                    num('initial_headway_m'), num('initial_relative_speed_mps', 0.0),
                    dict(data['lead']), vehicle, weather, seed, base_dir,
                    controller_profile, spacing['stop_distance_m'], spacing['time_headway_s'],
                    profile, str(camera.get('rig', 'default')),  # type: ignore[arg-type]
                    None if data.get('checkpoint') is None else str(data['checkpoint']))


def parse_overrides(items: Sequence[str]) -> list[tuple[tuple[str, ...], Any]]:
    """Read ``KEY=VALUE`` override strings into (key path, value) pairs.

    Raises:
        ScenarioError: naming an item that is not KEY=VALUE, has a bad key or a value
            that is not YAML.
    """
    out: list[tuple[tuple[str, ...], Any]] = []
    for item in items:
        key, sep, text = str(item).partition('=')
        parts = tuple(k.strip() for k in key.split('.'))
        if not sep or not all(parts):
            raise ScenarioError(f'scenario override {item!r} is not KEY=VALUE')
        if len(parts) > 2 or (len(parts) == 2
                              and parts[0] not in ('camera', 'lead', 'controller')):
            raise ScenarioError(f'scenario override {item!r}: only camera.<key>, '
                                f'controller.<key> and lead.<key> may be dotted')
        try:
            value = yaml.safe_load(text) if text.strip() else ''
        except yaml.YAMLError as exc:
            why = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
            raise ScenarioError(f'scenario override {item!r}: the value is not YAML '
                                f'({why})') from exc
        out.append((parts, value))
    return out


def _absolute(value: Any) -> str:
    """A path value made absolute against the current folder (as a string)."""
    p = Path(str(value))
    return str(p if p.is_absolute() else Path.cwd() / p)


def apply_overrides(data: Any, items: Sequence[str]) -> Any:
    """``data`` (a scenario mapping) with the overrides applied; not yet validated.

    Raises:
        ScenarioError: on a malformed override, or a dotted override of a key that is
            not a mapping in ``data``.
    """
    pairs = parse_overrides(items)
    if not pairs:
        return data
    if not isinstance(data, dict):
        raise ScenarioError('a scenario must be a YAML mapping')
    merged = dict(data)
    # a new lead profile first, so that its lead.* keys can follow in any order
    pairs.sort(key=lambda kv: 0 if kv[0] in (('lead',), ('lead', 'profile')) else 1)
    for parts, value in pairs:
        if parts == ('lead',) and isinstance(value, dict):
            value = {k: _absolute(v) if k in _PATH_KEYS else v for k, v in value.items()}
        if len(parts) == 1:
            merged[parts[0]] = value
            continue
        section, key = parts
        if parts == ('lead', 'profile'):
            merged['lead'] = {}
        current = merged.get(section) or {}
        if not isinstance(current, dict):
            raise ScenarioError(f'{section} must be a mapping to override {section}.{key}')
        merged[section] = {**current,
                           key: _absolute(value) if section == 'lead' and key in _PATH_KEYS
                           else value}
    return merged


def load_scenario(name_or_path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Load a shipped scenario by name (``step``) or any scenario file by path, with
    optional ``KEY=VALUE`` overrides (see the module docstring).

    Raises:
        ScenarioError: if the file is missing, unreadable or invalid, or an override is.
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
    return scenario_from_dict(apply_overrides(data, overrides), base_dir=path.parent)
