"""``controller``: the sampled P/PD controller u = clamp(-kp (x - setpoint) - kd (x_j - x_{j-1})/tau) as a ROS 2 node.

Subscribes ``/joint_states`` (picks ``joint_name`` from any multi-joint
message), publishes ``std_msgs/Float64MultiArray`` ``data=[u]`` on
``/effort_controller/commands`` once per period and ``/diagnostics`` (achieved
period mean/p99/max, late and missed ticks, stale states, dropped messages).
kp, setpoint and max_effort are tunable at run time (validated); the sampling
period is read-only.  The law is :meth:`ControlParameters.command`, the same
function ``simulate()`` calls.

How the tick is made deterministic in sim mode.  A ROS timer on sim time fires
when /clock advances, but /clock and /joint_states are separate topics: the
timer could run before or after the state of the same instant arrived, i.e.
compute from a stale sample on some runs and not on others.  So in sim mode the
tick is the state sample itself: the plant publishes x(t_j) stamped t_j = j tau
(exactly on the controller's grid, both read the same ``sample_period``) and
waits; the controller answers each new stamp exactly once
(:meth:`ControllerLogic.sim_tick`) and ignores a re-sent stamp.  That is a timer
at tau on the sim clock, phase-locked to the data; it cannot be stale, cannot
miss a tick, and the loop reproduces the offline simulation sample for sample.
The node clock follows /clock (use_sim_time) for its log and diagnostics stamps.
The first command waits until the command publisher is matched to a reader, so
it cannot be lost in discovery (the plant re-sends the waiting state).

Realtime mode: a wall-clock timer at tau samples the latest state; a state
older than one period is used (a real drive holds too) but counted as stale and
warned about -- never silently.  Each realtime command names the stamp of the
state it was computed from (its layout's one dimension, ``sample_stamp_ns=...``),
so the plant measures the loop's delay (state sample -> torque at the disk).

A managed (lifecycle) node, as ros2_control controllers are.  ``configure``
validates the gains and builds the law; ``activate`` starts commanding;
``deactivate`` commands zero torque once and stops (as
``JointGroupEffortController::on_deactivate`` does); ``cleanup`` forgets the
configuration; ``shutdown`` (also on SIGINT/SIGTERM) commands zero torque.  With
``autostart`` (the default) the node configures and activates itself at start,
so ``ros2 run sdfric_ros controller`` commands at once; with
``autostart:=false`` it waits, unconfigured, for ``sdfric lifecycle /controller
configure`` (or ``ros2 lifecycle set``).  The state and the transitions are in
the diagnostics (``lifecycle_state``, ``transitions``).  While not active, the
states are received and counted but not answered.
"""

from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from sdfric_ros.bags.cdr import float64_array_encoder, stamped_command_encoder
from sdfric_ros.bags.joint_reader import JointReader
from sdfric_ros.core.errors import ParameterError
from sdfric_ros.core.parameters import ControlParameters
from sdfric_ros.ros.logic import ControllerLogic, DelayStats, DropCounter, PeriodStats
from sdfric_ros.ros.node import OK, WARN, ParameterizedNode, diagnostic_array, startup_checks, status
from sdfric_ros.ros.params import CONTROLLER
from sdfric_ros.ros.runtime import RELIABLE, RELIABLE_DEEP, run

__all__ = ["ControllerNode", "main"]

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class ControllerNode(LifecycleNodeMixin, ParameterizedNode):
    """The P controller as a lifecycle node; see the module docstring for the sim-mode tick and the states."""

    def __init__(self) -> None:
        ParameterizedNode.__init__(self, "controller", CONTROLLER)
        LifecycleNodeMixin.__init__(self, enable_communication_interface=True)
        # an invalid transition (activate from unconfigured...) is answered "refused", not left unanswered
        self._change_state = self._service_change_state.callback
        self._service_change_state.callback = self._on_change_state
        self.apply_sim_time()
        self.joint = self.p("joint_name")
        self._reader = JointReader(self.joint)
        self.mode = self.p("time_mode")
        self.tau = self.p("sample_period")
        self.logic: ControllerLogic | None = None  # configured
        self.active = False
        self.lifecycle_state = "unconfigured"
        self.transitions = 0
        self.stats = PeriodStats(self.tau)  # node-clock periods (sim: stamps; realtime: wall)
        self.wall = PeriodStats(self.tau)  # steady-clock periods of the ticks
        self.drops = DropCounter()
        self.latest: tuple[int, float] | None = None  # (stamp ns, position)
        self.stale = self.published = self.no_reader = self.no_state = self.inactive_states = 0
        self._matched = False  # sim mode: the command publisher has had a reader
        self._timer = None
        self.add_post_set_parameters_callback(self._on_parameters)
        self.pub_cmd = self.create_publisher(Float64MultiArray, "/effort_controller/commands", RELIABLE_DEEP)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        self.create_subscription(JointState, "/joint_states", self._on_state, RELIABLE, raw=True)
        self._encode = float64_array_encoder(1)
        self._encode_stamped = stamped_command_encoder()  # realtime: the plant measures the loop's delay from it
        self.sample_ages = DelayStats()  # realtime: the age of the state a command is computed from
        self.joint_state_readers = 1
        self.create_timer(self.p("diagnostic_period"), self._publish_diagnostics, clock=self.steady)
        self.get_logger().info(f"controller for '{self.joint}' in {self.mode} mode, tau = {self.tau:g} s, "
                               f"kp = {self.p('kp'):g}" + ("" if self.p("autostart") else
                                                          "; unconfigured, waiting for a lifecycle transition"))
        if self.p("autostart"):
            self.trigger_configure()
            self.trigger_activate()

    # -- lifecycle ------------------------------------------------------------------------------
    def _on_change_state(self, request, response):
        """The lifecycle service, answering success=False for a transition not available in this state."""
        wanted = request.transition.id
        available = {t[0] for t in self._state_machine.available_transitions}
        if request.transition.label:
            available_labels = {t[1] for t in self._state_machine.available_transitions}
            if request.transition.label not in available_labels:
                response.success = False
                return response
        elif wanted not in available:
            self.get_logger().warn(f"lifecycle: transition {wanted} is not available in state "
                                   f"{self.lifecycle_state}: refused")
            response.success = False
            return response
        return self._change_state(request, response)

    def _entered(self, state: str) -> TransitionCallbackReturn:
        self.lifecycle_state = state
        self.transitions += 1
        self.get_logger().info(f"lifecycle: {state}")
        return SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.logic = ControllerLogic(self._control())
        except ParameterError as exc:
            self.get_logger().error(f"configure refused: {exc}")
            return FAILURE
        self._matched = False
        return self._entered("inactive")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        if self.mode == "realtime":
            self._timer = self.create_timer(self.tau, self._realtime_tick)
        return self._entered("active")

    def _stop(self) -> None:
        """Stop commanding; zero torque once if it was commanding."""
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        if self.active:
            self.active = False
            self._send(0.0)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        return self._entered("inactive")

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.logic = None
        return self._entered("unconfigured")

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        self.logic = None
        return self._entered("finalized")

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        self.logic = None
        self._entered("unconfigured")
        return SUCCESS

    # -- commanding -----------------------------------------------------------------------------
    def _control(self) -> ControlParameters:
        return ControlParameters(self.tau, self.p("kp"), self.p("setpoint"), self.p("max_effort"), self.p("kd"))

    def _on_parameters(self, params: list) -> None:
        if self.logic is not None:
            self.logic.control = self._control()
        self.get_logger().info(f"kp = {self.p('kp'):g}, kd = {self.p('kd'):g}, setpoint = {self.p('setpoint'):g}, "
                               f"max_effort = {self.p('max_effort'):g}")

    def _send(self, u: float, sample_stamp: int | None = None) -> None:
        self.pub_cmd.publish(self._encode(u) if sample_stamp is None else self._encode_stamped(u, sample_stamp))
        self.published += 1
        self.wall.tick(time.monotonic())

    def _on_state(self, data: bytes) -> None:
        reading = self.joint_reading(data, self._reader, self.drops)
        if reading is None:
            return
        stamp, x = reading[0], reading[1]
        self.latest = (stamp, x)
        if self.mode != "sim":
            return
        if not self.active:
            self.inactive_states += 1
            return
        if not self._matched:
            if self.pub_cmd.get_subscription_count() == 0:
                self.no_reader += 1  # not answered: the plant re-sends this state once we are matched
                return
            self._matched = True
        u = self.logic.sim_tick(stamp, x)
        if u is not None:
            self.stats.tick(stamp * 1e-9)
            self._send(u)

    def _realtime_tick(self) -> None:
        if not self.active:  # a tick the executor had queued before the timer was destroyed
            return
        now = self.get_clock().now().nanoseconds
        self.stats.tick(now * 1e-9)
        if self.latest is None:
            self.no_state += 1
            return
        stamp, x = self.latest
        age = (now - stamp) * 1e-9
        self.sample_ages.add(age)
        if age > self.tau:
            self.stale += 1
            self.log_throttled("warn", "stale", lambda: f"state is {age * 1e3:.3g} ms old (> tau = "
                               f"{self.tau * 1e3:g} ms): command from a stale sample", 1.0)
        self._send(self.logic.command(x), stamp)

    def _publish_diagnostics(self) -> None:
        s = self.stats.summary()
        w = self.wall.summary()
        level, message = OK, "running"
        if self.lifecycle_state != "active":
            level, message = WARN, f"{self.lifecycle_state}: not commanding"
        elif self.latest is None:
            level, message = WARN, f"no state of '{self.joint}' yet"
        problems = []
        if self.stale:
            problems.append(f"{self.stale} stale states")
        if self.stats.missed:
            problems.append(f"{self.stats.missed} missed ticks")
        if self.drops.total:
            problems.append(f"{self.drops.total} bad states dropped")
        off_grid = self.logic.off_grid if self.logic is not None else 0
        if off_grid:
            problems.append(f"{off_grid} states off the tau grid (plant and controller sample_period differ?)")
        if problems:
            level = max(level, WARN)
            message = ", ".join(problems) if message == "running" else message + "; " + ", ".join(problems)
        values = [*self.identity(), ("lifecycle_state", self.lifecycle_state), ("transitions", self.transitions),
                  ("time_mode", self.mode), ("sample_period", self.tau), ("kp", self.p("kp")), ("kd", self.p("kd")),
                  ("setpoint", self.p("setpoint")), ("max_effort", self.p("max_effort")),
                  ("commands", self.published), ("ticks", self.stats.ticks),
                  ("period_mean", s["period_mean"]), ("period_p99", s["period_p99"]), ("period_max", s["period_max"]),
                  ("wall_period_mean", w["period_mean"]), ("wall_period_p99", w["period_p99"]),
                  ("wall_period_max", w["period_max"]),
                  ("late_ticks", self.stats.late), ("missed_ticks", self.stats.missed), ("stale_states", self.stale),
                  ("ticks_without_state", self.no_state), ("states_before_plant_matched", self.no_reader),
                  ("states_while_inactive", self.inactive_states), ("off_grid_states", off_grid),
                  ("time_jumps_back", self.logic.time_jumps if self.logic is not None else 0),
                  *(("sample_age_" + k.split("_", 1)[1], v) for k, v in self.sample_ages.summary().items()),
                  *self.drops.items()]
        self.pub_diag.publish(diagnostic_array(self, [status(f"controller: {self.joint}", self.joint, level, message,
                                                             values)]))

    def close(self) -> None:
        """The process stops: the shutdown transition (zero torque if commanding), a last status."""
        if self.lifecycle_state != "finalized":
            self.trigger_shutdown()
            # the zero torque must reach the drive before this process's participant disappears
            self.pub_cmd.wait_for_all_acked(Duration(seconds=0.1))
        self._publish_diagnostics()


def main(args: list[str] | None = None) -> int:
    return run("controller", lambda argv: ControllerNode(), args, prepare=startup_checks("controller", CONTROLLER))


if __name__ == "__main__":
    sys.exit(main())
