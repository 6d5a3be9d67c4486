"""``plant``: the disk, integrated exactly (:class:`sdfric_ros.ros.logic.PlantModel`), as a ROS 2 node.

Publishes ``/joint_states`` (position, velocity, effort = the torque applied
over the interval that ended at the stamp; header stamp = plant time), in sim
mode ``/clock``, and ``/diagnostics``; subscribes ``/effort_controller/commands``
(``data=[u]``) and holds the last command like a drive does.  ``~/reset``
(std_srvs/Trigger) puts the disk back to the initial state.

Sim mode (the lockstep, docs/design.md "Time modes").  The plant is the only /clock
source.  Sample j: publish the state stamped t_j = j tau (and /clock = t_j when
``clock_period`` of simulated time has passed since the last /clock -- every
sample with ``clock_period: 0``; a /clock per sample costs a quarter of the loop
rate and nothing computes from it: the controller ticks on the stamps), then
wait for the next command; its arrival integrates [t_j, t_{j+1}) exactly with
that torque and publishes sample j + 1 at once.  Nothing is timed, so the loop
runs as fast as the middleware allows and reproduces ``simulate()`` sample for
sample on any load.  Start-up cannot lose the beginning, whatever the start
order: every node announces in its /diagnostics status how many /joint_states
readers it made (``joint_state_readers``: the controller 1, the monitor 1, or 2
when its recorder records the states too) and whether its command readers (a
recorder's) are matched to a command publisher (``command_readers``,
``command_readers_matched``); sample 0 is published only once every node of
``wait_for_nodes`` has announced, the graph shows all those readers, they and
``min_subscribers`` further readers are matched, their command readers are
matched, a command publisher is matched, and all of that has held for 0.2 s (a reader matched on
our side may not have matched us yet).  A waiting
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

The drive's side of the loop (docs/design.md, "Beyond the paper"): a command acts ``input_delay`` after
its sample (sim mode: exactly at t_j + d, the simulator's pipeline; realtime: d after it arrived); the
disk sticks while |u| <= ``static_friction``; the published position is the encoder's (``position_quantum``,
``position_noise``, ``noise_seed``); a realtime command's ``sample_stamp_ns`` gives the loop's measured delay
(``delay_mean``, ``delay_median``, ``delay_p99``, ``delay_max``); beyond ``position_limit``/``velocity_limit``
the divergence guard turns the torque off (ERROR) until ``~/reset``.

The two modes are two small classes (:class:`Lockstep`, :class:`Realtime`)
behind one node: the node owns the model, the topics and the diagnostics; the
mode decides when to integrate and publish.
"""

from __future__ import annotations

import sys
import time
from typing import Callable

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from sdfric_ros.bags.cdr import joint_state_encoder
from sdfric_ros.core.parameters import DiskParameters, InitialState, disk_from_mapping
from sdfric_ros.core.simulator import Encoder
from sdfric_ros.ros.logic import DelayStats, DropCounter, PlantModel, stamp_ns
from sdfric_ros.ros.node import ERROR, OK, WARN, ParameterizedNode, diagnostic_array, startup_checks, status
from sdfric_ros.ros.params import PLANT, node_names
from sdfric_ros.ros.runtime import RELIABLE, RELIABLE_DEEP, run

__all__ = ["PlantNode", "Lockstep", "Realtime", "main"]


class PlantNode(ParameterizedNode):
    """The simulated disk; see the module docstring for the two time modes."""

    def __init__(self) -> None:
        super().__init__("plant", PLANT)
        # the plant is the clock source (sim) or uses the wall clock (realtime): never its own /clock
        self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, False)])
        self.joint = self.p("joint_name")
        self.tau = self.p("sample_period")
        self.model = PlantModel(self._disk(), self._initial(), self.tau, input_delay=self.p("input_delay"),
                                encoder=Encoder(self.p("position_quantum"), self.p("position_noise"),
                                                self.p("noise_seed")),
                                position_limit=self.p("position_limit"), velocity_limit=self.p("velocity_limit"))
        self.delays = DelayStats()  # realtime: application time - the command's state stamp
        self._guard_logged = False
        self.drops = DropCounter()
        self.n_commands = 0
        self.reset_pending = False
        self.resets = 0
        self.timed_out = False
        self._last_command = time.monotonic_ns()  # steady time as integer ns: no rclpy Time on the hot path
        self.add_post_set_parameters_callback(self._on_parameters)
        self.pub_state = self.create_publisher(JointState, "/joint_states", RELIABLE_DEEP)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        self.sub_cmd = self.create_subscription(Float64MultiArray, "/effort_controller/commands", self._on_command,
                                                RELIABLE, raw=True)
        self._encode = joint_state_encoder((self.joint,), nanoseconds=True)  # the same bytes as rclpy's
        self._state_listeners: list[Callable[[bytes], None]] = []
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.mode: Lockstep | Realtime = Lockstep(self) if self.p("time_mode") == "sim" else Realtime(self)
        self.create_timer(self.p("diagnostic_period"), self._publish_diagnostics, clock=self.steady)
        self.get_logger().info(f"plant '{self.joint}' in {self.mode.name} mode, tau = {self.tau:g} s")

    # -- parameters --------------------------------------------------------------------------
    def _disk(self) -> DiskParameters:
        return disk_from_mapping({name: self.p(name) for name in
                                  ("inertia", "viscous_damping", "coulomb_friction", "static_friction")})

    def _initial(self) -> InitialState:
        return InitialState(self.p("initial_position"), self.p("initial_velocity"))

    def _on_parameters(self, params: list) -> None:
        self.mode.before_disk_change()
        self.model.disk = self._disk()  # values validated by the on-set callback
        self.model.position_limit, self.model.velocity_limit = self.p("position_limit"), self.p("velocity_limit")

    # -- shared by both modes ----------------------------------------------------------------------
    def publish_state(self, stamp_ns: int) -> None:
        m = self.model
        if m.guard is not None and not self._guard_logged:
            self._guard_logged = True
            self.get_logger().error(f"divergence guard: {m.guard}: torque off until ~/reset")
        data = self._encode(stamp_ns, (m.reading(),), (m.v,), (0.0 if self.timed_out else m.applied,))
        self.pub_state.publish(data)
        for listener in self._state_listeners:
            listener(data)
        self.mode.last_publish = time.monotonic_ns()

    def add_state_listener(self, listener: Callable[[bytes], None]) -> None:
        """Also hand every published state (its serialized bytes) to ``listener``: a node in this process."""
        self._state_listeners.append(listener)

    def idle_seconds(self) -> float:
        """Wall (steady) time since the last command."""
        return (time.monotonic_ns() - self._last_command) * 1e-9

    def command_arrived(self) -> None:
        self._last_command = time.monotonic_ns()
        if self.timed_out:
            self.timed_out = False
            self.get_logger().info(f"commands are back: {self.mode.resumed}")

    def apply_reset(self) -> None:
        self.reset_pending = False
        self.resets += 1
        self.model.reset(self._initial())
        self._guard_logged = False

    def _on_command(self, data: bytes) -> None:
        command = self.stamped_command(data, self.drops)
        if command is None:
            return
        self.n_commands += 1
        self.mode.command(*command)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.reset_pending = True
        response.success = True
        response.message = (f"reset to x = {self.p('initial_position'):g} rad, v = {self.p('initial_velocity'):g} "
                            f"rad/s at the next {self.mode.next_event}")
        return response

    def _publish_diagnostics(self) -> None:
        m = self.model
        if self.timed_out:
            level, message = ERROR, "watchdog: no command, torque 0" + self.mode.timeout_note
        else:
            level, message = self.mode.status()
        if m.guard is not None:
            guard = f"divergence guard: {m.guard}: torque off until ~/reset"
            message = guard if level != ERROR else f"{message}; {guard}"
            level = ERROR
        if self.drops.total:
            level = max(level, WARN)
            message += f"; {self.drops.total} bad commands dropped"
        values = [*self.identity(), ("time_mode", self.mode.name), ("t", m.t), ("sample", m.j), ("position", m.x),
                  ("velocity", m.v), ("torque", 0.0 if self.timed_out else m.u),
                  ("watchdog", "timeout" if self.timed_out else "ok"), ("commands", self.n_commands),
                  *self.mode.counters(), ("resets", self.resets), ("reversals", m.n_reversals),
                  ("sticks", m.n_sticks), ("input_delay", m.input_delay),
                  ("static_friction", m.disk.static_friction), ("position_quantum", m.encoder.quantum),
                  ("position_noise", m.encoder.noise), ("guard", m.guard or "ok"),
                  *self.delays.summary().items(), ("delay_samples", self.delays.count),
                  *self.mode.progress(), *self.drops.items()]
        self.pub_diag.publish(diagnostic_array(self, [status(f"plant: {self.joint}", self.joint, level, message,
                                                             values)]))

    def close(self) -> None:
        self._publish_diagnostics()


class Lockstep:
    """Sim mode: publish the state of t_j, wait for its command, integrate exactly to t_{j+1}, publish."""

    name = "sim"
    resumed = "lockstep resumed"
    next_event = "step"
    timeout_note = ", lockstep paused"

    def __init__(self, node: PlantNode) -> None:
        self.node = node
        self.started = self.waiting = self.finished = False
        self.resends = self.unexpected_commands = 0
        self.last_publish = time.monotonic_ns()
        self._matched_since = self._t_start = self._t_finish = None
        sim_duration = node.p("sim_duration")
        self.last_sample = int(sim_duration / node.tau + 1e-9) if sim_duration > 0 else None
        self.pub_clock = node.create_publisher(ClockMsg, "/clock", RELIABLE_DEEP)
        self.clock_period = node.p("clock_period")
        self._next_clock = 0.0
        self.resend_period = node.p("resend_period")
        self.wait_for = node_names(node.p("wait_for_nodes"))
        self.announced: dict[str, int] = {}
        self.commands_unmatched: dict[str, int] = {}  # per node: its command readers not yet matched
        self.waiting_reason: str | None = "start-up"
        self._announcements = node.create_subscription(DiagnosticArray, "/diagnostics", self._on_announcement,
                                                       RELIABLE)
        node.create_timer(min(self.resend_period, 0.01), self._watch, clock=node.steady)

    def before_disk_change(self) -> None:
        """Nothing to do: the next step integrates with the new disk."""

    def _publish(self, force_clock: bool = False) -> None:
        m = self.node.model
        ns = stamp_ns(m.t)
        if force_clock or m.t >= self._next_clock or self.last_sample == m.j:
            self.pub_clock.publish(ClockMsg(clock=TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
            self._next_clock = m.t + self.clock_period - 1e-12
        self.node.publish_state(ns)

    def _watch(self) -> None:
        """Steady-clock timer: start once the readers are matched; watchdog; re-send a waiting state."""
        node = self.node
        now = time.monotonic_ns()
        if not self.started:
            self._try_start(now)
            return
        if not self.waiting:
            return
        idle = node.idle_seconds()
        if not node.timed_out and idle > node.p("command_timeout"):
            node.timed_out = True
            node.get_logger().warn(f"no command for {idle:.3g} s: torque 0, lockstep paused at t = {node.model.t:g} s")
        if (now - self.last_publish) * 1e-9 >= self.resend_period:
            self.resends += 1
            self._publish(force_clock=True)

    def _on_announcement(self, msg: DiagnosticArray) -> None:
        """Record every node's announced /joint_states readers (while waiting for sample 0)."""
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            name, readers = values.get("node"), values.get("joint_state_readers")
            if name and readers and readers.isdigit():
                self.announced[name] = int(readers)
                commands, matched = values.get("command_readers", "0"), values.get("command_readers_matched", "0")
                if commands.isdigit() and matched.isdigit():
                    self.commands_unmatched[name] = int(commands) - int(matched)

    def waiting_for(self) -> str | None:
        """What sample 0 still waits for (None: ready)."""
        node = self.node
        if node.sub_cmd.get_publisher_count() < 1:
            return "a command publisher"
        endpoints: dict[str, int] = {}
        for info in node.get_subscriptions_info_by_topic("/joint_states"):
            key = "/" + "/".join(p for p in (info.node_namespace.strip("/"), info.node_name) if p)
            endpoints[key] = endpoints.get(key, 0) + 1
        needed = 0
        for name in self.wait_for:
            announced = self.announced.get(name)
            if announced is None:
                return f"{name} (no status from it yet)"
            if endpoints.get(name, 0) < announced:
                return f"the {announced} /joint_states readers of {name}"
            if self.commands_unmatched.get(name, 0) > 0:
                return f"the /effort_controller/commands reader of {name} to match a command publisher"
            needed += announced
        needed += node.p("min_subscribers")
        if node.pub_state.get_subscription_count() < needed:
            return f"{needed} matched /joint_states readers"
        return None

    def _try_start(self, now) -> None:
        node = self.node
        self.waiting_reason = self.waiting_for()
        if self.waiting_reason is not None:
            self._matched_since = None
        elif self._matched_since is None:
            self._matched_since = now
        elif now - self._matched_since >= 200_000_000:
            # ready for 0.2 s: the readers have matched us too (discovery is two-sided)
            self.started = self.waiting = True
            node.destroy_subscription(self._announcements)
            node.command_arrived()
            self._t_start = now
            self._publish()

    def command(self, u: float, sample_stamp: int | None = None) -> None:
        node, m = self.node, self.node.model
        if not self.waiting:
            self.unexpected_commands += 1
            return
        node.command_arrived()
        if self.last_sample is not None and m.j >= self.last_sample:
            if not self.finished:
                self.finished = True
                self.waiting = False
                m.u = u
                self._t_finish = time.monotonic_ns()
                node.get_logger().info(f"sim_duration reached: {m.j + 1} samples, t = {m.t:g} s")
            return
        if node.reset_pending:
            m.step(0.0)
            node.apply_reset()
        else:
            m.step(u)
        self._publish()

    def status(self) -> tuple[bytes, str]:
        if not self.started:
            return WARN, f"waiting for {self.waiting_reason} before sample 0"
        if self.finished:
            return OK, "sim_duration reached"
        return OK, "running"

    def counters(self) -> list[tuple[str, object]]:
        return [("resends", self.resends), ("unexpected_commands", self.unexpected_commands),
                ("finished", self.finished)]

    def progress(self) -> list[tuple[str, object]]:
        if self._t_start is None:
            return []
        wall = ((self._t_finish or time.monotonic_ns()) - self._t_start) * 1e-9
        return [("wall_seconds", wall), ("samples_per_second", self.node.model.j / wall if wall > 0 else None)]


class Realtime:
    """Realtime mode: integrate over the real elapsed time with the held torque; publish every publish_period."""

    name = "realtime"
    resumed = "watchdog cleared"
    next_event = "tick"
    timeout_note = ""

    def __init__(self, node: PlantNode) -> None:
        self.node = node
        self.clock = node.get_clock()
        self.t_origin = self.clock.now().nanoseconds
        self.last_publish = time.monotonic_ns()
        node.create_timer(node.p("publish_period"), self._tick, clock=self.clock)

    def _now(self) -> float:
        """Plant time [s] since start (stamps add the origin back)."""
        return (self.clock.now().nanoseconds - self.t_origin) * 1e-9

    def before_disk_change(self) -> None:
        self.node.model.advance_to(self._now())  # the old disk up to now

    def _tick(self) -> None:
        node, m = self.node, self.node.model
        now = self._now()
        idle = node.idle_seconds()
        timeout = node.p("command_timeout")
        if node.n_commands and not node.timed_out and idle > timeout:
            # the drive's watchdog: the torque is held until the timeout instant, then zero
            m.advance_to(max(m.t, now - (idle - timeout)))
            m.hold(0.0)
            node.timed_out = True
            node.get_logger().warn(f"no command for {idle:.3g} s: watchdog, torque 0")
        m.advance_to(now)
        if node.reset_pending:
            node.apply_reset()
        node.publish_state(self.t_origin + stamp_ns(m.t))

    def command(self, u: float, sample_stamp: int | None = None) -> None:
        node, m = self.node, self.node.model
        now = self._now()
        m.advance_to(now)
        t_act = m.hold(u, now)
        if sample_stamp is not None:  # the loop's delay: the state sample -> this torque acting at the disk
            node.delays.add((self.t_origin + stamp_ns(t_act) - sample_stamp) * 1e-9)
        node.command_arrived()

    def status(self) -> tuple[bytes, str]:
        if not self.node.n_commands:
            return WARN, "no command yet: torque 0"
        return OK, "running"

    def counters(self) -> list[tuple[str, object]]:
        return [("resends", 0), ("unexpected_commands", 0), ("finished", False)]

    def progress(self) -> list[tuple[str, object]]:
        return []


def main(args: list[str] | None = None) -> int:
    return run("plant", lambda argv: PlantNode(), args, prepare=startup_checks("plant", PLANT))


if __name__ == "__main__":
    sys.exit(main())
