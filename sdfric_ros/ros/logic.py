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
* :class:`PeriodStats` measures achieved periods (mean, p99, max, late, missed) over a :class:`SlidingWindow`
  (a numpy ring buffer: summarised on the loop's thread in a tenth of a deque's time).
* :class:`DelayStats` measures the loop's delay (realtime: state sample -> torque at the disk).
* The monitor's :class:`MonitorLogic` is in :mod:`sdfric_ros.ros.monitor_logic`: not imported here, so that
  plant and controller load neither the estimator nor scipy (a lighter process starts and exits faster).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from typing import Sequence

import numpy as np

from sdfric_ros.bags.joint_reader import JointReading
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState, delay_split
from sdfric_ros.core.simulator import REVERSAL, STICK, CommandPipeline, Encoder, advance_interval, propagate

__all__ = ["DROP_KINDS", "Dropped", "pick_joint", "joint_values", "check_command", "DropCounter", "PlantModel", "stamp_ns",
           "SlidingWindow", "PeriodStats", "ControllerLogic", "DelayStats"]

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

class SlidingWindow:
    """The last ``capacity`` values in a numpy ring buffer: O(1) to add, and a summary without copying.

    The nodes summarise their periods and delays in every /diagnostics message, on the loop's own thread; over
    a deque of 20,000 values that took 0.7 ms per summary (``np.fromiter`` and ``np.percentile``), a stall of
    the realtime loop every ``diagnostic_period``.  Here it takes a tenth of that: the order of the values
    does not matter for a mean, a maximum or order statistics, which :func:`numpy.partition` finds in O(n).

    >>> w = SlidingWindow(3)
    >>> for value in (5.0, 1.0, 2.0, 4.0):
    ...     w.add(value)
    >>> len(w), w.mean(), w.max(), w.quantiles(50.0)
    (3, 2.3333333333333335, 4.0, [2.0])
    """

    def __init__(self, capacity: int) -> None:
        self._values = np.empty(int(capacity))
        self._next = 0
        self._full = False

    def __len__(self) -> int:
        return self._values.size if self._full else self._next

    def add(self, value: float) -> None:
        self._values[self._next] = value
        self._next += 1
        if self._next == self._values.size:
            self._next, self._full = 0, True

    def _filled(self) -> np.ndarray:
        return self._values if self._full else self._values[:self._next]

    def mean(self) -> float:
        return float(self._filled().mean())

    def max(self) -> float:
        return float(self._filled().max())

    def quantiles(self, *percents: float) -> list[float]:
        """The percentiles of the window, interpolated as :func:`numpy.percentile` does (method "linear")."""
        values = self._filled()
        n = values.size
        positions = [(n - 1) * q / 100.0 for q in percents]
        ranks = sorted({r for h in positions for r in (math.floor(h), min(math.floor(h) + 1, n - 1))})
        ordered = np.partition(values, ranks)
        out = []
        for h in positions:
            lo = math.floor(h)
            hi = min(lo + 1, n - 1)
            out.append(float(ordered[lo] + (h - lo) * (ordered[hi] - ordered[lo])))
        return out


class PeriodStats:
    """Achieved tick periods: mean, p99, max (of the last ``window``), late ticks (> 1.5 tau) and missed ticks."""

    def __init__(self, nominal: float, window: int = 20000) -> None:
        self.nominal = float(nominal)
        self.periods = SlidingWindow(window)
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
        self.periods.add(period)
        if period > 1.5 * self.nominal:
            self.late += 1
            self.missed += max(0, int(round(period / self.nominal)) - 1)
        return period

    def summary(self) -> dict[str, float | None]:
        w = self.periods
        if not len(w):
            return {"period_mean": None, "period_p99": None, "period_max": None}
        return {"period_mean": w.mean(), "period_p99": w.quantiles(99.0)[0], "period_max": w.max()}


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
        self.delays = SlidingWindow(window)
        self.count = 0

    def add(self, delay: float) -> None:
        self.delays.add(delay)
        self.count += 1

    def summary(self) -> dict[str, float | None]:
        """Mean, median, p99 and max [s]; the median is the typical delay, robust to a rare stall (one command
        held back 300 ms moves the mean of a few hundred by a millisecond, the median not at all)."""
        w = self.delays
        if not len(w):
            return {"delay_mean": None, "delay_median": None, "delay_p99": None, "delay_max": None}
        median, p99 = w.quantiles(50.0, 99.0)
        return {"delay_mean": w.mean(), "delay_median": median, "delay_p99": p99, "delay_max": w.max()}

