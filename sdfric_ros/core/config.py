"""YAML configuration: a disk, an initial state and named control points (the paper's Table 1 and 2).

Two layouts are read:

* the analysis layout of ``config/paper.yaml`` (``disk``, ``initial``,
  ``control``, ``describing_function``, ``run``, ``points``);
* a ROS 2 parameters file (``/**: ros__parameters: {...}`` or per-node
  sections) as given to the nodes with ``--params-file``: its ``inertia,
  viscous_damping, coulomb_friction, initial_position, initial_velocity,
  sample_period, kp, setpoint, max_effort`` (and the extensions ``static_friction, kd, input_delay,
  position_quantum``) make one point named after the file.

Every value is validated; an error names the key, the value and what is allowed.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import yaml

from sdfric_ros.core.contracts import TABLE1_VELOCITY_AMPLITUDE
from sdfric_ros.core.errors import ConfigError
from sdfric_ros.core.parameters import LIMITS, ControlParameters, DiskParameters, InitialState, check_double

__all__ = ["SELF_CONSISTENT", "STATIC_FRICTION_UNSET", "Point", "Config", "package_config_dir", "default_config_path", "read_yaml",
           "ros_parameters", "read_ros_params_file", "load_config"]

#: ``static_friction: -1.0`` in a ROS params file (the nodes' default): fS = fC.
STATIC_FRICTION_UNSET = -1.0
#: ``velocity_amplitude: self_consistent``: V = x0 omega_d of the describing-function model itself.
SELF_CONSISTENT = "self_consistent"


#: The keys :meth:`Config.with_overrides` takes.
OVERRIDE_KEYS = frozenset({"inertia", "viscous_damping", "coulomb_friction", "static_friction", "initial_position",
                           "initial_velocity", "setpoint", "duration", "kd", "input_delay", "position_quantum"})


@dataclass(frozen=True)
class Point:
    """A named control point: sampling period [s] and gain [N m/rad]."""

    name: str
    sample_period: float
    kp: float


@dataclass(frozen=True)
class Config:
    """A validated configuration: the disk, the initial state, the named points and the loop's settings."""

    disk: DiskParameters
    initial: InitialState
    points: dict[str, Point] = field(default_factory=dict)
    setpoint: float = 0.0
    max_effort: float = math.inf
    velocity_amplitude: float | str = TABLE1_VELOCITY_AMPLITUDE
    duration: float = 5.0
    source: str = "<defaults>"
    kd: float = 0.0
    input_delay: float = 0.0
    position_quantum: float = 0.0

    def control(self, point: Point) -> ControlParameters:
        """The controller of ``point``: its tau and kp with this configuration's setpoint, clamp and extensions.

        Parameters
        ----------
        point : Point
            Sampling period [s] and gain [N m/rad] (need not be one of :attr:`points`).

        Returns
        -------
        ControlParameters
        """
        return ControlParameters(point.sample_period, point.kp, self.setpoint, self.max_effort, self.kd,
                                 self.input_delay, self.position_quantum)

    def point(self, name: str) -> Point:
        """The named control point.

        Parameters
        ----------
        name : str
            A key of :attr:`points`.

        Returns
        -------
        Point

        Raises
        ------
        ConfigError
            ``name`` is not defined (the message lists the names that are).
        """
        if name not in self.points:
            allowed = ", ".join(self.points) or "none defined"
            raise ConfigError(f"point = {name!r} is not in {self.source}: allowed {allowed}")
        return self.points[name]

    def with_overrides(self, **values: float | None) -> "Config":
        """A copy with command-line overrides (None keeps the file's value).

        Parameters
        ----------
        **values : float or None
            By key: ``inertia``, ``viscous_damping``, ``coulomb_friction``, ``static_friction``,
            ``initial_position``, ``initial_velocity``, ``setpoint``, ``duration``, ``kd``, ``input_delay``,
            ``position_quantum`` (SI units).  A new fC without a new fS keeps fS = fC where the file had
            no stiction.

        Returns
        -------
        Config

        Raises
        ------
        ParameterError
            A value out of its range.
        TypeError
            A key that is none of these (a misspelt override is a bug, not a value to drop).
        """
        unknown = sorted(set(values) - OVERRIDE_KEYS)
        if unknown:
            raise TypeError(f"with_overrides: unknown key(s) {', '.join(unknown)}; "
                            f"known: {', '.join(sorted(OVERRIDE_KEYS))}")
        disk = self.disk
        d = {k: v for k, v in values.items() if v is not None}
        fc = d.get("coulomb_friction", disk.coulomb_friction)
        # a new fC without a new fS keeps fS = fC if the file had no stiction (fS would otherwise fall below fC)
        fs = d.get("static_friction", disk.static_friction if disk.has_stiction else None)
        disk = DiskParameters(d.get("inertia", disk.inertia), d.get("viscous_damping", disk.viscous_damping), fc, fs)
        initial = InitialState(d.get("initial_position", self.initial.position),
                               d.get("initial_velocity", self.initial.velocity))
        setpoint = LIMITS["setpoint"].check(d.get("setpoint", self.setpoint), "setpoint")
        duration = LIMITS["duration"].check(d.get("duration", self.duration), "duration")
        loop = {k: LIMITS[k].check(d.get(k, getattr(self, k)), k) for k in ("kd", "input_delay", "position_quantum")}
        return replace(self, disk=disk, initial=initial, setpoint=setpoint, duration=duration, **loop)


def package_config_dir() -> Path:
    """The ``config/`` folder: the colcon/pip install's ``share/sdfric_ros/config`` or the source tree's.

    Returns
    -------
    Path
        The first folder holding ``paper.yaml``: the source tree's, then ``share/sdfric_ros/config`` under
        ``$VIRTUAL_ENV``, ``sys.prefix``, each ``$AMENT_PREFIX_PATH`` entry and the install prefix.

    Raises
    ------
    ConfigError
        No ``paper.yaml`` in any of them.
    """
    package = Path(__file__).resolve().parents[1]  # .../sdfric_ros
    candidates = [package.parent / "config"]
    for prefix in [os.environ.get("VIRTUAL_ENV"), sys.prefix,
                   *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]:
        if prefix:
            candidates.append(Path(prefix) / "share" / "sdfric_ros" / "config")
    # an install tree: <prefix>/lib/python3.X/site-packages/sdfric_ros -> <prefix>/share/sdfric_ros
    if len(package.parents) > 3:
        candidates.append(package.parents[3] / "share" / "sdfric_ros" / "config")
    for c in candidates:
        if (c / "paper.yaml").is_file():
            return c
    raise ConfigError("the package's config/paper.yaml was not found: pass --config FILE")


def default_config_path() -> Path:
    """The package's ``config/paper.yaml`` (the paper's disk and points).

    Returns
    -------
    Path

    Raises
    ------
    ConfigError
        As in :func:`package_config_dir`.
    """
    return package_config_dir() / "paper.yaml"


def _mapping(value: object, where: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"{where} must be a mapping, got {type(value).__name__}")
    return value


def _check_keys(section: dict, allowed: tuple[str, ...], where: str) -> None:
    for key in section:
        if key not in allowed:
            raise ConfigError(f"{where}.{key} is not a known key: allowed {', '.join(allowed)}")


def _velocity_amplitude(value: object, where: str) -> float | str:
    if value == SELF_CONSISTENT:
        return SELF_CONSISTENT
    return LIMITS["velocity_amplitude"].check(value, where)


def read_yaml(path: str | Path) -> object:
    """Parse a YAML file.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    object
        The parsed document.

    Raises
    ------
    ConfigError
        The file is missing, a directory, unreadable or not valid YAML (the line and column named).
    """
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config file {str(path)!r} does not exist")
    if path.is_dir():
        raise ConfigError(f"config file {str(path)!r} is a directory, not a YAML file")
    try:
        text = path.read_text(encoding="utf-8")
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"config file {str(path)!r} is not valid YAML{where}: {problem}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file {str(path)!r} cannot be read: {exc}") from None


def ros_parameters(data: dict) -> dict | None:
    """The merged ``ros__parameters`` sections of a ROS 2 params file (``/**`` first, then per-node sections).

    Parameters
    ----------
    data : dict
        The parsed YAML document.

    Returns
    -------
    dict or None
        None when the document is not a ROS 2 params file.
    """
    sections = [(k, v) for k, v in data.items() if isinstance(v, dict) and "ros__parameters" in v]
    if not sections:
        return None
    sections.sort(key=lambda kv: kv[0] != "/**")
    merged: dict = {}
    for _, v in sections:
        merged.update(_mapping(v["ros__parameters"], "ros__parameters"))
    return merged


_SCALARS = (bool, int, float, str)


def _check_parameter_value(value: object, where: str) -> None:
    """A value rcl's params-file parser takes: a scalar, or a list of scalars of one type."""
    if isinstance(value, _SCALARS):
        return
    if isinstance(value, list):
        kinds = {type(v) for v in value}
        if not all(isinstance(v, _SCALARS) for v in value) or len(kinds) > 1:
            raise ConfigError(f"{where} = {value!r}: a list must hold values of one type (all strings, all "
                              "doubles, all integers or all booleans)")
        return
    if value is None:
        raise ConfigError(f"{where} has no value")
    raise ConfigError(f"{where} = {value!r} is not a parameter value (a number, a string, a boolean or a list)")


def _parameters_section(section: object, where: str, out: dict) -> None:
    if not isinstance(section, dict):
        raise ConfigError(f"{where} must be a mapping of parameter names to values")
    for key, value in section.items():
        name = f"{where}.{key}"
        if isinstance(value, dict):  # a namespaced parameter: a.b
            _parameters_section(value, name, out)
        else:
            _check_parameter_value(value, name)
            out[name.split(".ros__parameters.", 1)[1]] = value


def read_ros_params_file(path: str | Path) -> dict[str, dict]:
    """A ROS 2 params file, checked the way rcl's parser will read it, before rcl does.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    dict
        Node name (or wildcard, ``/**``) -> its parameters (namespaced ones as ``a.b``).

    Raises
    ------
    ConfigError
        One line naming the file and what is wrong: not YAML, not a mapping, a node section
        without ``ros__parameters``, a value rcl cannot take.
    """
    data = read_yaml(path)
    source = str(path)
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"params file {source!r} must map node names to sections, e.g. "
                          "'/**: {ros__parameters: {kp: 0.5}}'")
    out: dict[str, dict] = {}

    def node_section(name: str, section: object) -> None:
        if not isinstance(section, dict):
            raise ConfigError(f"params file {source!r}: {name} must be a mapping holding ros__parameters")
        if "ros__parameters" in section:
            params: dict = {}
            _parameters_section(section["ros__parameters"], f"{name}.ros__parameters", params)
            out.setdefault(name, {}).update(params)
            return
        nested = {k: v for k, v in section.items() if isinstance(v, dict)}
        if not nested or len(nested) != len(section):
            raise ConfigError(f"params file {source!r}: {name} has no ros__parameters section (write "
                              f"'{name}: {{ros__parameters: {{...}}}}')")
        for child, value in nested.items():  # a namespace: /ns: {node: {ros__parameters: ...}}
            node_section(f"{name.rstrip('/')}/{child}", value)

    for name, section in data.items():
        try:
            node_section(str(name), section)
        except ConfigError as exc:
            text = str(exc)
            raise ConfigError(text if text.startswith("params file") else f"params file {source!r}: {text}") from None
    return out


def load_config(path: str | Path | None = None) -> Config:
    """Load and validate a configuration.

    Parameters
    ----------
    path : path-like, optional
        The analysis layout (``config/paper.yaml``) or a ROS 2 params file; None is the package's
        ``config/paper.yaml``.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        A missing or malformed file, an unknown key, a missing required key.
    ParameterError
        A value out of its range (the message names the key, the value and what is allowed).
    """
    path = default_config_path() if path is None else Path(path)
    data = read_yaml(path)
    source = str(path)
    if not isinstance(data, dict):
        raise ConfigError(f"config file {source!r} must hold a mapping at the top level")
    ros = ros_parameters(data)
    if ros is not None:
        return _from_ros_parameters(ros, source, Path(path).stem)
    _check_keys(data, ("disk", "initial", "control", "describing_function", "run", "points"), "config")
    disk_s = _mapping(data.get("disk"), "disk")
    _check_keys(disk_s, ("inertia", "viscous_damping", "coulomb_friction", "static_friction"), "disk")
    for key in ("inertia", "viscous_damping", "coulomb_friction"):
        if key not in disk_s:
            raise ConfigError(f"disk.{key} is missing in {source!r}: it is required (SI units)")
    disk = DiskParameters(*(_value(disk_s, key, f"disk.{key}", key) for key in
                            ("inertia", "viscous_damping", "coulomb_friction")),
                          _value(disk_s, "static_friction", "disk.static_friction", "static_friction")
                          if "static_friction" in disk_s else None)
    init_s = _mapping(data.get("initial"), "initial")
    _check_keys(init_s, ("position", "velocity"), "initial")
    initial = InitialState(_value(init_s, "position", "initial.position", "initial_position", 0.0),
                           _value(init_s, "velocity", "initial.velocity", "initial_velocity", 0.0))
    ctrl_s = _mapping(data.get("control"), "control")
    _check_keys(ctrl_s, ("setpoint", "max_effort", "kd", "input_delay", "position_quantum"), "control")
    setpoint = _value(ctrl_s, "setpoint", "control.setpoint", "setpoint", 0.0)
    max_effort = _value(ctrl_s, "max_effort", "control.max_effort", "max_effort", math.inf)
    loop = {key: _value(ctrl_s, key, f"control.{key}", key, 0.0) for key in ("kd", "input_delay", "position_quantum")}
    df_s = _mapping(data.get("describing_function"), "describing_function")
    _check_keys(df_s, ("velocity_amplitude",), "describing_function")
    velocity_amplitude = _velocity_amplitude(df_s.get("velocity_amplitude", TABLE1_VELOCITY_AMPLITUDE),
                                             "describing_function.velocity_amplitude")
    run_s = _mapping(data.get("run"), "run")
    _check_keys(run_s, ("duration",), "run")
    duration = _value(run_s, "duration", "run.duration", "duration", 5.0)
    points: dict[str, Point] = {}
    for name, spec in _mapping(data.get("points"), "points").items():
        spec = _mapping(spec, f"points.{name}")
        _check_keys(spec, ("sample_period", "kp"), f"points.{name}")
        for key in ("sample_period", "kp"):
            if key not in spec:
                raise ConfigError(f"points.{name}.{key} is missing in {source!r}: it is required")
        points[str(name)] = Point(str(name), _value(spec, "sample_period", f"points.{name}.sample_period",
                                                    "sample_period"),
                                  _value(spec, "kp", f"points.{name}.kp", "kp"))
    return Config(disk, initial, points, setpoint, max_effort, velocity_amplitude, duration, source, **loop)


def _value(section: dict, key: str, where: str, limit: str, default: float | None = None) -> float:
    """A number of the analysis layout within the quantity's :data:`LIMITS` (ints welcome, booleans not)."""
    return LIMITS[limit].check(section.get(key, default), where)


def _from_ros_parameters(p: dict, source: str, name: str) -> Config:
    def get(key: str, default: float | None = None) -> float:
        """The nodes' rule: a double written as a double (``kp: 1`` is an integer parameter for rcl)."""
        if key not in p:
            if default is None:
                raise ConfigError(f"{key} is missing in {source!r}: it is required")
            return default
        return check_double(key, p[key], LIMITS[key])

    fs = p.get("static_friction", STATIC_FRICTION_UNSET)
    if fs != STATIC_FRICTION_UNSET:  # -1.0 (the nodes' default): fS = fC
        fs = check_double("static_friction", fs, LIMITS["static_friction"])
    disk = DiskParameters(get("inertia"), get("viscous_damping"), get("coulomb_friction"),
                          None if fs == STATIC_FRICTION_UNSET else fs)
    initial = InitialState(get("initial_position", 0.0), get("initial_velocity", 0.0))
    points = {}
    if "sample_period" in p or "kp" in p:
        points[name] = Point(name, get("sample_period"), get("kp"))
    max_effort = get("max_effort", math.inf)
    va = p.get("velocity_amplitude", TABLE1_VELOCITY_AMPLITUDE)
    return Config(disk, initial, points, get("setpoint", 0.0), max_effort,
                  _velocity_amplitude(va, "velocity_amplitude"), 5.0, source, get("kd", 0.0), get("input_delay", 0.0),
                  get("position_quantum", 0.0))
