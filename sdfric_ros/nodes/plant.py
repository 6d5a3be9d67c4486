"""``plant``: the disk, integrated exactly (:class:`sdfric_ros.loop.PlantModel`), as a ROS 2 node.

Publishes ``/joint_states`` (position, velocity, effort = the torque applied
over the interval that ended at the stamp; header stamp = plant time), in sim
mode ``/clock``, and ``/diagnostics``; subscribes ``/effort_controller/commands``
(``data=[u]``) and holds the last command like a drive does.  ``~/reset``
(std_srvs/Trigger) puts the disk back to the initial state.

Sim mode (the lockstep, DESIGN.md section 6).  The plant is the only /clock
source.  Sample j: publish the state stamped t_j = j tau (and /clock = t_j when
``clock_period`` of simulated time has passed since the last /clock -- every
sample with ``clock_period: 0``; a /clock per sample costs a quarter of the loop
rate and nothing computes from it: the controller ticks on the stamps), then
wait for the next command; its arrival integrates [t_j, t_{j+1}) exactly with
that torque and publishes sample j + 1 at once.  Nothing is timed, so the loop
runs as fast as the middleware allows and reproduces ``simulate()`` sample for
sample on any load.  Sample 0 is published only once ``min_subscribers``
readers of /joint_states and one writer of commands have been matched for 0.2 s
(a reader matched on our side may not have matched us yet), and a waiting
state is re-published unchanged every ``resend_period`` (wall time) until its
command comes, so a discovery race can neither lose a sample nor deadlock the
loop (the controller never answers a stamp twice).  The watchdog: with no
command for ``command_timeout`` the torque is reported 0 and the diagnostics
say the loop is paused (simulated time stands still); it resumes when a
controller answers.  Reset: applied at the next step, which starts from the
initial state (time goes on).

Realtime mode.  A wall-clock timer at ``publish_period`` integrates exactly
over the real elapsed time with the held torque and publishes; a command first
integrates up to its arrival with the old torque.  Past ``command_timeout``
without a command the torque drops to 0 (from the instant of the timeout) and
an ERROR diagnostic says so; the next command resumes normal operation.
"""

from __future__ import annotations

import sys

from rosgraph_msgs.msg import Clock as ClockMsg
from rclpy.parameter import Parameter
from builtin_interfaces.msg import Time as TimeMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from sdfric_ros.loop import DropCounter, PlantModel, stamp_ns
from sdfric_ros.node_params import PLANT
from sdfric_ros.nodes.common import ERROR, OK, RELIABLE, WARN, ParameterizedNode, diagnostic_array, main_for, \
    status
from sdfric_ros.parameters import DiskParameters, InitialState
from diagnostic_msgs.msg import DiagnosticArray


class PlantNode(ParameterizedNode):
    """The simulated disk; see the module docstring for the two time modes."""

    def __init__(self) -> None:
        super().__init__("plant", PLANT)
        # the plant is the clock source (sim) or uses the wall clock (realtime): never its own /clock
        self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, False)])
        self.joint = self.p("joint_name")
        self.mode = self.p("time_mode")
        self.tau = self.p("sample_period")
        self.model = PlantModel(self._disk(), self._initial(), self.tau)
        self.drops = DropCounter()
        self.unexpected_commands = 0
        self.resends = 0
        self.n_commands = 0
        self.reset_pending = False
        self.resets = 0
        self.timed_out = False
        self.finished = False
        self.started = False
        self.waiting = False
        self._last_publish = self.steady.now()
        self._last_command = self.steady.now()
        self._t_start = self._t_finish = self._matched_since = None
        self.add_post_set_parameters_callback(self._on_parameters)
        self.pub_state = self.create_publisher(JointState, "/joint_states", RELIABLE)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        self.sub_cmd = self.create_subscription(Float64MultiArray, "/effort_controller/commands", self._on_command,
                                                RELIABLE)
        self.create_service(Trigger, "~/reset", self._on_reset)
        sim_duration = self.p("sim_duration")
        self.last_sample = int(sim_duration / self.tau + 1e-9) if sim_duration > 0 else None
        if self.mode == "sim":
            self.pub_clock = self.create_publisher(ClockMsg, "/clock", RELIABLE)
            self.clock_period = self.p("clock_period")
            self._next_clock = 0.0
            self.create_timer(min(self.p("resend_period"), 0.01), self._sim_watch, clock=self.steady)
        else:
            self.clock = self.get_clock()
            self.t_origin = self.clock.now().nanoseconds
            self.create_timer(self.p("publish_period"), self._realtime_tick, clock=self.clock)
        self.create_timer(self.p("diagnostic_period"), self._publish_diagnostics, clock=self.steady)
        self.get_logger().info(f"plant '{self.joint}' in {self.mode} mode, tau = {self.tau:g} s")

    # -- parameters --------------------------------------------------------------------------
    def _disk(self) -> DiskParameters:
        return DiskParameters(self.p("inertia"), self.p("viscous_damping"), self.p("coulomb_friction"))

    def _initial(self) -> InitialState:
        return InitialState(self.p("initial_position"), self.p("initial_velocity"))

    def _on_parameters(self, params: list) -> None:
        if self.mode == "realtime":
            self.model.advance_to(self._now())  # the old disk up to now
        self.model.disk = self._disk()  # values validated by the on-set callback

    # -- time ------------------------------------------------------------------------------------
    def _now(self) -> float:
        """Realtime mode: plant time [s] since start (stamps add the origin back)."""
        return (self.clock.now().nanoseconds - self.t_origin) * 1e-9

    def _stamp(self, t: float) -> TimeMsg:
        ns = stamp_ns(t) if self.mode == "sim" else self.t_origin + stamp_ns(t)
        sec, nanosec = divmod(ns, 1_000_000_000)
        return TimeMsg(sec=sec, nanosec=nanosec)

    # -- publishing -----------------------------------------------------------------------------
    def _publish_state(self, force_clock: bool = False) -> None:
        m = self.model
        stamp = self._stamp(m.t)
        if self.mode == "sim" and (force_clock or m.t >= self._next_clock or self.last_sample == m.j):
            self.pub_clock.publish(ClockMsg(clock=stamp))
            self._next_clock = m.t + self.clock_period - 1e-12
        msg = JointState(name=[self.joint], position=[m.x], velocity=[m.v],
                         effort=[0.0 if self.timed_out else m.applied])
        msg.header.stamp = stamp
        self.pub_state.publish(msg)
        self._last_publish = self.steady.now()

    # -- sim mode: lockstep -----------------------------------------------------------------------
    def _sim_watch(self) -> None:
        now = self.steady.now()
        if not self.started:
            matched = self.pub_state.get_subscription_count() >= self.p("min_subscribers") and \
                self.sub_cmd.get_publisher_count() >= 1
            if not matched:
                self._matched_since = None
            elif self._matched_since is None:
                self._matched_since = now
            elif (now - self._matched_since).nanoseconds >= 200_000_000:
                # matched for 0.2 s: the readers have matched us too (discovery is two-sided)
                self.started = self.waiting = True
                self._last_command = self._t_start = now
                self._publish_state()
            return
        if not self.waiting:
            return
        idle = (now - self._last_command).nanoseconds * 1e-9
        if not self.timed_out and idle > self.p("command_timeout"):
            self.timed_out = True
            self.get_logger().warn(f"no command for {idle:.3g} s: torque 0, lockstep paused at t = {self.model.t:g} s")
        if (now - self._last_publish).nanoseconds * 1e-9 >= self.p("resend_period"):
            self.resends += 1
            self._publish_state(force_clock=True)

    def _sim_command(self, u: float) -> None:
        if not self.waiting:
            self.unexpected_commands += 1
            return
        self._last_command = self.steady.now()
        if self.timed_out:
            self.timed_out = False
            self.get_logger().info("commands are back: lockstep resumed")
        m = self.model
        if self.last_sample is not None and m.j >= self.last_sample:
            if not self.finished:
                self.finished = True
                self.waiting = False
                m.u = u
                self._t_finish = self.steady.now()
                self.get_logger().info(f"sim_duration reached: {m.j + 1} samples, t = {m.t:g} s")
            return
        if self.reset_pending:
            self.reset_pending = False
            self.resets += 1
            m.step(0.0)
            m.reset(self._initial())
        else:
            m.step(u)
        self._publish_state()

    # -- realtime mode ----------------------------------------------------------------------------
    def _realtime_tick(self) -> None:
        m = self.model
        now = self._now()
        idle = (self.steady.now() - self._last_command).nanoseconds * 1e-9
        if self.n_commands and not self.timed_out and idle > self.p("command_timeout"):
            # the drive's watchdog: the torque is held until the timeout instant, then zero
            m.advance_to(max(m.t, now - (idle - self.p("command_timeout"))))
            m.hold(0.0)
            self.timed_out = True
            self.get_logger().warn(f"no command for {idle:.3g} s: watchdog, torque 0")
        m.advance_to(now)
        if self.reset_pending:
            self.reset_pending = False
            self.resets += 1
            m.reset(self._initial())
        self._publish_state()

    def _realtime_command(self, u: float) -> None:
        self.model.advance_to(self._now())
        self.model.hold(u)
        self._last_command = self.steady.now()
        if self.timed_out:
            self.timed_out = False
            self.get_logger().info("commands are back: watchdog cleared")

    # -- callbacks --------------------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        u = self.command_value(msg, self.drops)
        if u is None:
            return
        self.n_commands += 1
        if self.mode == "sim":
            self._sim_command(u)
        else:
            self._realtime_command(u)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.reset_pending = True
        response.success = True
        response.message = (f"reset to x = {self.p('initial_position'):g} rad, v = {self.p('initial_velocity'):g} "
                            f"rad/s at the next {'step' if self.mode == 'sim' else 'tick'}")
        return response

    def _publish_diagnostics(self) -> None:
        m = self.model
        if self.timed_out:
            level, message = ERROR, ("watchdog: no command, torque 0" +
                                     (", lockstep paused" if self.mode == "sim" else ""))
        elif self.mode == "sim" and not self.started:
            level, message = WARN, "waiting for subscribers and a command publisher"
        elif self.finished:
            level, message = OK, "sim_duration reached"
        elif self.mode == "realtime" and not self.n_commands:
            level, message = WARN, "no command yet: torque 0"
        else:
            level, message = OK, "running"
        if self.drops.total:
            level = max(level, WARN)
            message += f"; {self.drops.total} bad commands dropped"
        values = [("time_mode", self.mode), ("t", m.t), ("sample", m.j), ("position", m.x), ("velocity", m.v),
                  ("torque", 0.0 if self.timed_out else m.u), ("watchdog", "timeout" if self.timed_out else "ok"),
                  ("commands", self.n_commands), ("resends", self.resends), ("resets", self.resets),
                  ("unexpected_commands", self.unexpected_commands), ("reversals", m.n_reversals),
                  ("sticks", m.n_sticks), ("finished", self.finished), *self.drops.items()]
        if self.mode == "sim" and self._t_start is not None:
            wall = ((self._t_finish or self.steady.now()) - self._t_start).nanoseconds * 1e-9
            values += [("wall_seconds", wall), ("samples_per_second", m.j / wall if wall > 0 else None)]
        self.pub_diag.publish(diagnostic_array(self, [status(f"plant: {self.joint}", self.joint, level, message,
                                                             values)]))

    def close(self) -> None:
        self._publish_diagnostics()


def main(args: list[str] | None = None) -> int:
    return main_for("plant", PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
