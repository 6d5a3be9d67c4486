"""Pure logic of the three nodes (plant, controller, monitor) -- no rclpy here.

The rclpy nodes (:mod:`sdfric_ros.ros.plant`, ``controller``, ``monitor``) are thin wrappers: they convert
messages to plain numbers, call these classes and publish what they return.
Everything here is testable without a ROS graph.

* :func:`pick_joint` / :func:`check_command` validate incoming data and raise
  :class:`Dropped` with a kind (``empty``, ``missing_joint``,
  ``length_mismatch``, ``non_finite``; ``malformed`` for bytes that are not the
  message) that the nodes count in diagnostics.
* :class:`PlantModel` holds the disk state and integrates it exactly with
  :func:`sdfric_ros.core.simulator.propagate` -- per lockstep sample (sim mode) or
  over any real elapsed time with the held torque (realtime mode).
* :class:`ControllerLogic` is the P law (:meth:`ControlParameters.command`) plus
  the one-command-per-sample bookkeeping of the sim-mode lockstep.
* :class:`PeriodStats` measures achieved periods (mean, p99, max, late, missed).
* :class:`MonitorLogic` runs :class:`~sdfric_ros.core.envelope.EnvelopeEstimator` on
  header stamps and compares it with :func:`sdfric_ros.core.point_analysis.analytic` and
  :func:`~sdfric_ros.core.point_analysis.predicted_envelope` (the same as ``sdfric analyze``).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sdfric_ros.bags.cdr import JointReading
from sdfric_ros.core.contracts import DECIDED_ENVELOPES
from sdfric_ros.core.envelope import EnvelopeEstimate, EnvelopeEstimator
from sdfric_ros.core.identification import Identification, Identifier, with_envelope
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState, delay_split
from sdfric_ros.core.loop_limits import eq24_applies, kp_cr_method
from sdfric_ros.core.loop_stability import loop_kp_max
from sdfric_ros.core.point_analysis import (MARGIN_KEYS, PredictedEnvelope, analytic, finite_or_none, margins,
                                            predicted_envelope)
from sdfric_ros.core.run_report import flatten, identification_keys, run_keys
from sdfric_ros.core.simulator import REVERSAL, STICK, CommandPipeline, Encoder, advance_interval, propagate

__all__ = ["DROP_KINDS", "Dropped", "pick_joint", "joint_values", "check_command", "DropCounter", "PlantModel", "stamp_ns",
           "PeriodStats", "ControllerLogic", "DelayStats", "Theory", "theory", "cheap_theory", "Background", "MonitorLogic"]

DROP_KINDS = ("empty", "missing_joint", "length_mismatch", "non_finite", "malformed")


class Dropped(ValueError):
    """An incoming message is unusable; ``kind`` is one of :data:`DROP_KINDS`."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind


def pick_joint(names: Sequence[str], position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float], joint: str) -> tuple[float, float | None, float | None]:
    """``(position, velocity or None, effort or None)`` of ``joint`` in a JointState's arrays.

    ``velocity`` and ``effort`` may be empty (sensor_msgs/JointState allows it);
    otherwise every array must have one entry per name.

    >>> pick_joint(["a", "disk_joint"], [1.0, 2.0], [], [0.1, 0.2], "disk_joint")
    (2.0, None, 0.2)
    >>> try:
    ...     pick_joint(["a"], [1.0], [], [], "disk_joint")
    ... except Dropped as exc:
    ...     print(exc.kind, "-", exc)
    missing_joint - JointState has no joint 'disk_joint' (names: a)
    """
    index = list(names).index(joint) if joint in names else -1

    def at(array: Sequence[float]) -> float | None:
        return float(array[index]) if 0 <= index < len(array) else None
    reading = JointReading(0, len(names), index, len(position), len(velocity), len(effort), at(position),
                           at(velocity), at(effort))
    return joint_values(reading, joint, names)


def joint_values(reading: JointReading, joint: str, names: Sequence[str] | None = None
                 ) -> tuple[float, float | None, float | None]:
    """The checked ``(position, velocity or None, effort or None)`` of one joint's reading (:class:`Dropped` if
    unusable); ``names`` only for the message of a missing joint."""
    r = reading
    if r.n_names == 0 or r.n_position == 0:
        raise Dropped("empty", "JointState with empty name or position array")
    if r.n_position != r.n_names or r.n_velocity not in (0, r.n_names) or r.n_effort not in (0, r.n_names):
        raise Dropped("length_mismatch", f"JointState arrays of mismatched length: {r.n_names} names, "
                                         f"{r.n_position} positions, {r.n_velocity} velocities, "
                                         f"{r.n_effort} efforts")
    if r.index < 0:
        shown = f" (names: {', '.join(list(names)[:8])})" if names is not None else ""
        raise Dropped("missing_joint", f"JointState has no joint {joint!r}{shown}")
    x, v, e = r.position, r.velocity, r.effort
    if not math.isfinite(x) or (v is not None and not math.isfinite(v)) or (e is not None and not math.isfinite(e)):
        raise Dropped("non_finite", f"JointState of {joint!r} is not finite: position {x}, velocity {v}, "
                                    f"effort {e}")
    return x, v, e


def check_command(data: Sequence[float], n_joints: int = 1) -> float:
    """The torque of a Float64MultiArray command ``data=[u]`` (one entry per driven joint)."""
    if len(data) == 0:
        raise Dropped("empty", "command with an empty data array")
    if len(data) != n_joints:
        raise Dropped("length_mismatch", f"command with {len(data)} entries, expected {n_joints}")
    u = float(data[0])
    if not math.isfinite(u):
        raise Dropped("non_finite", f"command {u} is not finite")
    return u


class DropCounter:
    """Counts dropped messages per kind (reported as ``dropped_<kind>`` diagnostics keys)."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()

    def add(self, kind: str) -> None:
        self.counts[kind] += 1

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def items(self, prefix: str = "dropped") -> list[tuple[str, str]]:
        return [(f"{prefix}_{k}", str(self.counts.get(k, 0))) for k in DROP_KINDS]


# --- plant ---------------------------------------------------------------------------------------

class PlantModel:
    """The disk, integrated exactly with the applied torque (never an ODE step), behind the drive's input delay
    and its encoder.

    Sim mode: :meth:`step` takes the command of the current sample and advances one sampling period --
    the command acts ``input_delay`` after the sample (:class:`~sdfric_ros.core.simulator.CommandPipeline`,
    :func:`~sdfric_ros.core.simulator.advance_interval`: exactly what
    :func:`~sdfric_ros.core.simulator.simulate` does, so the lockstep loop reproduces it sample for sample).
    Realtime mode: :meth:`advance_to` integrates over any elapsed time with the held torque; :meth:`hold`
    queues a command to act ``input_delay`` after it arrived.  :meth:`reading` is the position the encoder
    reports (quantum, noise), :attr:`guard` the divergence guard (torque off beyond the limits).

    >>> from sdfric_ros.core.simulator import simulate
    >>> disk, ctrl, init = DiskParameters(7.58e-5, 1e-4, 1.05e-2), ControlParameters(2e-3, 0.5), InitialState(0.4)
    >>> plant = PlantModel(disk, init, 2e-3)
    >>> for _ in range(100):
    ...     plant.step(ctrl.command(plant.x))
    >>> bool(plant.x == simulate(disk, ctrl, init, 0.2).x[-1])
    True
    """

    def __init__(self, disk: DiskParameters, initial: InitialState, sample_period: float, *,
                 input_delay: float = 0.0, encoder: Encoder | None = None,
                 position_limit: float = math.inf, velocity_limit: float = math.inf) -> None:
        self.disk = disk
        self.sample_period = float(sample_period)
        self.input_delay = float(input_delay)
        self.encoder = encoder or Encoder()
        self.position_limit, self.velocity_limit = float(position_limit), float(velocity_limit)
        self.pipeline = CommandPipeline(*delay_split(self.input_delay, self.sample_period))
        self.queue: deque[tuple[float, float]] = deque()  # realtime: (time it acts [s], torque)
        self.j = 0
        self.t = 0.0
        self.u = 0.0  # the torque acting now
        self.applied = 0.0  # the torque acting at the end of the interval that ended at t (JointState effort)
        self.n_reversals = 0
        self.n_sticks = 0
        self.guard: str | None = None  # why the divergence guard turned the torque off (None: not tripped)
        self.reset(initial)

    def reset(self, initial: InitialState) -> None:
        """Back to the initial state (time goes on): no command on its way, the guard cleared."""
        self.x = float(initial.position)
        self.v = float(initial.velocity)
        self.pipeline.clear()
        self.queue.clear()
        self.u = 0.0
        self.guard = None
        self._reading: float | None = None

    def reading(self) -> float:
        """The encoder's position at the current instant (read once per instant: a re-sent state repeats it)."""
        if self._reading is None:
            self._reading = self.encoder.read(self.x)
        return self._reading

    def _count(self, kinds) -> None:
        for kind in kinds:
            if kind == REVERSAL:
                self.n_reversals += 1
            elif kind == STICK:
                self.n_sticks += 1

    def _check_guard(self) -> None:
        if self.guard is None and not (abs(self.x) <= self.position_limit and abs(self.v) <= self.velocity_limit):
            self.guard = (f"|x| = {abs(self.x):.3g} rad > position_limit = {self.position_limit:g}"
                          if not abs(self.x) <= self.position_limit else
                          f"|v| = {abs(self.v):.3g} rad/s > velocity_limit = {self.velocity_limit:g}")

    def _integrate(self, u: float, dt: float) -> None:
        if self.guard is not None:
            u = 0.0
        d = self.disk
        self.x, self.v, _, _, kind, _ = propagate(self.x, self.v, u, dt, d.inertia, d.viscous_damping,
                                                  d.coulomb_friction, d.static_friction)
        self._count((kind,))
        self._check_guard()

    def step(self, u: float) -> None:
        """Sim mode: the command ``u`` of sample j; integrate [t_j, t_{j+1}) and move to sample j + 1."""
        before, after = self.pipeline.push(u)
        offset = self.pipeline.offset
        if self.guard is not None:
            before = after = 0.0
        self.x, self.v, events = advance_interval(self.x, self.v, before, after, offset, self.sample_period,
                                                  self.disk)
        self._count(kind for _, kind, _ in events)
        self._check_guard()
        self.u = self.applied = 0.0 if self.guard is not None else after
        self.j += 1
        self.t = self.j * self.sample_period
        self._reading = None

    def advance_to(self, t: float) -> None:
        """Realtime mode: integrate from the current time to ``t`` [s]; queued commands act at their times."""
        while self.queue and self.queue[0][0] <= t:
            t_act, u = self.queue.popleft()
            if t_act > self.t:
                self._integrate(self.u, t_act - self.t)
                self.t = t_act
            self.u = u
        dt = t - self.t
        if dt > 0.0:
            self._integrate(self.u, dt)
            self.t = t
        self.applied = 0.0 if self.guard is not None else self.u
        self._reading = None

    def hold(self, u: float, arrived: float | None = None) -> float:
        """Realtime mode: a new command that arrived at ``arrived`` [s] (default: now, :attr:`t`); it acts
        ``input_delay`` later (call :meth:`advance_to` first).  Returns the time it acts."""
        t_act = (self.t if arrived is None else arrived) + self.input_delay
        if self.input_delay <= 0.0:
            self.u = u
        else:
            self.queue.append((t_act, u))
        return t_act


def stamp_ns(t: float) -> int:
    """Seconds to integer nanoseconds (header stamps)."""
    return int(round(t * 1e9))


# --- controller ----------------------------------------------------------------------------------

class PeriodStats:
    """Achieved tick periods: mean, p99, max, late ticks (> 1.5 tau) and missed ticks."""

    def __init__(self, nominal: float, window: int = 20000) -> None:
        self.nominal = float(nominal)
        self.periods: deque[float] = deque(maxlen=window)
        self.late = 0
        self.missed = 0
        self.ticks = 0
        self._last: float | None = None

    def tick(self, t: float) -> float | None:
        """Record a tick at time ``t`` [s]; returns the period since the previous tick."""
        self.ticks += 1
        last, self._last = self._last, t
        if last is None:
            return None
        period = t - last
        self.periods.append(period)
        if period > 1.5 * self.nominal:
            self.late += 1
            self.missed += max(0, int(round(period / self.nominal)) - 1)
        return period

    def summary(self) -> dict[str, float | None]:
        if not self.periods:
            return {"period_mean": None, "period_p99": None, "period_max": None}
        a = np.fromiter(self.periods, dtype=float)
        return {"period_mean": float(a.mean()), "period_p99": float(np.percentile(a, 99)),
                "period_max": float(a.max())}


class ControllerLogic:
    """The P/PD law and the sim-mode rule "exactly one command per state sample".

    In sim mode the tick *is* the arrival of a new state sample: the plant
    publishes x(t_j) stamped t_j = j tau and waits, so a command is computed
    from each new stamp exactly once (a re-sent state with the same stamp gets
    no second command), and never from an older state.  The derivative term uses the
    previous sample's position (``x^_{-1} = x^_0``: none on the first sample, or after the plant
    restarted).
    """

    def __init__(self, control: ControlParameters) -> None:
        self.control = control
        self.last_stamp: int | None = None
        self.previous: float | None = None  # the position of the previous sample (PD)
        self.off_grid = 0
        self.time_jumps = 0

    def command(self, x: float) -> float:
        """The command from the position ``x`` of a new sample (remembered for the next derivative)."""
        u = self.control.command(x, self.previous)
        self.previous = x
        return u

    def sim_tick(self, stamp: int, x: float) -> float | None:
        """The command for the state sample stamped ``stamp`` [ns], or None if it was already served."""
        last = self.last_stamp
        if last is not None:
            if stamp == last:
                return None
            if stamp < last:  # the plant restarted: a new run
                self.time_jumps += 1
                self.previous = None
            else:
                step = (stamp - last) * 1e-9
                if abs(step - self.control.sample_period) > 1e-6 * self.control.sample_period + 2e-9:
                    self.off_grid += 1
        self.last_stamp = stamp
        return self.command(x)


class DelayStats:
    """The loop's measured input delay: a command's application time minus its state sample's stamp [s]."""

    def __init__(self, window: int = 20000) -> None:
        self.delays: deque[float] = deque(maxlen=window)
        self.count = 0

    def add(self, delay: float) -> None:
        self.delays.append(delay)
        self.count += 1

    def summary(self) -> dict[str, float | None]:
        if not self.delays:
            return {"delay_mean": None, "delay_p99": None, "delay_max": None}
        a = np.fromiter(self.delays, dtype=float)
        return {"delay_mean": float(a.mean()), "delay_p99": float(np.percentile(a, 99)), "delay_max": float(a.max())}


# --- monitor -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Theory:
    """The theory for one parameter set: the analytic keys and the envelope predicted from ``|x0|``."""

    keys: dict
    predicted: PredictedEnvelope

    @property
    def envelope(self) -> str:
        return self.predicted.envelope


def theory(disk: DiskParameters, control: ControlParameters, x0: float, velocity_amplitude: float) -> Theory:
    """``analytic`` for these parameters and the envelope predicted for the initial amplitude ``x0``."""
    return Theory(dict(analytic("monitor", disk, control, x0, velocity_amplitude)),
                  predicted_envelope(disk, control, x0))


def cheap_theory(disk: DiskParameters, control: ControlParameters) -> bool:
    """Whether the theory is closed form (the paper's loop, quantum aside): else it simulates (about a second)."""
    return eq24_applies(control, disk)


class Background:
    """Values computed on one worker thread, so that a node's executor never waits for a slow theory.

    :meth:`get` returns the value for ``key`` once computed, None while it is being computed (the
    first call submits ``compute``).  The most recent :data:`size` values are kept.

    >>> bg = Background()
    >>> bg.get(("k",), lambda: 42) is None or True, bg.wait(("k",))
    (True, 42)
    """

    size = 16

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="theory")
        self._values: dict = {}
        self._pending: dict = {}

    def get(self, key, compute):
        """The value of ``key`` (a tuple whose first item names the kind), None while computing.  Submitting a
        key cancels the not yet started ones of its kind: only the newest inputs are worth computing."""
        if key in self._values:
            return self._values[key]
        future = self._pending.get(key)
        if future is None:
            for other, f in list(self._pending.items()):
                if other[0] == key[0] and f.cancel():
                    del self._pending[other]
            self._pending[key] = self._pool.submit(compute)
            return None
        if not future.done():
            return None
        del self._pending[key]
        if future.cancelled():
            return None
        error = future.exception()
        value = error if error is not None else future.result()
        self._values[key] = value
        while len(self._values) > self.size:
            self._values.pop(next(iter(self._values)))
        return value

    def wait(self, key, timeout: float | None = None):
        """The value for ``key`` (already submitted), waiting for it."""
        if key in self._pending:
            self._pending[key].exception(timeout)
        return self.get(key, lambda: None)

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


def analytic_inputs_check(disk: DiskParameters, control: ControlParameters) -> None:
    """What the extended theory refuses, raised now (not later on the worker): e.g. a delay of > 100 periods."""
    loop_kp_max(disk, control.sample_period, control.kd, control.input_delay)


class MonitorLogic:
    """Envelope estimation on header stamps (runs, noise, intervals), identification and margins, beside the
    theory for the current parameters -- the keys of ``sdfric analyze`` (:mod:`sdfric_ros.core.run_report`).

    ``hysteresis`` 0 and ``noise`` < 0 are automatic (estimated from the data); ``on_grid`` (sim mode: the
    stamps are j tau) counts the samples that never arrived.  The estimator is fed the times
    ``(stamp - first stamp) * 1e-9`` -- what ``sdfric analyze`` computes from a bag -- so both give the same
    numbers for the same data.
    """

    def __init__(self, disk: DiskParameters, control: ControlParameters, x0: float, velocity_amplitude: float,
                 hysteresis: float = 0.0, rest_time: float = 0.05, on_grid: bool = False,
                 noise: float = -1.0) -> None:
        self.hysteresis, self.rest_time, self.noise = hysteresis, rest_time, noise
        self.on_grid = on_grid  # sim mode: stamps are j tau, so a skipped j is a lost sample
        self.background = Background()
        self.set_parameters(disk, control, x0, velocity_amplitude)
        self.reset()

    def set_parameters(self, disk: DiskParameters, control: ControlParameters, x0: float,
                       velocity_amplitude: float) -> None:
        """New theory inputs (validated: a ParameterError leaves the old ones).  The paper's loop is computed at
        once; an extended loop's simulated theory on the background thread (:attr:`theory` None meanwhile)."""
        if not cheap_theory(disk, control):
            analytic_inputs_check(disk, control)
        self.disk, self.control, self.x0, self.velocity_amplitude = disk, control, x0, velocity_amplitude
        if cheap_theory(disk, control):
            self._theory = theory(disk, control, x0, velocity_amplitude)
        else:
            self._theory = None
            self._slow(("theory", disk, control, x0, velocity_amplitude),
                       lambda: theory(disk, control, x0, velocity_amplitude))

    def _slow(self, key, compute):
        """A slow value (None while computing); an exception in it is logged by the node as None."""
        value = self.background.get(key, compute)
        return None if isinstance(value, BaseException) else value

    @property
    def theory(self) -> Theory | None:
        """The theory of the current inputs; None while an extended loop's is being computed."""
        if self._theory is not None:
            return self._theory
        return self._slow(("theory", self.disk, self.control, self.x0, self.velocity_amplitude), lambda: None)

    def reset(self) -> None:
        self.estimator = EnvelopeEstimator(self.control.setpoint, self.hysteresis or None, self.rest_time,
                                           noise=self.noise if self.noise >= 0.0 else None)
        self.identifier = Identifier()
        self.t0: int | None = None
        self.last_stamp: int | None = None
        self.out_of_order = 0
        self.last_x: float | None = None
        self.last_command: float | None = None
        self.n_commands = 0
        self.samples_missed = 0
        self._runs = 1

    def new_run(self) -> None:
        """A reset seen outside the data (the plant's ``/plant/reset``): the next sample starts a run."""
        self.estimator.start_run()
        self.identifier.break_run()

    def update(self, stamp: int, x: float, v: float | None = None, effort: float | None = None) -> None:
        """Feed one sample; ``stamp`` is the header stamp [ns] (never the arrival time).

        On the sim-mode grid (``on_grid``) the samples between two consecutive stamps that never
        arrived are counted in ``samples_missed`` (a reader that lagged too far behind the
        publisher's history loses samples silently in the middleware otherwise).
        """
        if self.t0 is None:
            self.t0 = stamp
        if self.last_stamp is not None and stamp <= self.last_stamp:
            self.out_of_order += 1  # repeated (re-sent) or older stamp: the estimator ignores it
            return
        if self.on_grid and self.last_stamp is not None:
            tau_ns = self.control.sample_period * 1e9
            self.samples_missed += max(0, round(stamp / tau_ns) - round(self.last_stamp / tau_ns) - 1)
        self.last_stamp = stamp
        self.last_x = x
        t = (stamp - self.t0) * 1e-9
        self.estimator.update(t, x)
        if self.estimator.n_runs != self._runs:  # the estimator started a run (a reset in the data)
            self._runs = self.estimator.n_runs
            self.identifier.break_run()
        self.identifier.update(t, x, v, effort)

    def command(self, u: float) -> None:
        self.last_command = u
        self.n_commands += 1

    def estimate(self) -> EnvelopeEstimate:
        return self.estimator.estimate()

    def identification(self, e: EnvelopeEstimate) -> Identification:
        ident = self.identifier.result()
        return with_envelope(ident, e.r, e.r_ci, e.delta, e.delta_ci, self.control.kp, self.control.sample_period)

    def report(self) -> tuple[dict, bool | None]:
        """The diagnostics key/values and whether observation and theory agree (None: undecided yet).

        The current run is reported.  The predicted envelope is classified from the measured first
        amplitude once there is one (as ``sdfric analyze`` does), from ``|x0|`` before; ``agree`` is
        decided only for a confident class (``undecided`` never disagrees).
        """
        e = self.estimate()
        disk, control = self.disk, self.control
        cheap = cheap_theory(disk, control)
        full = self.theory
        th = full.predicted if full is not None else None
        if e.amplitudes:
            first = e.amplitudes[0]
            th = predicted_envelope(disk, control, first) if cheap else self._slow(
                ("envelope", disk, control, float(f"{first:.4g}")), lambda: predicted_envelope(disk, control, first))
        agree = (e.envelope == th.envelope) if th is not None and e.envelope in DECIDED_ENVELOPES else None
        kp = self.control.kp
        ident = self.identification(e)
        identified = identification_keys(ident)
        if ident.identified and ident.inertia > 0 and (ident.viscous_damping or 0) >= 0 \
                and (ident.coulomb_friction or 0) >= 0:
            fs = self.disk.static_friction if self.disk.has_stiction else None
            disk = DiskParameters(ident.inertia, ident.viscous_damping, ident.coulomb_friction,
                                  fs if fs is not None and fs >= ident.coulomb_friction else None)
        first = e.amplitudes[0] if e.amplitudes else self.x0
        out = {
            **run_keys(e, kp, self.t0),
            "n_runs": self.estimator.n_runs, "n_samples": self.estimator.n,
            "t_last": None if self.last_stamp is None or self.t0 is None else (self.last_stamp - self.t0) * 1e-9,
            "last_position": self.last_x, "last_command": self.last_command, "n_commands": self.n_commands,
            "repeated_stamps": self.out_of_order, "samples_missed": self.samples_missed if self.on_grid else None,
            "theory_envelope": th.envelope if th is not None else None,
            "theory_r": finite_or_none(th.r) if th is not None else None,
            "theory_c": finite_or_none(th.c) if th is not None else None,
            "theory_delta": finite_or_none(th.delta) if th is not None else None,
            "theory_pending": full is None,
        }
        for key in ("theta", "p", "sigma", "rho", "vartheta", "region", "frictionless_stable", "df_stable",
                    "coulomb_stable", "x0_cr", "kp_cr", "kp_max", "kp_passivity", "rest_band"):
            out[f"theory_{key}"] = full.keys[key] if full is not None else None
        out["theory_kp_cr_method"] = kp_cr_method(control, self.disk)
        out.update(flatten("identified", identified))
        out["margins_disk"] = "identified" if disk is not self.disk else "configured"
        va = self.velocity_amplitude
        found = margins(disk, control, first, va) if cheap_theory(disk, control) else self._slow(
            ("margins", disk, control, float(f"{abs(first):.4g}"), va), lambda: margins(disk, control, first, va))
        out.update(flatten("margins", dict(found) if found is not None else {k: None for k in MARGIN_KEYS}))
        out["agree"] = agree
        return out, agree
