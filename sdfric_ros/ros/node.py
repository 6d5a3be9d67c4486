"""The base of the package's nodes: parameters from the spec table, validated; diagnostics; bad-message drops.

:class:`ParameterizedNode` declares the parameters listed for a node in
:mod:`sdfric_ros.ros.params` with a ``ParameterDescriptor`` each (description,
range, read-only), refuses a bad value at start with one line (exit 2, through
:func:`sdfric_ros.ros.runtime.run`) and a bad value at run time with the same
reason, and offers the one drop-count-and-warn path for incoming messages.
"""

from __future__ import annotations

from typing import Iterable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter

from sdfric_ros.core.config import read_yaml
from sdfric_ros.core.diagnostics import to_text
from sdfric_ros.core.errors import InputError
from sdfric_ros.ros.logic import DropCounter, Dropped, check_command, pick_joint
from sdfric_ros.ros.params import Spec, specs_for, validate

__all__ = ["OK", "WARN", "ERROR", "StartupError", "descriptor", "ParameterizedNode", "status", "diagnostic_array",
           "check_params_files"]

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

    def __init__(self, name: str, parameter_names: Sequence[str], **node_options) -> None:
        super().__init__(name, **node_options)
        self._specs = {s.name: s for s in specs_for(parameter_names)}
        overrides = getattr(self, "_parameter_overrides", {})
        for spec in self._specs.values():
            given = overrides.get(spec.name)
            if given is not None:
                value = given.value
                if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
                    raise StartupError(f"parameter {spec.name} = {value} has the wrong type (integer): write "
                                       f"{value}.0; allowed {spec.allowed()}")
                reason = validate(spec, list(value) if spec.kind is list and value is not None else value)
                if reason is not None:
                    raise StartupError(f"parameter {reason}")
            try:
                self.declare_parameter(spec.name, spec.default, descriptor(spec))
            except Exception as exc:  # the range check of rclpy itself: same message as ours
                raise StartupError(f"parameter {spec.name}: {exc}; allowed {spec.allowed()}") from None
        self.add_on_set_parameters_callback(self._check_parameters)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)

    def close(self) -> None:
        """Called once before the node is destroyed (override to publish a last status)."""

    def p(self, name: str):
        """The current value of a declared parameter."""
        return self.get_parameter(name).value

    def joint_position(self, msg, joint: str, drops: DropCounter) -> float | None:
        """The position of ``joint`` in a JointState, or None: the message is counted and warned about."""
        try:
            return pick_joint(msg.name, msg.position, msg.velocity, msg.effort, joint)[0]
        except Dropped as exc:
            drops.add(exc.kind)
            self.get_logger().warn(f"dropped joint state: {exc}", throttle_duration_sec=1.0)
            return None

    def command_value(self, msg, drops: DropCounter) -> float | None:
        """The torque of a Float64MultiArray command, or None: the message is counted and warned about."""
        try:
            return check_command(msg.data)
        except Dropped as exc:
            drops.add(exc.kind)
            self.get_logger().warn(f"dropped command: {exc}", throttle_duration_sec=1.0)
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


def check_params_files(argv: Sequence[str]) -> None:
    """A missing or malformed ``--params-file`` is a one-line StartupError (before rcl logs its own)."""
    for flag, value in zip(argv, argv[1:]):
        if flag == "--params-file":
            try:
                read_yaml(value)
            except InputError as exc:
                raise StartupError(str(exc)) from None
