"""rclpy helpers shared by the nodes: parameters from :mod:`sdfric_ros.node_params`, QoS, diagnostics, main.

The main skeleton follows ros2/demos ``demo_nodes_py``: KeyboardInterrupt and
ExternalShutdownException end the spin quietly, the node is destroyed and the
context shut down.  SIGTERM is turned into KeyboardInterrupt by our own handler
(the wheel's rclpy handlers are not installed), and the executor is driven by
``spin_once(timeout_sec=0.05)`` so a signal is seen within 50 ms.  A bad
parameter at start-up prints one line ``<node>: error: ...`` and exits 2.
"""

from __future__ import annotations

import os
import signal
import sys
from typing import Callable, Iterable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from sdfric_ros.loop import DropCounter, Dropped, check_command, format_value, pick_joint
from sdfric_ros.node_params import Spec, specs_for, validate

#: Reliable, keep-last 1000: publishers and the lockstep's own subscriptions.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: Reliable, keep-all: observers that must see every sample even while they lag (monitor, test collector).
RELIABLE_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class StartupError(Exception):
    """A node cannot start (bad parameter): main prints one line and exits 2."""


def _descriptor(spec: Spec) -> ParameterDescriptor:
    d = ParameterDescriptor(description=f"{spec.description}; allowed {spec.allowed()}", read_only=spec.read_only)
    if spec.kind is float:
        d.type = ParameterType.PARAMETER_DOUBLE
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high))]
    elif spec.kind is int:
        d.type = ParameterType.PARAMETER_INTEGER
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
    else:
        d.type = ParameterType.PARAMETER_STRING
        if spec.choices:
            d.additional_constraints = "one of: " + ", ".join(spec.choices)
    return d


class ParameterizedNode(Node):
    """A Node whose parameters come from the spec table, validated at start and on every change."""

    def __init__(self, name: str, parameter_names: Sequence[str]) -> None:
        super().__init__(name)
        self._specs = {s.name: s for s in specs_for(parameter_names)}
        overrides = getattr(self, "_parameter_overrides", {})
        for spec in self._specs.values():
            given = overrides.get(spec.name)
            if given is not None:
                value = given.value
                if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
                    raise StartupError(f"parameter {spec.name} = {value} has the wrong type (integer): write "
                                       f"{value}.0; allowed {spec.allowed()}")
                reason = validate(spec, value)
                if reason is not None:
                    raise StartupError(f"parameter {reason}")
            try:
                self.declare_parameter(spec.name, spec.default, _descriptor(spec))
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
    """A DiagnosticStatus with string values (floats as repr, None as '')."""
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=format_value(v)) for k, v in values])


def diagnostic_array(node: Node, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    msg = DiagnosticArray(status=statuses)
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


def make_executor(context=None, kind: str | None = None):
    """The executor of every node: ``SDFRIC_EXECUTOR=events`` (default) or ``single``.

    Both are driven by ``spin_once(timeout_sec)`` (the wheel's EventsExecutor.spin()
    busy-loops and ignores signals; its MultiThreadedExecutor starves pub/sub).
    A node may insist on one (``kind``): the wheel's EventsExecutor fails on raw
    (serialized) subscriptions with "SystemError: null argument to internal
    routine", so a recording monitor runs the SingleThreadedExecutor.
    """
    kind = kind or os.environ.get("SDFRIC_EXECUTOR", "events")
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def check_params_files(argv: Sequence[str]) -> None:
    """A missing or malformed ``--params-file`` is a one-line StartupError (before rcl logs its own)."""
    from sdfric_ros.config import read_yaml
    from sdfric_ros.parameters import ParameterError
    for flag, value in zip(argv, argv[1:]):
        if flag == "--params-file":
            try:
                read_yaml(value)
            except ParameterError as exc:
                raise StartupError(str(exc)) from None


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main_for(prog: str, factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Run one node until SIGINT/SIGTERM or an external shutdown; 2 with one line on a bad parameter."""
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, _terminate)
    node = None
    code = 0
    argv = sys.argv if args is None else list(args)
    try:
        check_params_files(argv)
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        node = factory()
        executor = make_executor(kind=getattr(node, "executor_kind", None))
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        code = 2
    except Exception as exc:  # a runtime failure, e.g. a malformed --params-file: one line
        print(f"{prog}: error: {type(exc).__name__}: {' '.join(str(exc).split())}", file=sys.stderr)
        code = 1
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if node is not None:
            try:
                node.close()
            finally:
                node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
