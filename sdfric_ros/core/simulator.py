"""Exact event-driven simulation of the sampled disk with viscous damping and Coulomb friction.

With the torque ``u`` held by the zero-order hold, a slip phase in direction
``s = sgn(v)`` is linear and solved in closed form::

    b > 0:  v(t) = w + (v0 - w) e^{-beta t},  w = (u - fC s)/b
            x(t) = x0 + w t + (v0 - w) (1 - e^{-beta t}) / beta
    b = 0:  v(t) = v0 + a t,  x(t) = x0 + v0 t + a t^2 / 2,  a = (u - fC s)/m

(evaluated in the cancellation-free form of :mod:`sdfric_ros.core.exponential`, which
holds both cases in one expression).

The velocity reaches zero (closed-form time) only where the net force opposes
the motion.  At zero velocity the disk sticks if ``|u| <= fC`` -- until the
next sample, where the test is repeated with the new command -- and otherwise
restarts in the direction of ``sgn(u)``.  After a restart the net force points
along the motion, so an interval holds at most one zero-velocity event.  No
ODE solver and no smoothed sign function is involved: those cannot stick.

Examples
--------
>>> from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
>>> disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2)
>>> run = simulate(disk, ControlParameters(2e-3, 0.5), InitialState(0.4, 0.0), duration=5.0)
>>> str(run.outcome), round(run.t_rest, 3), abs(run.x_rest) <= disk.coulomb_friction / 0.5
('rest', 1.319, True)
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from sdfric_ros.core.contracts import Outcome
from sdfric_ros.core.errors import ParameterError
from sdfric_ros.core.parameters import LIMITS, ControlParameters, DiskParameters, InitialState, check_real, quantize

__all__ = ["EventKind", "REVERSAL", "STICK", "SLIP", "Event", "propagate", "advance_interval", "CommandPipeline",
           "Encoder", "SimulationResult", "simulate",
           "classify_outcome", "n_samples_for", "check_samples", "DIVERGED", "MAX_SAMPLES"]


from sdfric_ros.core.slip import (REVERSAL, SLIP, STICK, Event, EventKind, advance_interval,  # noqa: F401
                                   propagate)


class CommandPipeline:
    """The commands on their way to the disk: the one computed at t_j acts from ``t_j + d`` (d = n tau + offset).

    :meth:`push` takes the command of sample j and returns the torques of the interval ``[t_j, t_{j+1})``:
    ``c_{j-n-1}`` before ``t_j + offset`` and ``c_{j-n}`` after (0 before the first command acts).

    >>> line = CommandPipeline(1, 0.0)  # one whole sample of delay
    >>> line.push(1.0), line.push(2.0), line.pending()
    ((0.0, 0.0), (0.0, 1.0), [1.0, 2.0])
    """

    def __init__(self, n: int, offset: float) -> None:
        self.n, self.offset = int(n), float(offset)
        self.history: deque[float] = deque([0.0] * (self.n + 1), maxlen=self.n + 2)

    def push(self, command: float) -> tuple[float, float]:
        """Take the command of the next sample.

        Parameters
        ----------
        command : float
            c_j [N m].

        Returns
        -------
        (float, float)
            The torques of ``[t_j, t_{j+1})``: ``c_{j-n-1}`` before ``t_j + offset``, ``c_{j-n}`` after.
        """
        h = self.history
        h.append(command)  # now h[-1] = c_j, h[0] = c_{j-n-1}
        return h[0], h[1]

    def pending(self) -> list[float]:
        """The commands that still act at or after the current sample (the held one included).

        Returns
        -------
        list of float
            [N m], oldest first.
        """
        h = list(self.history)
        return h[1:] if self.offset == 0.0 else h

    def clear(self) -> None:
        """No command on its way any more (a reset)."""
        self.history = deque([0.0] * (self.n + 1), maxlen=self.n + 2)

    def settled(self, limit: float) -> bool:
        """Whether every command still acting has ``|c| <= limit``.

        Parameters
        ----------
        limit : float
            [N m] (the static friction: within it the disk stays stuck).

        Returns
        -------
        bool
        """
        return all(abs(c) <= limit for c in self.pending())


class Encoder:
    """The position the controller sees: ``q floor((x + noise)/q + 1/2)`` with Gaussian noise of std ``noise``.

    ``quantum`` 0 and ``noise`` 0 is the exact angle.  The noise is drawn from
    ``numpy.random.default_rng(seed)``, one standard normal per reading, so the plant node and
    :func:`simulate` see the same sequence.

    >>> Encoder(1e-3).read(0.0123456), Encoder().read(0.0123456)
    (0.012, 0.0123456)
    """

    def __init__(self, quantum: float = 0.0, noise: float = 0.0, seed: int = 0) -> None:
        self.quantum, self.noise, self.seed = float(quantum), float(noise), int(seed)
        self.rng = np.random.default_rng(self.seed) if self.noise > 0.0 else None

    @property
    def exact(self) -> bool:
        return self.quantum == 0.0 and self.noise == 0.0

    def read(self, x: float) -> float:
        """One reading (one noise draw when noisy).

        Parameters
        ----------
        x : float
            The true angle [rad].

        Returns
        -------
        float
            What the controller sees [rad].
        """
        if self.rng is not None:
            x = x + self.noise * float(self.rng.standard_normal())
        return quantize(x, self.quantum)


@dataclass
class SimulationResult:
    """Sampled trajectory of one run: ``t, x, v`` at every sampling instant and ``u`` the command computed there.

    Without input delay ``u[j]`` is the torque held over ``[t_j, t_{j+1})``; with delay it acts from
    ``t_j + d`` (:meth:`torque_schedule`).  ``measured`` is what the controller saw (quantized, noisy) --
    None where it saw the exact angle.
    """

    disk: DiskParameters
    control: ControlParameters
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    u: np.ndarray
    events: list[Event] = field(default_factory=list)
    at_rest: bool = False  # stuck with |u| <= fS at the end: it stays there for ever
    diverged: bool = False  # |x| or |v| passed DIVERGED: integration stopped there (the arrays end there)
    measured: np.ndarray | None = None

    @property
    def x_measured(self) -> np.ndarray:
        """The positions the controller saw (the exact ones without quantization or noise)."""
        return self.x if self.measured is None else self.measured

    def torque_schedule(self, j: int) -> tuple[float, float, float]:
        """The torques acting over the interval after sample j.

        Parameters
        ----------
        j : int
            The sample.

        Returns
        -------
        (float, float, float)
            ``(u_before, u_after, offset)``: the torques [N m] over ``[t_j, t_j + offset)`` and
            ``[t_j + offset, t_{j+1})``, and the offset [s].
        """
        n, offset = self.control.delay_split()
        before = float(self.u[j - n - 1]) if j - n - 1 >= 0 else 0.0
        after = float(self.u[j - n]) if j - n >= 0 else 0.0
        return before, after, offset

    @property
    def n_samples(self) -> int:
        return int(self.t.size)

    @property
    def n_reversals(self) -> int:
        return sum(1 for e in self.events if e.kind == REVERSAL)

    @property
    def last_zero_velocity(self) -> Event | None:
        zeros = [e for e in self.events if e.kind in (REVERSAL, STICK)]
        return zeros[-1] if zeros else None

    @property
    def t_rest(self) -> float | None:
        """The last zero-velocity instant if the run ended at rest, else None."""
        if not self.at_rest:
            return None
        last = self.last_zero_velocity
        return last.t if last is not None else 0.0

    @property
    def x_rest(self) -> float | None:
        return float(self.x[-1]) if self.at_rest else None

    @property
    def outcome(self) -> Outcome:
        """``rest``, ``growing``, ``limit_cycle`` or ``undecided`` (see :func:`classify_outcome`)."""
        return classify_outcome(self)

    def dense(self, times: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact positions and velocities at arbitrary times inside the run (closed form from the samples).

        Parameters
        ----------
        times : array_like
            [s], within ``[0, t[-1]]``.

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            Angles [rad] and velocities [rad/s] at ``times``.
        """
        times = np.asarray(times, dtype=float)
        tau = self.control.sample_period
        index = np.clip(np.floor(times / tau + 1e-9).astype(np.int64), 0, self.n_samples - 1)
        xs = np.empty_like(times)
        vs = np.empty_like(times)
        for k, (tq, j) in enumerate(zip(times.tolist(), index.tolist())):
            dt = tq - float(self.t[j])
            if dt <= 0.0:
                xs[k], vs[k] = self.x[j], self.v[j]
                continue
            before, after, offset = self.torque_schedule(j)
            if offset >= dt:  # the switch comes after tq: only the earlier torque acts
                after, offset = before, 0.0
            xs[k], vs[k], _ = advance_interval(float(self.x[j]), float(self.v[j]), before, after, offset, dt,
                                               self.disk)
        return xs, vs


def _filled(n: int, values: list[float]) -> np.ndarray:
    """An array of length n: the computed values, then the last one repeated (the disk at rest)."""
    out = np.empty(n)
    k = len(values)
    out[:k] = values
    out[k:] = values[-1]
    return out


def simulate(disk: DiskParameters, control: ControlParameters, initial: InitialState,
             duration: float, *, stop_at_rest: bool = True, position_noise: float = 0.0,
             noise_seed: int = 0) -> SimulationResult:
    """Exact simulation of Eq. 1 from ``initial`` over ``duration`` seconds.

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
        With every extension: static friction (``disk.static_friction``), PD (``control.kd``), input delay
        (``control.input_delay``) and the encoder quantum (``control.position_quantum``).
    initial : InitialState
    duration : float
        Simulated time [s] >= 0; every sampling instant ``j tau <= duration`` is returned.
    stop_at_rest : bool
        Once the disk sticks at a sampling instant with every command still to act within ``+-fS`` (and
        the derivative term zero) nothing changes any more; with True the remaining samples are filled
        without integrating.
    position_noise, noise_seed : float, int
        Gaussian noise [rad] on the position the controller sees (before quantization), drawn as
        :class:`Encoder` does -- the plant node's ``position_noise``/``noise_seed``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ParameterError
        duration negative or not finite.

    Notes
    -----
    The lockstep plant node steps the same :func:`advance_interval` with the same
    :class:`CommandPipeline`, so the ROS loop reproduces this sample for sample.  With the defaults
    (fS = fC, kd = d = q = 0, no noise) every interval is one :func:`propagate` with the P law's torque:
    the paper's loop, bit for bit.

    Long on purpose: the sample loop is one body (measure, command, rest test, one or two closed-form
    pieces, their events) that the compiled batch kernel repeats operation for operation; its hot values
    stay local variables (a helper per interval would pass a dozen of them each sample).
    """
    duration = check_real("duration", duration, low=0.0)
    position_noise = LIMITS["position_noise"].check(position_noise, "position_noise")
    tau = control.sample_period
    n = check_samples(duration, tau)
    m, b, fc, fs = disk.inertia, disk.viscous_damping, disk.coulomb_friction, disk.static_friction
    encoder = Encoder(control.position_quantum, position_noise, noise_seed)
    exact = encoder.exact
    n_delay, offset = control.delay_split()
    delayed = control.input_delay > 0.0
    pipeline = CommandPipeline(n_delay, offset)
    pd = control.kd != 0.0
    law = control.command
    xs: list[float] = []
    vs: list[float] = []
    us: list[float] = []
    seen: list[float] = []
    events: list[Event] = []
    x, v = initial.position, initial.velocity
    previous: float | None = None
    at_rest = False
    append_x, append_v, append_u = xs.append, vs.append, us.append
    for j in range(n):
        xm = x if exact else encoder.read(x)
        u = law(xm, previous) if pd else law(xm)
        append_x(x)
        append_v(v)
        append_u(u)
        if not exact:
            seen.append(xm)
        if delayed:
            u_before, u_after = pipeline.push(u)
        else:
            u_before = u_after = u
        if v == 0.0 and abs(u) <= fs and stop_at_rest and position_noise == 0.0 \
                and (not pd or previous is None or xm == previous) and (not delayed or pipeline.settled(fs)):
            at_rest = True  # stuck and every torque still to come within +-fS: nothing changes any more
            break
        previous = xm
        if j == n - 1:
            break
        x0 = x
        t_j = j * tau
        if offset == 0.0:
            x, v, start, t_ev, kind, x_event = propagate(x, v, u_after, tau, m, b, fc, fs)
            if start is not None:
                events.append(Event(t_j, start, x0))
            if kind is not None:
                events.append(Event(t_j + t_ev, kind, x_event))
        else:  # advance_interval, inlined: two pieces, the command switching at t_j + offset
            x, v, start, t_ev, kind, x_event = propagate(x, v, u_before, offset, m, b, fc, fs)
            if start is not None:
                events.append(Event(t_j, start, x0))
            if kind is not None:
                events.append(Event(t_j + t_ev, kind, x_event))
            x1 = x
            x, v, start, t_ev, kind, x_event = propagate(x, v, u_after, tau - offset, m, b, fc, fs)
            if start is not None:
                events.append(Event(t_j + offset, start, x1))
            if kind is not None:
                events.append(Event(t_j + offset + t_ev, kind, x_event))
        if not abs(x) <= DIVERGED or not abs(v) <= DIVERGED:  # also NaN: the run has left the physics
            n = j + 1
            t = np.arange(n, dtype=float) * tau
            return SimulationResult(disk, control, t, np.asarray(xs), np.asarray(vs), np.asarray(us), events,
                                    False, diverged=True, measured=None if exact else np.asarray(seen))
    if not at_rest:
        last = xs if exact else seen
        at_rest = bool(vs[-1] == 0.0 and abs(us[-1]) <= fs and position_noise == 0.0
                       and (not pd or len(last) < 2 or last[-1] == last[-2])
                       and (not delayed or pipeline.settled(fs)))
    t = np.arange(n, dtype=float) * tau
    xs, vs, us = (_filled(n, values) for values in (xs, vs, us))
    measured = None if exact else _filled(n, seen)
    return SimulationResult(disk, control, t, xs, vs, us, events, at_rest, measured=measured)


#: A run whose angle or velocity passes this magnitude has diverged: the simulators stop it (outcome growing)
#: before the torque overflows to inf and the states to NaN.
DIVERGED = 1e100
#: At most this many sampling instants per scalar run (memory: 3 arrays of 8-byte floats; about 20 s).
MAX_SAMPLES = 10_000_000


def check_samples(duration: float, sample_period: float) -> int:
    """The number of sampling instants of a run, or a ParameterError naming the limit :data:`MAX_SAMPLES`.

    Parameters
    ----------
    duration, sample_period : float
        [s].

    Returns
    -------
    int

    Raises
    ------
    ParameterError
        More than :data:`MAX_SAMPLES` instants.

    Examples
    --------

    >>> check_samples(5.0, 2e-3)
    2501
    >>> check_samples(1.0, 1e-9)  # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    ParameterError: duration = 1 s at sample_period = 1e-09 s is 1e+09 sampling instants: allowed at most ...
    """
    n = n_samples_for(duration, sample_period)
    if n > MAX_SAMPLES:
        raise ParameterError(f"duration = {duration:g} s at sample_period = {sample_period:g} s is {n:.3g} sampling "
                             f"instants: allowed at most {MAX_SAMPLES:.0e} per run (shorten the duration or "
                             "lengthen the sample period)")
    return n


def n_samples_for(duration: float, sample_period: float) -> int:
    """Sampling instants ``j tau`` in ``[0, duration]`` (the batch simulator counts them the same way).

    Parameters
    ----------
    duration, sample_period : float
        [s].

    Returns
    -------
    int

    Examples
    --------

    >>> n_samples_for(5.0, 2e-3)
    2501
    """
    return int(math.floor(duration / sample_period + 1e-9)) + 1


def classify_outcome(run: SimulationResult, *, growth_factor: float = 1.02) -> Outcome:
    """The outcome of a run (:class:`~sdfric_ros.core.contracts.Outcome`).

    Parameters
    ----------
    run : SimulationResult
    growth_factor : float
        ``growing`` once the last half-cycle amplitude exceeds the first by this factor (or the angle
        left the initial amplitude range by more than that).

    Returns
    -------
    Outcome
        ``rest`` (stuck for ever), ``growing``, ``limit_cycle`` (the last four half-cycle amplitudes
        agree within 0.1 %) or ``undecided`` (still moving, neither).
    """
    if run.at_rest:
        return Outcome.REST
    if run.diverged:
        return Outcome.GROWING
    amplitudes = np.abs([e.x - run.control.setpoint for e in run.events if e.kind in (REVERSAL, STICK)])
    start = abs(float(run.x[0]) - run.control.setpoint)
    if amplitudes.size >= 2:
        first = max(start, amplitudes[0]) if run.v[0] == 0.0 else amplitudes[0]
        if amplitudes[-1] > growth_factor * first:
            return Outcome.GROWING
        tail = amplitudes[-4:]
        if tail.size == 4 and np.ptp(tail) <= 1e-3 * np.max(tail):
            return Outcome.LIMIT_CYCLE
    elif np.max(np.abs(run.x - run.control.setpoint)) > growth_factor * max(start, 1e-300) and start > 0:
        return Outcome.GROWING
    return Outcome.UNDECIDED
