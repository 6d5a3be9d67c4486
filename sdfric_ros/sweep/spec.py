"""The sweep specification: grid axes, random variables with distributions, draws, duration, seed.

A spec is a YAML mapping (see ``config/sweep_robust.yaml`` and README, "Sweeps")::

    config: paper.yaml            # disk and loop defaults (relative to this file; default: the paper's)
    point: A                      # nominal sample_period and kp when they are not swept (default: the first)
    duration: 3.0                 # simulated seconds per draw
    draws: 100                    # Monte-Carlo draws per grid cell (1 without random variables)
    seed: 1
    axes:                         # the grid, in this order (the Zarr dimensions)
      sample_period: {log: [2.0e-4, 5.0e-3], n: 100}
      kp: {linear: [0.02, 2.0], n: 100}
    random:                       # drawn independently for every draw of every cell
      coulomb_friction: {normal: {rel_std: 0.1}}            # mean: the config's value
      delay_ratio: {uniform: {low: 0.3, high: 0.7}}         # input_delay / sample_period
    fixed:                        # values that override the config
      viscous_damping: 1.0e-4

Grids are ``linear: [low, high]`` or ``log: [low, high]`` with ``n`` points, or ``values: [...]``;
distributions ``uniform: {low, high}``, ``log_uniform: {low, high}``, ``normal: {mean, std | rel_std}``
(mean defaults to the nominal value; draws outside the parameter's allowed range are drawn again, so the
normal is truncated there).  ``delay_ratio`` is the input delay in sample periods (``input_delay =
delay_ratio * sample_period`` per draw), the alternative to ``input_delay``.  Without a given
``static_friction`` the breakaway torque follows each drawn fC (fS = fC, or the config's fS/fC ratio).

Every bad value is a :class:`SpecError` naming the key, the value and what is allowed (one line).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sdfric_ros.core.config import Config, load_config, package_config_dir, read_yaml
from sdfric_ros.core.errors import ConfigError, ParameterError
from sdfric_ros.core.parameters import LIMITS, Limit

__all__ = ["SpecError", "PARAMETERS", "DISTRIBUTIONS", "Axis", "RandomVariable", "SweepSpec", "load_spec",
           "spec_from_mapping", "MAX_AXIS_POINTS", "MAX_DRAWS", "DEFAULT_BLOCK_INTERVALS"]

#: The parameters a spec can sweep, draw or fix (SI units, the config's names).
PARAMETERS = ("inertia", "viscous_damping", "coulomb_friction", "static_friction", "sample_period", "kp", "kd",
              "input_delay", "delay_ratio", "position_quantum", "initial_position", "initial_velocity", "setpoint",
              "max_effort")
DISTRIBUTIONS = ("uniform", "log_uniform", "normal")
MAX_AXIS_POINTS = 100_000
MAX_DRAWS = 1_000_000
#: Sampling intervals a block is sized for (counted as if every run lasted the whole duration; runs that come
#: to rest early make a block cheaper): about 0.1-1 s of work, against 1 ms of Dask and 10 ms of Zarr per block.
DEFAULT_BLOCK_INTERVALS = 1e8
_KEYS = ("config", "point", "duration", "draws", "seed", "axes", "random", "fixed", "block_intervals")
_DELAY_RATIO = Limit(0.0, 100.0)  # d/tau, as loop_stability.MAX_DELAY_RATIO


class SpecError(ConfigError):
    """A sweep spec that cannot be run (exit 2, one line naming the key and what is allowed)."""


def _limit(name: str):
    return _DELAY_RATIO if name == "delay_ratio" else LIMITS[name]


def _yaml_float(value: object) -> object:
    """YAML 1.1 reads ``2.0e6`` (no exponent sign) as a string: take such a string as the number it spells."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _number(value: object, where: str, name: str) -> float:
    value = _yaml_float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{where} = {value!r} is not a number: allowed {_limit(name).describe(name)}")
    try:
        return _limit(name).check(float(value), where)
    except ParameterError as exc:
        raise SpecError(str(exc)) from None


def _mapping(value: object, where: str, allowed: tuple[str, ...] | None = None) -> dict:
    if not isinstance(value, dict):
        raise SpecError(f"{where} is {type(value).__name__}: expected a mapping")
    if allowed is not None:
        for key in value:
            if key not in allowed:
                raise SpecError(f"{where}.{key} is not a known key: allowed {', '.join(allowed)}")
    return value


def _parameter(name: object, where: str) -> str:
    if name not in PARAMETERS:
        raise SpecError(f"{where} {name!r} is not a sweepable parameter: allowed {', '.join(PARAMETERS)}")
    return str(name)


def _count(value: object, where: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise SpecError(f"{where} = {value!r} is out of range: allowed an integer {low}..{high}")
    return value


@dataclass(frozen=True)
class Axis:
    """One grid axis: a parameter and its values (strictly increasing)."""

    name: str
    values: tuple[float, ...]
    scale: str = "linear"  #: linear, log or values

    @property
    def array(self) -> np.ndarray:
        return np.asarray(self.values, dtype=float)


def _axis(name: str, raw: object) -> Axis:
    where = f"axes.{name}"
    body = _mapping(raw, where, ("linear", "log", "values", "n"))
    kinds = [k for k in ("linear", "log", "values") if k in body]
    if len(kinds) != 1:
        raise SpecError(f"{where} needs exactly one of linear: [low, high], log: [low, high], values: [...]")
    kind = kinds[0]
    if kind == "values":
        if "n" in body:
            raise SpecError(f"{where}.n is not allowed with values (the list is the grid)")
        raw_values = body["values"]
        if not isinstance(raw_values, list) or not 1 <= len(raw_values) <= MAX_AXIS_POINTS:
            raise SpecError(f"{where}.values must be a list of 1..{MAX_AXIS_POINTS} numbers")
        values = [_number(v, f"{where}.values[{k}]", name) for k, v in enumerate(raw_values)]
    else:
        ends = body[kind]
        if not isinstance(ends, list) or len(ends) != 2:
            raise SpecError(f"{where}.{kind} = {ends!r} must be [low, high]")
        low, high = (_number(v, f"{where}.{kind}[{k}]", name) for k, v in enumerate(ends))
        n = _count(body.get("n"), f"{where}.n", 1, MAX_AXIS_POINTS)
        if kind == "log" and low <= 0.0:
            raise SpecError(f"{where}.log[0] = {low:g} must be > 0 on a log axis")
        if n > 1 and not high > low:
            raise SpecError(f"{where}.{kind} = [{low:g}, {high:g}]: high must be above low")
        values = (np.geomspace(low, high, n) if kind == "log" else np.linspace(low, high, n)).tolist()
    if any(b <= a for a, b in zip(values, values[1:])):
        raise SpecError(f"{where} values must be strictly increasing")
    return Axis(name, tuple(float(v) for v in values), kind)


@dataclass(frozen=True)
class RandomVariable:
    """A parameter drawn per draw: ``uniform(low, high)``, ``log_uniform(low, high)`` or ``normal(mean, std)``."""

    name: str
    distribution: str
    a: float  #: low, or the mean
    b: float  #: high, or the standard deviation

    def draw(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        """Draws of ``shape``; values outside the parameter's allowed range are drawn again (truncation)."""
        out = self._raw(rng, shape)
        limit = _limit(self.name)
        for _ in range(1000):
            bad = ~((out >= limit.low) & (out <= limit.high))
            if limit.low_open:
                bad |= out <= limit.low
            if not bad.any():
                return out
            out[bad] = self._raw(rng, (int(bad.sum()),))
        raise SpecError(f"random.{self.name}: the distribution lies almost entirely outside "
                        f"{limit.describe(self.name)}")

    def _raw(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        if self.distribution == "uniform":
            return rng.uniform(self.a, self.b, shape)
        if self.distribution == "log_uniform":
            return np.exp(rng.uniform(math.log(self.a), math.log(self.b), shape))
        return rng.normal(self.a, self.b, shape)


def _random(name: str, raw: object, nominal: float) -> RandomVariable:
    where = f"random.{name}"
    body = _mapping(raw, where, DISTRIBUTIONS)
    if len(body) != 1:
        raise SpecError(f"{where} needs exactly one distribution: allowed {', '.join(DISTRIBUTIONS)}")
    (kind, params), = body.items()
    where = f"{where}.{kind}"
    if kind == "normal":
        p = _mapping(params, where, ("mean", "std", "rel_std"))
        mean = _number(p["mean"], f"{where}.mean", name) if "mean" in p else nominal
        if ("std" in p) == ("rel_std" in p):
            raise SpecError(f"{where} needs exactly one of std, rel_std")
        key = "std" if "std" in p else "rel_std"
        spread = _yaml_float(p[key])
        if isinstance(spread, bool) or not isinstance(spread, (int, float)) or not 0.0 <= spread < math.inf:
            raise SpecError(f"{where}.{key} = {spread!r} is out of range: allowed a number >= 0 (finite)")
        std = float(spread) * (abs(mean) if key == "rel_std" else 1.0)
        return RandomVariable(name, kind, mean, std)
    p = _mapping(params, where, ("low", "high"))
    if "low" not in p or "high" not in p:
        raise SpecError(f"{where} needs low and high")
    low, high = _number(p["low"], f"{where}.low", name), _number(p["high"], f"{where}.high", name)
    if not high >= low:
        raise SpecError(f"{where}: high = {high:g} is below low = {low:g}")
    if kind == "log_uniform" and low <= 0.0:
        raise SpecError(f"{where}.low = {low:g} must be > 0 for log_uniform")
    return RandomVariable(name, kind, low, high)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the axes, the random variables, the nominal values of everything else."""

    axes: tuple[Axis, ...]
    random: tuple[RandomVariable, ...]
    nominal: dict[str, float]  #: every parameter's value where it is neither swept nor drawn
    duration: float
    draws: int
    seed: int
    block_intervals: float  #: target sampling intervals per block (Dask task)
    config: Config = field(compare=False, repr=False)
    source: dict[str, Any] = field(compare=False, repr=False, default_factory=dict)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    def canonical(self) -> dict[str, Any]:
        """Everything that decides the result, as plain JSON data (what a resumed store must match)."""
        return {"axes": [[a.name, list(a.values)] for a in self.axes],  # in order: the dimensions
                "random": {r.name: [r.distribution, r.a, r.b] for r in self.random},
                "nominal": self.nominal, "duration": self.duration, "draws": self.draws, "seed": self.seed,
                "block_intervals": self.block_intervals}

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.canonical(), sort_keys=True).encode()).hexdigest()[:16]


def _nominal(config: Config, point_name: object) -> dict[str, float]:
    if point_name is None:
        if not config.points:
            raise SpecError(f"{config.source} has no points: give sample_period and kp in axes, random or fixed")
        point = next(iter(config.points.values()))
    else:
        try:
            point = config.point(str(point_name))
        except ConfigError as exc:
            raise SpecError(str(exc)) from None
    disk = config.disk
    return {"inertia": disk.inertia, "viscous_damping": disk.viscous_damping,
            "coulomb_friction": disk.coulomb_friction, "sample_period": point.sample_period, "kp": point.kp,
            "kd": config.kd, "input_delay": config.input_delay, "position_quantum": config.position_quantum,
            "initial_position": config.initial.position, "initial_velocity": config.initial.velocity,
            "setpoint": config.setpoint, "max_effort": config.max_effort,
            "stiction_ratio": disk.static_friction / disk.coulomb_friction if disk.coulomb_friction > 0 else 1.0}


def spec_from_mapping(data: object, base: Path | None = None) -> SweepSpec:
    """A :class:`SweepSpec` from parsed YAML (``base``: the directory a relative ``config`` is read from)."""
    data = _mapping(data, "spec", _KEYS)
    config_path = data.get("config")
    if config_path is not None and not isinstance(config_path, str):
        raise SpecError(f"config = {config_path!r} must be a file name")
    if config_path is not None and not Path(config_path).is_absolute():
        for root in ([base] if base is not None else []) + [package_config_dir()]:
            if (root / config_path).exists():  # beside the spec, else the package's config/
                config_path = str(root / config_path)
                break
    config = load_config(config_path)
    nominal = _nominal(config, data.get("point"))
    duration = _number(data.get("duration", 3.0), "duration", "duration")
    seed = _count(data.get("seed", 0), "seed", 0, 2**63 - 1)
    axes_raw = _mapping(data.get("axes"), "axes") if "axes" in data else {}
    if not axes_raw:
        raise SpecError("axes is empty: give at least one grid axis, e.g. kp: {linear: [0.1, 1.0], n: 10}")
    axes = tuple(_axis(_parameter(k, "axes:"), v) for k, v in axes_raw.items())
    random_raw = _mapping(data.get("random") or {}, "random")
    random = tuple(_random(_parameter(k, "random:"), v, nominal.get(k, 0.0)) for k, v in random_raw.items())
    draws = _count(data.get("draws", 1), "draws", 1, MAX_DRAWS)
    if not random and draws != 1:
        raise SpecError(f"draws = {draws} without random variables: allowed 1 (every draw would be the same)")
    for name, value in (_mapping(data.get("fixed") or {}, "fixed")).items():
        nominal[_parameter(name, "fixed:")] = _number(value, f"fixed.{name}", name)
    used = [a.name for a in axes] + [r.name for r in random]
    for name in set(used):
        if used.count(name) > 1 or (name in (data.get("fixed") or {})):
            raise SpecError(f"{name} is given more than once (axes, random, fixed): allowed once")
    named = set(used) | set(data.get("fixed") or {})
    if {"input_delay", "delay_ratio"} <= named:
        raise SpecError("input_delay and delay_ratio are both given: allowed one of them")
    block = _yaml_float(data.get("block_intervals", DEFAULT_BLOCK_INTERVALS))
    if isinstance(block, bool) or not isinstance(block, (int, float)) or not 1e3 <= block <= 1e12:
        raise SpecError(f"block_intervals = {block!r} is out of range: allowed 1e3..1e12 sampling intervals")
    return SweepSpec(axes, random, nominal, duration, draws, seed, float(block), config, dict(data))


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a spec file (:class:`SpecError` or :class:`ConfigError` on anything wrong)."""
    path = Path(path)
    return spec_from_mapping(read_yaml(path), path.parent)
