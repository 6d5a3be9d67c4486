"""Parameter specifications of the ROS 2 nodes (docs/design.md, "Parameters") -- pure, no rclpy.

One table describes every node parameter, recording ones included: type,
default, description, allowed range and whether it is read-only.  The rclpy
wrappers turn a :class:`Spec` into a ``ParameterDescriptor``
(``FloatingPointRange`` / ``IntegerRange``, so tools show the ranges) and use
:func:`validate` at start-up (the one-line error) and in the on-set-parameters
callback (the reason of a refused change; rclpy's own range check answers first
for a number out of its range, naming the parameter, the range and the value).  Names and point
A defaults agree with ``config/sdfric.yaml`` and with
:mod:`sdfric_ros.core.config` (which reads the same YAML for the CLI).

>>> validate(SPECS["kp"], -1.0)
'kp = -1 is out of range: allowed 0 <= kp <= 1e+06 (finite)'
>>> validate(SPECS["time_mode"], "fast")
"time_mode = 'fast' is not allowed: allowed sim, realtime"
>>> validate(SPECS["record_topics"], ["/joint_states", 3])
"record_topics = ['/joint_states', 3] has the wrong type: expected a list of strings; allowed a list of topic names"
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

from sdfric_ros.bags.interfaces import TOPIC_TYPES
from sdfric_ros.bags.records import COMPRESSIONS
from sdfric_ros.bags.writer import DEFAULT_CACHE_SIZE, MIN_SPLIT_SIZE
from sdfric_ros.core.contracts import TABLE1_VELOCITY_AMPLITUDE
from sdfric_ros.core.errors import ParameterError
from sdfric_ros.core.parameters import LIMITS, Limit, check_double, describe_range, shown

__all__ = ["TIME_MODES", "Spec", "SPECS", "PLANT", "CONTROLLER", "MONITOR", "RECORDING", "RECORDER",
           "DEFAULT_RECORD_TOPICS", "NODES", "specs_for", "validate", "node_names", "check_params_file"]

TIME_MODES = ("sim", "realtime")
#: The topics a recording monitor records by default.
DEFAULT_RECORD_TOPICS = tuple(t for t in TOPIC_TYPES if t != "/clock")


@dataclass(frozen=True)
class Spec:
    """One parameter: ``kind`` is ``float``, ``int``, ``str``, ``bool`` or ``list`` (of strings)."""

    name: str
    kind: type
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    allow_inf: bool = False
    read_only: bool = False
    choices: tuple[str, ...] | None = None
    empty_ok: bool = False  #: a string that may be empty

    def allowed(self) -> str:
        """Human-readable allowed values (used in every error message)."""
        if self.kind is bool:
            return "true or false"
        if self.kind is list:
            return "a list of topic names"
        if self.kind is str:
            if self.choices:
                return ", ".join(self.choices)
            return "a comma-separated list of node names (may be empty)" if self.empty_ok else "a non-empty string"
        if self.kind is int:
            return f"integer {self.low:g} <= {self.name} <= {self.high:g}"
        return describe_range(self.name, low=self.low, high=self.high, low_open=self.low_open,
                              allow_inf=self.allow_inf)


def _f(name: str, default: float, description: str, low: float | None = None, high: float | None = None,
       **kw) -> Spec:
    """A double parameter; a physical quantity takes its range from :data:`sdfric_ros.core.parameters.LIMITS`."""
    limit = LIMITS.get(name)
    if limit is not None:
        low, high, kw = limit.low, limit.high, {**kw, "low_open": limit.low_open, "allow_inf": limit.allow_inf}
    return Spec(name, float, float(default), description, low, high, **kw)


_ALL = [
    # the disk (plant integrates it; monitor computes the theory from it)
    _f("inertia", 7.58e-5, "disk inertia m [kg m^2]"),
    _f("viscous_damping", 1e-4, "viscous damping b [N m s]"),
    _f("coulomb_friction", 1.05e-2, "Coulomb friction torque fC [N m]"),
    _f("initial_position", 0.4, "initial angle x0 [rad] (also the start after ~/reset)"),
    _f("initial_velocity", 0.0, "initial angular velocity v0 [rad/s]"),
    Spec("static_friction", float, -1.0, "static (breakaway) friction fS [N m]: at zero velocity the disk sticks "
         "while |u| <= fS (-1: equal to coulomb_friction; else >= coulomb_friction)", -1.0, 1e3),
    _f("input_delay", 0.0, "the drive's input delay d [s]: a command acts d after its sample (sim: exactly at "
       "t_j + d; realtime: d after it arrived, on top of the loop's own delay)", read_only=True),
    _f("position_quantum", 0.0, "encoder step q [rad]: the position published is q floor(x/q + 1/2) (0: exact)",
       read_only=True),
    # the controller
    _f("sample_period", 2e-3, "sampling period tau [s] (sim mode: the lockstep step)", read_only=True),
    _f("kp", 0.5, "proportional gain kp [N m/rad]"),
    _f("kd", 0.0, "derivative gain kd [N m s/rad]: u = -kp (x - x_d) - kd (x_j - x_{j-1}) / tau (0: the P law)"),
    _f("setpoint", 0.0, "desired angle x_d [rad]"),
    _f("max_effort", math.inf, "torque clamp |u| <= max_effort [N m] (.inf: none)"),
    # common
    Spec("joint_name", str, "disk_joint", "joint to drive / observe in a multi-joint JointState",
         read_only=True),
    Spec("time_mode", str, "sim", "sim: /clock from the plant, deterministic lockstep; realtime: wall clock",
         read_only=True, choices=TIME_MODES),
    _f("diagnostic_period", 0.25, "period of /diagnostics messages [s] (steady clock)", 0.0, 60.0,
       low_open=True, read_only=True),
    # controller only
    Spec("autostart", bool, True, "configure and activate at start (false: a managed lifecycle node that waits, "
         "unconfigured, for its transitions)", read_only=True),
    # plant only
    _f("publish_period", 0.5e-3, "realtime mode: period of /joint_states [s]", 0.0, 10.0, low_open=True,
       read_only=True),
    _f("command_timeout", 0.1, "watchdog: no command for this long [s] -> torque 0 (wall time)", 0.0, 3600.0,
       low_open=True),
    _f("sim_duration", 0.0, "sim mode: stop stepping at this simulated time [s] (0: run for ever)", 0.0, 1e9,
       read_only=True),
    Spec("wait_for_nodes", str, "controller, monitor", "sim mode: before sample 0, wait until these nodes "
         "(comma-separated names) have announced their /joint_states readers and all of them are matched",
         read_only=True, empty_ok=True),
    Spec("min_subscribers", int, 0, "sim mode: /joint_states readers to wait for before sample 0 besides those of "
         "wait_for_nodes (a recorder, a test's collector)", low=0, high=100, read_only=True),
    _f("clock_period", 0.1, "sim mode: publish /clock when this much simulated time passed [s] (0: every sample)",
       0.0, 60.0, read_only=True),
    _f("position_noise", 0.0, "Gaussian noise std [rad] added to the published position before quantization "
       "(emulates a real encoder; 0: none)", read_only=True),
    Spec("noise_seed", int, 0, "seed of position_noise (the same sequence as sdfric simulate's)", low=0,
         high=2**31 - 1, read_only=True),
    _f("position_limit", 1e6, "divergence guard: |x| beyond this [rad] turns the torque off (ERROR) until "
       "~/reset", 0.0, math.inf, low_open=True, allow_inf=True),
    _f("velocity_limit", 1e6, "divergence guard: |v| beyond this [rad/s] turns the torque off (ERROR) until "
       "~/reset", 0.0, math.inf, low_open=True, allow_inf=True),
    Spec("plant_node", str, "/plant", "the plant whose measured loop delay the theory uses in realtime mode (its "
         "diagnostics); empty: the configured input_delay", read_only=True, empty_ok=True),
    _f("resend_period", 0.05, "sim mode: re-publish the waiting state after this long without a command [s]",
       0.0, 60.0, low_open=True, read_only=True),
    # monitor only
    _f("velocity_amplitude", TABLE1_VELOCITY_AMPLITUDE,
       "describing-function velocity amplitude V [rad/s] (Table 1)"),
    _f("hysteresis", 0.0, "envelope estimator: reversal hysteresis [rad] (0: automatic, 8 sigma-hat or 3 encoder "
       "counts)", 0.0, 1e3, read_only=True),
    _f("noise", -1.0, "envelope estimator: position noise sigma [rad] (-1: estimated from the data; 0: noise-free)",
       -1.0, 1e3, read_only=True),
    Spec("controller_node", str, "/controller", "the controller whose kp, setpoint and sample_period the theory "
         "follows (its diagnostics); empty: the monitor's own values", read_only=True, empty_ok=True),
    _f("rest_time", 0.05, "envelope estimator: standstill this long counts as rest (a slow disk's: also two of "
       "its half-cycles) [s]", 0.0, 1e6, low_open=True,
       read_only=True),
    # recording (monitor, standalone recorder); read-only: a bag is configured once
    Spec("record", bool, False, "record record_topics into a new rosbag2 MCAP bag under bag_dir", read_only=True),
    Spec("bag_dir", str, "bags", "parent folder of the bags; each run makes a new timestamped bag, never "
         "overwritten", read_only=True),
    Spec("record_topics", list, list(DEFAULT_RECORD_TOPICS), "topics to record (serialized, as received)",
         read_only=True),
    Spec("compression", str, "zstd", "MCAP chunk compression", read_only=True, choices=COMPRESSIONS),
    Spec("chunk_size", int, 1024 * 1024, "uncompressed bytes per MCAP chunk [bytes]", low=1024, high=1 << 30,
         read_only=True),
    _f("flush_period", 1.0, "the open chunk is written at least this often [s]; at most this much is lost on "
       "SIGKILL", 0.01, 3600.0, read_only=True),
    Spec("max_bag_size", int, 0, "split the bag into a new file once the open one reached this many bytes "
         f"(0: never; rosbag2's minimum {MIN_SPLIT_SIZE})", low=0, high=1 << 50, read_only=True),
    _f("max_bag_duration", 0.0, "split the bag into a new file once the open one spans this long [s] "
       "(0: never)", 0.0, 1e9, read_only=True),
    Spec("max_cache_size", int, DEFAULT_CACHE_SIZE, "at most this many message bytes wait for the disk; more "
         "are dropped and counted (messages_lost)", low=1024, high=1 << 40, read_only=True),
]
SPECS: dict[str, Spec] = {s.name: s for s in _ALL}

RECORDER = ("bag_dir", "record_topics", "compression", "chunk_size", "flush_period", "max_bag_size",
            "max_bag_duration", "max_cache_size")
RECORDING = ("record", *RECORDER)
PLANT = ("inertia", "viscous_damping", "coulomb_friction", "static_friction", "initial_position", "initial_velocity",
         "joint_name", "time_mode", "sample_period", "input_delay", "position_quantum", "position_noise", "noise_seed",
         "position_limit", "velocity_limit", "publish_period", "command_timeout", "sim_duration",
         "wait_for_nodes", "min_subscribers", "clock_period", "resend_period", "diagnostic_period")
CONTROLLER = ("joint_name", "time_mode", "sample_period", "kp", "kd", "setpoint", "max_effort", "diagnostic_period",
              "autostart")
MONITOR = ("joint_name", "time_mode", "inertia", "viscous_damping", "coulomb_friction", "static_friction",
           "initial_position", "sample_period", "kp", "kd", "setpoint", "max_effort", "input_delay", "position_quantum",
           "velocity_amplitude", "hysteresis", "noise", "rest_time", "controller_node", "plant_node",
           "diagnostic_period", *RECORDING)


def specs_for(names: Iterable[str]) -> list[Spec]:
    """The specs of one node, in declaration order."""
    return [SPECS[n] for n in names]


def validate(spec: Spec, value: object) -> str | None:
    """None if ``value`` is allowed for ``spec``, else a one-line reason naming it and the range."""
    if spec.kind is float:
        try:  # the CLI's config loader applies the same rule to the same files (core.parameters)
            check_double(spec.name, value, Limit(spec.low, spec.high, spec.low_open, spec.allow_inf))
        except ParameterError as exc:
            return str(exc)
        if spec.name == "static_friction" and -1.0 < value < 0.0:
            return (f"static_friction = {value:g} is out of range: allowed -1 (equal to coulomb_friction) or "
                    "static_friction >= coulomb_friction")
        return None
    if spec.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return f"{spec.name} = {shown(value)} has the wrong type: expected an integer; allowed {spec.allowed()}"
        if not spec.low <= value <= spec.high:
            return f"{spec.name} = {value} is out of range: allowed {spec.allowed()}"
        if spec.name == "max_bag_size" and 0 < value < MIN_SPLIT_SIZE:
            return f"max_bag_size = {value} is below rosbag2's minimum: allowed 0 (no splitting) or >= {MIN_SPLIT_SIZE}"
        return None
    if spec.kind is bool:
        return None if isinstance(value, bool) else \
            f"{spec.name} = {shown(value)} has the wrong type: expected a boolean; allowed {spec.allowed()}"
    if spec.kind is list:
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) and v.strip() for v in value):
            return f"{spec.name} = {shown(value)} has the wrong type: expected a list of strings; allowed " \
                   f"{spec.allowed()}"
        return None
    if not isinstance(value, str):
        return f"{spec.name} = {shown(value)} has the wrong type: expected a string; allowed {spec.allowed()}"
    if spec.choices is not None and value not in spec.choices:
        return f"{spec.name} = {shown(value)} is not allowed: allowed {spec.allowed()}"
    if not value.strip() and not spec.empty_ok:
        return f"{spec.name} is empty: allowed {spec.allowed()}"
    return None


def node_names(text: str) -> list[str]:
    """The fully qualified node names of a comma-separated list (``wait_for_nodes``).

    >>> node_names("controller, /ns/monitor,"), node_names("")
    (['/controller', '/ns/monitor'], [])
    """
    return ["/" + n.strip().lstrip("/") for n in text.split(",") if n.strip()]


NODES = {"plant": PLANT, "controller": CONTROLLER, "monitor": MONITOR}


def check_params_file(path: str, nodes: dict[str, tuple[str, ...]] = NODES) -> None:
    """The values a params file gives each node, validated as the node will (before any node starts).

    Parameters
    ----------
    path : str
        A ROS 2 params file.
    nodes : dict
        Node name -> the parameters it declares (default: plant, controller, monitor).

    Raises
    ------
    ConfigError
        The file cannot be read the way rcl reads it.
    ParameterError
        The first value a node would refuse, named with the node, as the node would say it.
    """
    from sdfric_ros.core.config import read_ros_params_file
    sections = read_ros_params_file(path)
    for node, names in nodes.items():
        given: dict = {}
        for pattern in ("/**", f"/{node}", node):  # rcl: the wildcard first, the node's own section after
            given.update(sections.get(pattern, {}))
        for name in names:
            if name in given:
                reason = validate(SPECS[name], given[name])
                if reason is not None:
                    raise ParameterError(f"params file {path!r}: {node}: parameter {reason}")
