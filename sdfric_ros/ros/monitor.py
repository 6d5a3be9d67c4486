"""``monitor``: the envelope of the vibration, observed and predicted, on ``/diagnostics``.

Subscribes ``/joint_states`` (picks ``joint_name``; the applied torque is the
state's ``effort``, and only for a driver that leaves it empty does the monitor
also subscribe ``/effort_controller/commands``); feeds :class:`sdfric_ros.ros.monitor_logic.MonitorLogic`
(the :class:`~sdfric_ros.core.envelope.EnvelopeEstimator` of ``sdfric analyze``)
with the **header stamps**, never arrival times, so live, replayed and offline
analysis of the same data agree.  Every ``diagnostic_period`` (steady clock,
so a final status still comes after the plant stopped) it publishes one
DiagnosticStatus for the joint, named ``monitor: <joint>``: envelope class, r,
c, unstable limit-cycle amplitude, identified Delta and fC ~ kp Delta, time to
rest, and beside them the theory for the current parameters
(:func:`sdfric_ros.core.point_analysis.analytic`: frictionless, describing-function and Eq. 24 verdicts,
x0_cr, the predicted envelope) and ``agree``.  The theory uses
``initial_position - setpoint`` as the initial amplitude.  Changing kp,
setpoint or the disk at run time recomputes the theory; a new setpoint starts a
new run.  The theory follows the controller named by ``controller_node`` (its
kp, kd, setpoint and sample_period, read from its diagnostics); the monitor's own
values are the fallback (a real driver with another controller).  The disk's static friction, the input
delay and the encoder quantum are the monitor's parameters (the same params file as the plant's); in
realtime mode the theory uses the loop delay the plant measured (``plant_node``'s ``delay_median``, robust to
a rare stall; ``delay_mean`` from a plant without it) and says
so (``theory_delay``, ``theory_delay_source``).  The
estimator is the one of ``sdfric analyze`` (runs, noise and encoder step,
rest, 95 % intervals; :mod:`sdfric_ros.core.envelope`), with the identification
of m, b, fC and the margins (:mod:`sdfric_ros.core.run_report` keys).

Bag recording (``record:=true``; ``bag_dir``, ``record_topics``, ``compression``,
``chunk_size``, ``flush_period``): :class:`sdfric_ros.ros.recorder.BagRecorder` adds raw
subscriptions to this node and writes on its own thread, so it never changes
what the monitor computes.  Every status also carries the loop parameters
(``sample_period``, ``inertia``, ...), so ``sdfric analyze`` of the bag finds the
theory without a config.  The final status, published at shutdown, is written
into the bag directly (the executor no longer runs then) before the bag is closed.
"""

from __future__ import annotations

import sys

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from sdfric_ros.bags.joint_reader import JointBatch, JointReader
from sdfric_ros.core.diagnostics import LOOP_PARAMETERS, SETTING_KEYS, TEXT_PARAMETERS, from_text
from sdfric_ros.core.errors import InputError
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, disk_from_mapping
from sdfric_ros.ros.logic import DropCounter
from sdfric_ros.ros.monitor_logic import MonitorLogic
from sdfric_ros.ros.node import ERROR, OK, WARN, ParameterizedNode, diagnostic_array, startup_checks, status
from sdfric_ros.ros.params import MONITOR
from sdfric_ros.ros.polled import POLL_PERIOD, PolledSubscription
from sdfric_ros.ros.recorder import BagRecorder
from sdfric_ros.ros.runtime import RELIABLE, RELIABLE_ALL, run

__all__ = ["MonitorNode", "MAX_THEORY_DELAY", "STATE_BATCH", "STATE_FLUSH_PERIOD", "main"]

#: A measured delay beyond this many sample periods is not used by the theory.
MAX_THEORY_DELAY = 10
#: In-process states (``composed``) are estimated in batches of this many ...
STATE_BATCH = 256
#: ... and at least this often [s] (steady clock), and before every status; the states of another process
#: are taken from the middleware this often (the polled subscription's period).
STATE_FLUSH_PERIOD = POLL_PERIOD


def _finite(batch: JointBatch) -> bool:
    return all(values is None or bool(np.isfinite(values).all())
               for values in (batch.position, batch.velocity, batch.effort))


class MonitorNode(ParameterizedNode):
    """Envelope estimation and theory for one joint.

    The ``/joint_states`` subscription is polled (:class:`~sdfric_ros.ros.polled.PolledSubscription`): the
    states wait in the middleware and a timer takes them every :data:`STATE_FLUSH_PERIOD` s (and before every
    status and every change of the theory), so the monitor's process needs no wake-up and no callback per
    sample -- on 2 cores that gives the plant and the controller back about a tenth of the loop's rate.
    ``in_process_states``: the states come from a plant in this process (:meth:`take_state`, the
    ``composed`` executable) instead -- the same bytes in the same order, estimated in batches of
    :data:`STATE_BATCH` (at least every :data:`STATE_FLUSH_PERIOD` s and before every status), which costs the
    loop a third of what one more reader and a callback per sample do.
    """

    def __init__(self, *, in_process_states: bool = False) -> None:
        super().__init__("monitor", MONITOR)
        self.apply_sim_time()
        self.joint = self.p("joint_name")
        self._reader = JointReader(self.joint)
        self.mode = self.p("time_mode")
        self.controller_node = self.p("controller_node").strip()
        self.plant_node = self.p("plant_node").strip() if self.mode == "realtime" else ""
        self.followed: dict[str, float] = {}  # kp, kd, setpoint, sample_period from the controller's diagnostics
        self.measured_delay: float | None = None  # realtime: the plant's measured loop delay (mean) [s]
        self.delay_refused = False  # the last measured delay was too large for a loop's
        self.logic = MonitorLogic(*self._theory_inputs(), hysteresis=self.p("hysteresis"),
                                  rest_time=self.p("rest_time"), on_grid=self.mode == "sim", noise=self.p("noise"))
        self.drops = DropCounter()
        self.command_drops = DropCounter()
        self.add_post_set_parameters_callback(self._on_parameters)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        if self.controller_node or self.plant_node:  # the theory follows the controller's gains, the plant's delay
            self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, RELIABLE)
        # states are estimated in batches, from a timer: the plant in this process queues them (composed), or
        # they wait in the middleware for the timer to take them -- no wake-up and no callback per sample
        self._states = None if in_process_states else PolledSubscription(self, JointState, "/joint_states",
                                                                         RELIABLE_ALL, self._on_state)
        self._queued = []  # states not yet estimated
        self.create_timer(STATE_FLUSH_PERIOD, self.flush_states, clock=self.steady)
        # the applied torque comes with each state (JointState effort: the plant's, ros2_control's); only for a
        # driver without it does the monitor listen to the commands
        self._commands = None
        self.recorder = BagRecorder.from_parameters(self)  # None unless record:=true
        self.joint_state_readers = int(not in_process_states) + int(self.recorder is not None
                                                                     and self.recorder.subscribed("/joint_states"))
        self.create_timer(self.p("diagnostic_period"), self._publish_diagnostics, clock=self.steady)
        th = self.logic.theory
        self.get_logger().info(f"monitor for '{self.joint}' ({self.mode} mode); theory: "
                               + (f"{th.envelope} envelope" if th is not None else "being computed (simulated)"))

    def command_readers(self) -> tuple[int, int]:
        """The recorder's command subscription (if it records them): it must be matched before sample 0."""
        topic = "/effort_controller/commands"
        if self.recorder is None or not self.recorder.subscribed(topic):
            return 0, 0
        return 1, int(self.recorder.matched_publishers(topic) > 0)

    def _control_value(self, name: str) -> float:
        """The controller's value of ``kp``/``kd``/``setpoint``/``sample_period`` once it reported one, else ours."""
        return self.followed.get(name, self.p(name))

    def theory_delay(self) -> tuple[float, str]:
        """The input delay of the theory and where it comes from: the plant's measurement (realtime) or the
        ``input_delay`` parameter."""
        if self.measured_delay is not None:
            return self.measured_delay, "measured"
        return self.p("input_delay"), "configured"

    def _theory_inputs(self) -> tuple[DiskParameters, ControlParameters, float, float]:
        disk = disk_from_mapping({name: self.p(name) for name in
                                  ("inertia", "viscous_damping", "coulomb_friction", "static_friction")})
        setpoint = self._control_value("setpoint")
        control = ControlParameters(self._control_value("sample_period"), self._control_value("kp"), setpoint,
                                    self.p("max_effort"), self._control_value("kd"), self.theory_delay()[0],
                                    self.p("position_quantum"))
        return disk, control, self.p("initial_position") - setpoint, self.p("velocity_amplitude")

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        """The followed controller's kp, kd, setpoint and sample_period and (realtime) the plant's measured delay
        (a status carries ``node`` = its publisher's name)."""
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            node = values.get("node")
            if node and node == self.plant_node:
                # the typical delay (a rare stall would pull the mean up); a plant without a median: its mean
                typical = values.get("delay_median", values.get("delay_mean", ""))
                self._on_plant_delay(from_text(typical, tolerant=True))
            if not node or node != self.controller_node:
                continue
            found = {}
            for name in ("kp", "kd", "setpoint", "sample_period"):
                value = from_text(values.get(name, ""), tolerant=True)
                if value is not None:
                    found[name] = value
            if found and found != {k: self.followed.get(k) for k in found}:
                self.followed.update(found)
                self._on_parameters([])

    def _on_plant_delay(self, delay: float | None) -> None:
        """A new measured delay: the theory is recomputed when it moved by more than 20 % (or 20 us).

        A delay beyond :data:`MAX_THEORY_DELAY` sample periods is not a loop's (a stalled controller, states
        from another source): the theory keeps the configured delay and the status says so.
        """
        if delay is None or delay < 0.0:
            return
        tau = self._control_value("sample_period")
        if delay > MAX_THEORY_DELAY * tau:
            if self.measured_delay is not None or not self.delay_refused:
                self.log_throttled("warn", "delay", f"measured loop delay {delay * 1e3:.3g} ms is more than "
                                   f"{MAX_THEORY_DELAY} sample periods: the theory keeps input_delay = "
                                   f"{self.p('input_delay'):g} s", 5.0)
            self.delay_refused = True
            if self.measured_delay is not None:
                self.measured_delay = None
                self._on_parameters([])
            return
        self.delay_refused = False
        old = self.measured_delay
        if old is None or abs(delay - old) > max(0.2 * old, 2e-5):
            self.measured_delay = float(f"{delay:.2g}")
            self.get_logger().info(f"theory uses the measured loop delay {self.measured_delay * 1e3:.3g} ms")
            self._on_parameters([])

    def _on_parameters(self, params: list) -> None:
        self.flush_states()  # in-process states from before the change belong to the run before it
        old_setpoint = self.logic.control.setpoint
        try:
            self.logic.set_parameters(*self._theory_inputs())
        except InputError as exc:  # e.g. a followed value the theory refuses: keep the last theory, say why
            self.log_throttled("error", "theory", f"theory not updated: {exc}", 5.0)
            return
        if self.logic.control.setpoint != old_setpoint:  # a new setpoint: a new run about it
            self.logic.estimator.setpoint = self.logic.control.setpoint
            self.logic.new_run()

    def take_state(self, data: bytes) -> None:
        """A serialized JointState from a plant in this process (``in_process_states``), estimated in batches."""
        queued = self._queued
        queued.append(data)
        if len(queued) >= STATE_BATCH:
            self.flush_states()

    def flush_states(self) -> None:
        """Estimate the states queued so far or waiting in the middleware (in order): in one numpy pass when
        they all share the first state's layout, carry the joint's effort and are finite, else one by one
        (counted, warned)."""
        queued = self._queued
        if self._states is not None:
            queued.extend(self._states.take_all())
        if not queued:
            return
        self._queued = []
        # the first is read and checked as usual: its layout, if it passed, is the one the others must share
        batch = self._reader.read_many(queued[1:]) if self._on_state(queued[0]) and len(queued) > 1 else None
        if batch is not None and batch.effort is not None and _finite(batch):
            n = len(batch.stamps_ns)
            self.logic.update_many(batch.stamps_ns, batch.position, batch.velocity or [None] * n, batch.effort)
            self.logic.command(batch.effort[-1], n)
            return
        for data in queued[1:]:
            self._on_state(data)

    def _on_state(self, data: bytes) -> bool:
        """One serialized state; False when it was dropped (counted and warned about)."""
        reading = self.joint_reading(data, self._reader, self.drops)
        if reading is None:
            return False
        stamp, x, v, effort = reading
        self.logic.update(stamp, x, v, effort)
        if effort is not None:
            self.logic.command(effort)
        elif self._commands is None:
            self.get_logger().info("the joint states carry no effort: listening to /effort_controller/commands")
            self._commands = self.create_subscription(Float64MultiArray, "/effort_controller/commands",
                                                      self._on_command, RELIABLE_ALL, raw=True)
        return True

    def _on_command(self, data: bytes) -> None:
        u = self.command_value(data, self.command_drops)
        if u is None:
            return
        self.logic.command(u)

    def _publish_diagnostics(self) -> DiagnosticArray:
        self.flush_states()
        values, agree = self.logic.report()
        env = values["envelope"]
        th = values["theory_envelope"] or "pending (being simulated)"
        if values["n_samples"] == 0:
            level, message = WARN, f"no state of '{self.joint}' yet"
        elif env == "undecided":
            level, message = OK, f"observed envelope undecided (95 % interval of q spans a class limit); theory {th}"
        elif agree is None:
            level, message = OK, f"observed {env}; theory {th}"
        elif agree:
            level, message = OK, f"observed {env} = theory {th}"
        else:
            level, message = ERROR, f"observed {env} but theory says {th}"
        if self.drops.total or self.command_drops.total:
            level = max(level, WARN)
            message += f"; dropped {self.drops.total} states, {self.command_drops.total} commands"
        if values.get("samples_missed"):
            level = max(level, WARN)
            message += f"; {values['samples_missed']} samples never arrived"
        if values.get("theory_error"):
            level = max(level, WARN)
            message += f"; {values['theory_error']}"
        for warning in values.get("warnings") or ():
            level = max(level, WARN)
            message += f"; {warning}"
        if values.get("n_runs", 1) > 1:
            message += f" (run {values['run']})"
        if self.recorder is not None:
            rec = self.recorder.status()
            if "bag_error" in rec:
                level = max(level, ERROR)
                message += f"; recording failed: {rec['bag_error']}"
        # the parameters the theory used, so a recorded bag carries them (sdfric analyze reads these)
        params = [*((name, self.p(name)) for name in TEXT_PARAMETERS),
                  *((name, self._control_value(name) if name in ("kp", "kd", "setpoint", "sample_period")
                     else self.theory_delay()[0] if name == "input_delay"
                     else self.p(SETTING_KEYS.get(name, name))) for name in LOOP_PARAMETERS)]
        delay, source = self.theory_delay()
        values["theory_delay"], values["theory_delay_source"] = delay, source
        items = [*self.identity(), ("joint", self.joint), *params, *values.items(), *self.drops.items(),
                 *self.command_drops.items("dropped_command"),
                 *(self.recorder.status().items() if self.recorder is not None else ())]
        msg = diagnostic_array(self, [status(f"monitor: {self.joint}", self.joint, level, message, items)])
        self.pub_diag.publish(msg)
        return msg

    def close(self) -> None:
        self.logic.background.close()
        msg = self._publish_diagnostics()
        if self.recorder is not None:
            self.recorder.record("/diagnostics", msg)  # the spin loop has ended: write it ourselves
            self.recorder.close()

    def destroy_node(self) -> None:
        if self._states is not None:
            self._states.destroy()
            self._states = None
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run("monitor", lambda argv: MonitorNode(), args, prepare=startup_checks("monitor", MONITOR))


if __name__ == "__main__":
    sys.exit(main())
