"""The base of the package's nodes: parameters from the spec table, validated; diagnostics; bad-message drops.

:class:`ParameterizedNode` declares the parameters listed for a node in
:mod:`sdfric_ros.ros.params` with a ``ParameterDescriptor`` each (description,
range, read-only), refuses a bad value at start with one line (exit 2, through
:func:`sdfric_ros.ros.runtime.run`) and a bad value at run time with the same
reason, and offers the one drop-count-and-warn path for incoming messages.
"""

from __future__ import annotations

import os
import time
from typing import Callable, Iterable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter

from sdfric_ros.bags.cdr import decode_command, decode_joint_state
from sdfric_ros.bags.joint_reader import JointReader
from sdfric_ros.core.config import read_ros_params_file
from sdfric_ros.core.diagnostics import to_text
from sdfric_ros.core.errors import InputError, UsageError
from sdfric_ros.ros.logic import DropCounter, Dropped, check_command, joint_values
from sdfric_ros.ros.params import Spec, specs_for, validate

__all__ = ["OK", "WARN", "ERROR", "StartupError", "descriptor", "ParameterizedNode", "status", "diagnostic_array",
           "split_arguments", "help_text", "startup_checks", "check_params_files"]

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

_TYPES = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
          str: ParameterType.PARAMETER_STRING, bool: ParameterType.PARAMETER_BOOL,
          list: ParameterType.PARAMETER_STRING_ARRAY}


class StartupError(InputError):
    """A node cannot start (bad parameter): one line, exit 2."""


def descriptor(spec: Spec) -> ParameterDescriptor:
    """The rclpy descriptor of a spec: type, description with the allowed values, range, read-only."""
    d = ParameterDescriptor(name=spec.name, type=_TYPES[spec.kind],
                            description=f"{spec.description}; allowed {spec.allowed()}", read_only=spec.read_only)
    if spec.kind is float:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high))]
    elif spec.kind is int:
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
    elif spec.kind is str and spec.choices:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    return d


class ParameterizedNode(Node):
    """A Node whose parameters come from the spec table, validated at start and on every change."""

    #: /joint_states subscriptions this node made (announced in its diagnostics: the plant's start-up waits
    #: for them, see :mod:`sdfric_ros.ros.plant`)
    joint_state_readers = 0

    def __init__(self, name: str, parameter_names: Sequence[str], **node_options) -> None:
        super().__init__(name, **node_options)
        self._specs = {s.name: s for s in specs_for(parameter_names)}
        overrides = getattr(self, "_parameter_overrides", {})
        for spec in self._specs.values():
            given = overrides.get(spec.name)
            if given is not None:
                value = given.value
                reason = validate(spec, list(value) if spec.kind is list and value is not None else value)
                if reason is not None:
                    raise StartupError(f"parameter {reason}")
            try:
                self.declare_parameter(spec.name, spec.default, descriptor(spec))
            except Exception as exc:  # the range check of rclpy itself: same message as ours
                raise StartupError(f"parameter {spec.name}: {exc}; allowed {spec.allowed()}") from None
        reason = self._cross_check({})
        if reason is not None:
            raise StartupError(f"parameter {reason}")
        self.add_on_set_parameters_callback(self._check_parameters)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._log_due: dict[str, float] = {}  # log_throttled: when each key may log again (time.monotonic)

    def _cross_check(self, changes: dict) -> str | None:
        """A rule between two parameters: static_friction (unless -1) >= coulomb_friction."""
        if "static_friction" not in self._specs or "coulomb_friction" not in self._specs:
            return None
        fs = changes.get("static_friction", self.p("static_friction"))
        fc = changes.get("coulomb_friction", self.p("coulomb_friction"))
        if isinstance(fs, float) and isinstance(fc, float) and fs >= 0.0 and fs < fc:
            return (f"static_friction = {fs:g} is below coulomb_friction = {fc:g}: allowed static_friction >= "
                    "coulomb_friction, or -1 (equal to it)")
        return None

    def log_throttled(self, severity: str, key: str, message: str | Callable[[], str], period: float) -> None:
        """Log ``message`` (``severity`` ``warn``/``error``...) at most once per ``period`` seconds per ``key``.

        rclpy's ``throttle_duration_sec`` finds its caller with :mod:`inspect` on every call, logged or
        not: 0.76 ms measured here, most of a 1 ms realtime tick that meets a stale state.  This checks the
        time first; a callable ``message`` is only formatted when it is logged.
        """
        now = time.monotonic()
        due = self._log_due.get(key)
        if due is not None and now < due:
            return
        self._log_due[key] = now + period
        getattr(self.get_logger(), severity)(message() if callable(message) else message)

    def close(self) -> None:
        """Called once before the node is destroyed (override to publish a last status)."""

    def command_readers(self) -> tuple[int, int]:
        """``(n, matched)``: the /effort_controller/commands readers this node must see from sample 0 on (a
        recorder's) and how many of them are matched to a publisher (override; the plant waits for them)."""
        return 0, 0

    def identity(self) -> list[tuple[str, object]]:
        """The first values of every status: who publishes it (node, pid) and the readers the plant's start-up
        waits for: its /joint_states readers, its command readers and how many of those are matched."""
        readers, matched = self.command_readers()
        return [("node", self.get_fully_qualified_name()), ("pid", os.getpid()),
                ("joint_state_readers", self.joint_state_readers), ("command_readers", readers),
                ("command_readers_matched", matched)]

    def p(self, name: str):
        """The current value of a declared parameter."""
        return self.get_parameter(name).value

    def joint_reading(self, data: bytes, reader: JointReader, drops: DropCounter
                      ) -> tuple[int, float, float | None, float | None] | None:
        """``(stamp ns, position, velocity, effort)`` of the reader's joint in a serialized JointState, or None:
        the message is counted and warned about.  (The nodes subscribe raw: :class:`JointReader` costs a
        tenth of an rclpy message object, and is the parser of ``sdfric analyze``.)"""
        try:
            try:
                reading = reader.read(data)
            except ValueError as exc:
                raise Dropped("malformed", str(exc)) from None
            names = decode_joint_state(data).name if reading.index < 0 else None  # for the message
            return (reading.stamp_ns, *joint_values(reading, reader.joint, names))
        except Dropped as exc:
            drops.add(exc.kind)
            self.log_throttled("warn", "dropped joint state", f"dropped joint state: {exc}", 1.0)
            return None

    def command_value(self, data: bytes, drops: DropCounter) -> float | None:
        """The torque of a serialized Float64MultiArray command, or None: the message is counted and warned
        about."""
        command = self.stamped_command(data, drops)
        return None if command is None else command[0]

    def stamped_command(self, data: bytes, drops: DropCounter) -> tuple[float, int | None] | None:
        """``(torque, state sample stamp [ns] or None)`` of a serialized command (see
        :data:`~sdfric_ros.bags.cdr.SAMPLE_STAMP_LABEL`), or None: counted and warned about."""
        try:
            try:
                values, stamp = decode_command(data)
            except ValueError as exc:
                raise Dropped("malformed", str(exc)) from None
            return check_command(values), stamp
        except Dropped as exc:
            drops.add(exc.kind)
            self.log_throttled("warn", "dropped command", f"dropped command: {exc}", 1.0)
            return None

    def _check_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            spec = self._specs.get(param.name)
            if spec is None:
                continue
            if spec.read_only:
                return SetParametersResult(successful=False, reason=f"{param.name} is read-only")
            reason = validate(spec, param.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        reason = self._cross_check({p.name: p.value for p in params})
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def apply_sim_time(self) -> None:
        """time_mode sim: follow the plant's /clock (use_sim_time); realtime: the wall clock."""
        self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, self.p("time_mode") == "sim")])


def status(name: str, hardware_id: str, level: bytes, message: str, values: Iterable[tuple[str, object]]
           ) -> DiagnosticStatus:
    """A DiagnosticStatus with the values as text (:func:`sdfric_ros.core.diagnostics.to_text`)."""
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=to_text(v)) for k, v in values])


def diagnostic_array(node: Node, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    """A DiagnosticArray of ``statuses`` stamped with the node's clock."""
    msg = DiagnosticArray(status=statuses)
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


#: ROS arguments that only work after ``--ros-args``.
_ROS_FLAGS = ("--params-file", "-p", "--param", "-r", "--remap", "--log-level", "-e", "--enclave",
              "--disable-rosout-logs", "--disable-stdout-logs", "--enable-rosout-logs", "--disable-external-lib-logs")


def split_arguments(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """``(user arguments, ROS arguments)`` of a command line (ROS ones: inside ``--ros-args ... [--]``)."""
    user, ros = [], []
    inside = False
    for token in argv[1:]:
        if token == "--ros-args":
            inside = True
        elif token == "--" and inside:
            inside = False
        elif inside:
            ros.append(token)
        else:
            user.append(token)
    return user, ros


def help_text(prog: str, parameter_names: Sequence[str]) -> str:
    """``<node> --help``: usage and every parameter with its type, default, allowed values and description."""
    lines = [f"usage: {prog} [--help] [--ros-args [--params-file FILE] [-p NAME:=VALUE] [-r FROM:=TO] ...]", "",
             "A node of sdfric_ros (ROS 2 Jazzy). Parameters (set them after --ros-args):", ""]
    for spec in specs_for(parameter_names):
        kind = {float: "double", int: "integer", str: "string", bool: "bool", list: "string array"}[spec.kind]
        flags = ", read-only" if spec.read_only else ""
        lines.append(f"  {spec.name} ({kind}, default {to_text(spec.default)!s}{flags})")
        lines.append(f"      {spec.description}; allowed {spec.allowed()}")
    lines += ["", f"example: {prog} --ros-args --params-file config/point_D.yaml -p kp:=0.3"]
    return "\n".join(lines)


def startup_checks(prog: str, parameter_names: Sequence[str]) -> Callable[[Sequence[str]], int | None]:
    """The checks of a node's command line before ROS starts: ``--help``, misplaced ROS arguments, params files.

    The returned callable is :func:`sdfric_ros.ros.runtime.run`'s ``prepare``: it prints the help and
    returns 0 for ``--help``, raises :class:`UsageError` for an argument outside ``--ros-args``
    (naming the right form) and :class:`ConfigError` for a params file rcl could not read.
    """
    def check(argv: Sequence[str]) -> int | None:
        user, ros = split_arguments(argv)
        if any(token in ("-h", "--help") for token in user):
            print(help_text(prog, parameter_names))
            return 0
        for token in user:
            if token in _ROS_FLAGS or ":=" in token:
                raise UsageError(f"{token!r} is a ROS argument and must follow --ros-args: "
                                 f"{prog} --ros-args {' '.join(user)}")
        if user:
            raise UsageError(f"unexpected argument {user[0]!r}: {prog} takes --help, or ROS arguments after "
                             f"--ros-args (see {prog} --help)")
        for flag, value in zip(ros, ros[1:]):
            if flag == "--params-file":
                read_ros_params_file(value)
            elif flag in ("-p", "--param") and (":=" not in value or not value.split(":=", 1)[1]):
                raise UsageError(f"-p {value!r} has no value: write -p NAME:=VALUE (an empty string: "
                                 f"-p {value.split(':=', 1)[0]}:=\"''\")")
        return None
    return check


def check_params_files(argv: Sequence[str]) -> None:
    """Every ``--params-file`` of a command line, checked the way rcl will read it (one-line ConfigError)."""
    _, ros = split_arguments(argv)
    for flag, value in zip(ros, ros[1:]):
        if flag == "--params-file":
            read_ros_params_file(value)
