"""Identify the disk (m, b, fC) from measured position, velocity and applied torque, with 95 % intervals.

Integrating Eq. 1 over one interval between samples, with the torque ``U``
constant on it and no velocity reversal or stick inside (the sign ``s`` of the
velocity constant), is exact and *linear* in the unknowns::

    m (v[j+1] - v[j]) + b (x[j+1] - x[j]) + fC s (t[j+1] - t[j]) = U (t[j+1] - t[j])

:func:`identify` sums consecutive intervals of a slip into chunks and solves the chunk equations by least
squares (:mod:`sdfric_ros.core.interval_equations`).  The positions enter only through ``x[j+1] - x[j]``, the
velocities only through ``v[j+1] - v[j]``; over a chunk of 16 intervals both are large against their noise,
and for shorter chunks the velocity noise's share of the dv squared is taken out (errors in variables: on a
slow disk, chunks cut at every change of the torque lost up to 12 % of m).  The velocity-only interval map
``v[j+1] = a v[j] + g u[j] - g fC s``, with a noisy ``v[j]`` as regressor, is biased by the noise
(BENCHMARKS.md, "identification").  Usable intervals: the velocity of one sign and above five times its noise
at both ends.

The torque between two samples is read four ways (:data:`CONVENTIONS`: the effort held from a sample, applied
over the interval ending at it, only intervals whose two efforts agree, their mean).  In a closed P loop a
wrong reading is mostly taken up by the parameters -- one torque late is kp tau dx, i.e. b -- so with noisy
velocities the readings' residuals often differ by less than their own scatter.  Every reading the data fit
(:func:`consistent_readings`) is kept: the estimate is their precision-weighted mean and each interval the
hull of theirs, so it holds the truth whichever of them is right.  Measured on random disks (test and
``sdfric bench estimator``): m's interval held the truth for 77 % (1 kHz data of a controller at another
period) and 66 % (the loop's period, this package's effort convention) when the best-fitting reading was
taken, and for 96-98 % now (b's: 90-98 %).

What cannot be identified is said, never guessed: without torque nothing (fC
follows from the envelope when kp is known: ``fC = kp c / (1 + r)``); without
velocity, m and b are not claimed (closed-loop P data of positions alone is
rank-deficient for them).

Examples
--------
>>> import numpy as np
>>> from sdfric_ros.core.config import load_config
>>> from sdfric_ros.core.simulator import simulate
>>> paper = load_config()
>>> run = simulate(paper.disk, paper.control(paper.point("A")), paper.initial, 1.5)
>>> t = np.arange(0.0, 1.5, 1e-3)
>>> x, v = run.dense(t)
>>> u = run.u[np.minimum((t / 2e-3 + 1e-9).astype(int), run.n_samples - 1)]   # the torque held at t
>>> ident = identify(t, x, v, u)
>>> [abs(value / true - 1) < 1e-10 for value, true in ((ident.inertia, 7.58e-5), (ident.viscous_damping, 1e-4),
...                                                   (ident.coulomb_friction, 1.05e-2))]     # exact data: exact
[True, True, True]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sdfric_ros.core.halfcycle_fit import t_quantile
from sdfric_ros.core.interval_equations import CHUNK, CONVENTIONS, MIN_INTERVALS, ChunkEquations, consistent_readings
from sdfric_ros.core.noise import NoiseEstimator

__all__ = ["Identification", "Identifier", "identify", "with_envelope", "MIN_INTERVALS", "CHUNK", "CONVENTIONS",
           "READING_AGREEMENT", "READING_AGREEMENT_BEST",
           "consistent_readings"]

#: sigma-hat / sigma of white noise (:class:`NoiseEstimator` takes a low quantile of 32-sample window scales;
#: measured 0.79 +- 0.01 over 40 draws of 20,000 samples): the velocity's noise for the errors-in-variables term.
WHITE_NOISE_SIGMA_RATIO = 0.79


@dataclass(frozen=True)
class Identification:
    """m, b, fC with 95 % intervals (None: not identified; ``notes`` say why)."""

    inertia: float | None = None
    viscous_damping: float | None = None
    coulomb_friction: float | None = None
    inertia_ci: tuple[float, float] | None = None
    viscous_damping_ci: tuple[float, float] | None = None
    coulomb_friction_ci: tuple[float, float] | None = None
    n_intervals: int = 0
    residual_std: float | None = None  # [N m]
    notes: tuple[str, ...] = field(default_factory=tuple)
    cov: np.ndarray | None = field(default=None, repr=False, compare=False)  # of (m, b, fC)
    #: Every reading of the torque the data fit alike: (name, (m, b, fC), their standard errors, degrees of
    #: freedom), the best fit first (:func:`with_envelope` drops those whose b the envelope's contradicts).
    readings: tuple[tuple[str, tuple[float, ...], tuple[float, ...], int], ...] = field(default=(), repr=False,
                                                                                          compare=False)

    @property
    def identified(self) -> bool:
        return self.inertia is not None

    def as_dict(self) -> dict:
        """The identification as a plain mapping.

        Returns
        -------
        dict
            Every field but ``cov``; intervals as ``[low, high]`` lists, ``notes`` as a list.
        """
        pair = (lambda iv: None if iv is None else [float(iv[0]), float(iv[1])])
        return {"inertia": self.inertia, "viscous_damping": self.viscous_damping,
                "coulomb_friction": self.coulomb_friction, "inertia_ci": pair(self.inertia_ci),
                "viscous_damping_ci": pair(self.viscous_damping_ci),
                "coulomb_friction_ci": pair(self.coulomb_friction_ci), "n_intervals": self.n_intervals,
                "residual_std": self.residual_std, "notes": list(self.notes)}


class Identifier:
    """The interval equations accumulated online (normal equations: bounded memory); :meth:`result` any time.

    Feed samples in time order with :meth:`update` (position, velocity, applied torque; None where the
    data have none); :meth:`break_run` forgets the previous sample (a reset: no interval across it).
    Consecutive intervals of one slip are summed into chunks of up to :data:`CHUNK` intervals (the
    velocity noise then enters at the chunk's ends only); the torque between samples is read all four
    ways of :data:`CONVENTIONS` and every reading the data fit is used.  The velocity threshold of a usable
    interval (five times sigma-hat of the velocity, estimated online like the position noise) is the one
    in force when the interval ends, so the monitor (sample by sample) and ``sdfric analyze`` (a whole
    bag) accumulate the same equations.
    """

    def __init__(self) -> None:
        self.velocity_noise = NoiseEstimator()
        self.equations = {name: ChunkEquations() for name in CONVENTIONS}
        self._equations = tuple(self.equations[name] for name in ("held", "interval", "equal", "mean"))  # update's order
        self._open = False  # a chunk may be open (an interval was added since the last close)
        self.samples = 0
        self.with_torque = 0
        self.with_velocity = 0
        self._prev: tuple[float, float, float, float] | None = None
        self._vmax = 0.0

    def break_run(self) -> None:
        """Forget the previous sample and close the open chunks: no interval spans the break."""
        self._prev = None
        self._close()

    def _close(self) -> None:
        if self._open:  # most samples of a rest or a reversal close nothing: skip the four calls
            self._open = False
            for eq in self._equations:
                eq.close()

    def update(self, t: float, x: float, v: float | None, u: float | None) -> None:
        """Feed one sample; with the previous one it makes an interval equation where the interval is usable.

        Parameters
        ----------
        t : float
            Time [s] (a non-increasing time ends the slip: no equation).
        x : float
            Position [rad].
        v, u : float or None
            Velocity [rad/s] and applied torque [N m] (JointState ``effort``); None or non-finite (and a
            non-finite ``x``) is a :meth:`break_run`.
        """
        self.samples += 1
        have_v = v is not None and math.isfinite(v)
        have_u = u is not None and math.isfinite(u)
        self.with_velocity += have_v
        self.with_torque += have_u
        if not (have_v and have_u and math.isfinite(x)):
            self.break_run()
            return
        self.velocity_noise.update(v)
        self._vmax = max(self._vmax, abs(v))
        prev, self._prev = self._prev, (t, x, v, u)
        if prev is None:
            return
        t0, x0, v0, u0 = prev
        dt = t - t0
        threshold = 5.0 * (self.velocity_noise.sigma() or 0.0) + 1e-12 * self._vmax
        if dt <= 0.0 or (v > 0.0) != (v0 > 0.0) or abs(v) <= threshold or abs(v0) <= threshold:
            self._close()  # a reversal, a stick, or too slow to tell the sign: the slip ends here
            return
        sdt = dt if v > 0.0 else -dt
        dv, dx = v - v0, x - x0
        held, interval, equal, mean = self._equations
        change = (u - u0) * dt  # the mean's error lies within +-change/2: variance change^2/12
        held.add_interval(dv, dx, sdt, u0, dt)
        interval.add_interval(dv, dx, sdt, u, dt)
        equal.add_interval(dv, dx, sdt, u if u == u0 else None, dt)
        mean.add_interval(dv, dx, sdt, 0.5 * (u + u0), dt, change * change / 12.0)
        self._open = True

    def result(self) -> Identification:
        """m, b, fC and their 95 % intervals from the equations so far (or why not).

        The open chunk counts too; the accumulated state is left as it was, so :meth:`update` may go on.

        Returns
        -------
        Identification
            From the readings of the torque (:data:`CONVENTIONS`) the data fit alike (:func:`consistent_readings`):
            their precision-weighted mean, intervals spanning theirs; ``cov`` is the best fit's.  Without torque,
            velocity or :data:`MIN_INTERVALS` chunks, nothing identified and ``notes`` saying why.
        """
        if self.samples and not self.with_torque:
            return Identification(notes=("no applied torque in the data: m, b, fC cannot be identified (fC "
                                         "follows from the envelope when kp is known)",))
        if self.samples and not self.with_velocity:
            return Identification(notes=("no velocity in the data: m and b are not identifiable from positions "
                                         "of a closed P loop; fC follows from the envelope when kp is known",))
        if not all(math.isfinite(value) for eq in self.equations.values() for value in eq.sums):
            return Identification(notes=("the torque, velocity or position products overflow a float (values "
                                         "beyond ~1e150): m, b, fC not identified",))
        pending = {name: eq.n + (eq.chunk is not None) for name, eq in self.equations.items()}
        solved = self._solve_all(pending, 0.0)
        if solved:
            # the velocity's noise for the errors-in-variables term: sigma-hat of the velocities, but no more
            # than the best fit's residuals allow (a residual is m times the noise of the chunk's two ends;
            # sigma-hat also takes up the motion's jerk where the data have no rest: 0.03 rad/s at point A
            # noise-free, which would shift m by 1e-5)
            _, theta, _, s2 = min(solved.values(), key=lambda sol: sol[3])
            from_fit = math.sqrt(s2 / 2.0) / abs(theta[0]) if theta[0] != 0.0 else math.inf
            velocity_std = min((self.velocity_noise.sigma() or 0.0) / WHITE_NOISE_SIGMA_RATIO, from_fit)
            if velocity_std > 0.0:
                solved = self._solve_all(pending, velocity_std)
        if not solved:
            n = max(pending.values())
            return Identification(n_intervals=n, notes=(f"{n} slip chunks with a known torque: at least "
                                                        f"{MIN_INTERVALS} are needed",))
        return self._combine(solved)

    def _solve_all(self, pending: dict[str, int], velocity_std: float) -> dict[str, tuple]:
        """reading -> (chunks, theta, covariance, residual variance) of every reading that can be solved."""
        solved = {}
        for name, eq in self.equations.items():
            saved = eq.state()
            eq.close()  # the open chunk counts too (put back after: more samples may extend it)
            sol = eq.solve(velocity_std)
            eq.restore(saved)
            if sol is not None:
                solved[name] = (pending[name], *sol)
        return solved

    def _combine(self, solved: dict[str, tuple]) -> Identification:
        """The estimate from the readings of the torque that fit the data (see :func:`consistent_readings`)."""
        names = consistent_readings({name: (n - 3, s2) for name, (n, _, _, s2) in solved.items()})
        readings = tuple((name, tuple(float(value) for value in solved[name][1]),
                          tuple(float(value) for value in np.sqrt(np.maximum(np.diag(solved[name][2]), 1e-300))),
                          solved[name][0] - 3) for name in names)
        theta, low, high, note = _pooled(readings)
        n, _, cov, s2 = solved[names[0]]  # the best fit
        notes = [note]
        m, b, fc = (float(value) for value in theta)
        if m <= 0.0:
            notes.append(f"identified inertia {m:.3g} kg m^2 is not positive: the data do not fit Eq. 1")
        if b < 0.0 or fc < 0.0:
            notes.append("a negative damping or friction was identified: check the torque's sign and units")
        ci = [(float(lo), float(hi)) for lo, hi in zip(low, high)]
        # the residual as a torque: a chunk's over its length, rms (sums[5]: the closed chunks' lengths squared)
        lengths = self.equations[names[0]].sums[5]
        residual_std = math.sqrt(s2 * n / lengths) if lengths > 0.0 else None
        return Identification(m, b, fc, ci[0], ci[1], ci[2], n, residual_std, tuple(notes), np.asarray(cov), readings)


def _pooled(readings: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(m, b, fC), the low and high ends of their intervals, and a note, from readings the data fit alike.

    The data cannot tell them apart: their precision-weighted mean, within the hull of their intervals (the
    truth is within the right reading's).
    """
    thetas = np.array([theta for _, theta, _, _ in readings])
    errors = np.array([error for _, _, error, _ in readings])
    halves = np.array([t_quantile(dof) for _, _, _, dof in readings])[:, None] * errors
    low, high = np.min(thetas - halves, axis=0), np.max(thetas + halves, axis=0)
    if len(readings) == 1:
        return thetas[0], low, high, f"torque between samples: {CONVENTIONS[readings[0][0]]}"
    variances = errors * errors
    weights = np.min(variances, axis=0) / variances  # 1 for the most precise (no overflow at var 0)
    theta = np.sum(weights * thetas, axis=0) / np.sum(weights, axis=0)
    names = " or ".join(f"'{name}'" for name, *_ in readings)
    return theta, low, high, f"torque between samples: the data fit {names} alike; the intervals span all of them"


def identify(t: np.ndarray, x: np.ndarray, v: np.ndarray | None, u: np.ndarray | None) -> Identification:
    """m, b, fC by least squares on the interval equations of one run (the batch form of :class:`Identifier`).

    Parameters
    ----------
    t, x : array_like
        Times [s], increasing, and positions [rad].
    v : array_like or None
        Velocities [rad/s] (None: not recorded).
    u : array_like or None
        The applied torque at each sample [N m] (JointState ``effort``; None: not recorded).

    Returns
    -------
    Identification
        As :meth:`Identifier.result` after feeding every sample.
    """
    t = np.asarray(t, dtype=float)
    nan = np.full(t.size, math.nan)
    ident = Identifier()
    for ti, xi, vi, ui in zip(t.tolist(), np.asarray(x, float).tolist(),
                              (nan if v is None else np.asarray(v, float)).tolist(),
                              (nan if u is None else np.asarray(u, float)).tolist()):
        ident.update(ti, xi, vi, ui)
    return ident.result()


def with_envelope(ident: Identification, r: float | None, r_ci: tuple[float, float] | None,
                  delta: float | None, delta_ci: tuple[float, float] | None, kp: float | None,
                  sample_period: float | None) -> Identification:
    """m from the interval equations, b and fC from the envelope: far more precise for b.

    Viscous damping is a few per cent of the torque between two samples, but it sets the half-cycle
    ratio ``r = rho^{pi/vartheta}`` of every cycle; given m, kp and tau, ``b`` is the root of
    ``r(b) = r_measured`` (r decreases with b) and ``fC = kp Delta``.  Intervals: the ends of r's
    interval, widened by m's (added in quadrature).  Without kp and tau, or an envelope, ``ident`` as is.

    Parameters
    ----------
    ident : Identification
        From :func:`identify` or :meth:`Identifier.result`; its m (> 0) and m's interval are used.
    r, r_ci : float or None, (float, float) or None
        The envelope's half-cycle ratio and its 95 % interval.
    delta, delta_ci : float or None, (float, float) or None
        The envelope's Delta = c / (1 + r) [rad] and its interval.
    kp : float or None
        The loop's gain [N m/rad].
    sample_period : float or None
        tau [s].

    Returns
    -------
    Identification
        ``ident`` with b, fC = kp delta and their intervals replaced (fC without an interval where
        ``delta_ci`` is None: the interval equations' one belongs to another estimate), and a note;
        ``ident`` with a note where no b gives the measured r or an end of ``r_ci`` (or r at m + m's
        half-width); ``ident`` itself where an input is missing.
    """
    from dataclasses import replace

    from scipy.optimize import brentq

    from sdfric_ros.core.parameters import ControlParameters, DiskParameters
    from sdfric_ros.core.stability import characteristic_si, half_cycle_ratio
    if (ident.inertia is None or ident.inertia <= 0.0 or r is None or r_ci is None or not kp or kp <= 0.0
            or not sample_period or delta is None):
        return ident
    control = ControlParameters(float(sample_period), float(kp))

    def ratio(m: float, b: float) -> float:
        return half_cycle_ratio(characteristic_si(DiskParameters(m, b, 0.0), control))

    def solve(m: float, target: float) -> float | None:
        lo, hi = 0.0, max(1e-12, 10.0 * (ident.viscous_damping or 0.0), 1e-6 * m / sample_period)
        f_lo = ratio(m, lo) - target
        if not math.isfinite(f_lo) or f_lo < 0.0:
            return None  # even without damping the ratio is below the measured one
        for _ in range(60):
            f_hi = ratio(m, hi) - target
            if not math.isfinite(f_hi) or f_hi < 0.0:
                break
            hi *= 2.0
        else:
            return None
        def excess(b: float) -> float:  # a non-finite ratio counts as too much damping (the bracket's high side)
            value = ratio(m, b) - target
            return value if math.isfinite(value) else -1.0
        if f_lo == 0.0:
            return lo
        return float(brentq(excess, lo, hi, xtol=1e-300, rtol=1e-14, maxiter=200))  # ~10 ratios, not ~50

    m, agreeing = _agreeing_inertia(ident, solve, r, r_ci)
    b = solve(m, r)
    if b is None:
        return replace(ident, notes=(*ident.notes, "the envelope's r is outside what this m, kp, tau allow: b from "
                                                   "the interval equations"))
    ends = [solve(m, bound) for bound in r_ci]
    m_half = 0.5 * (ident.inertia_ci[1] - ident.inertia_ci[0]) if ident.inertia_ci else 0.0
    b_m = solve(m + m_half, r) if m_half > 0.0 else b
    if None in ends or b_m is None:
        return replace(ident, notes=(*ident.notes, "the envelope's interval of r reaches beyond what this m, kp, "
                                                   "tau allow: b from the interval equations"))
    b_lo, b_hi = min(ends), max(ends)
    spread_m = abs(b_m - b)
    b_ci = (b - math.hypot(b - b_lo, spread_m), b + math.hypot(b_hi - b, spread_m))
    fc = kp * delta
    fc_ci = None if delta_ci is None else (kp * delta_ci[0], kp * delta_ci[1])
    notes = [*ident.notes, "b from the envelope's half-cycle ratio r given m, kp and tau; fC = kp c / (1 + r) from "
                           "the envelope"]
    if agreeing:
        notes.append("m from " + " or ".join(f"'{name}'" for name in agreeing)
                     + (": its b agrees" if len(agreeing) == 1 else ": their b agree")
                     + " with the envelope's (the interval still spans every reading the data fit)")
    return replace(ident, inertia=m, viscous_damping=b, viscous_damping_ci=b_ci, coulomb_friction=fc,
                   coulomb_friction_ci=fc_ci, notes=tuple(notes))


#: A reading of the torque agrees with the envelope when its own b lies within this many times the sum of its
#: and the envelope's 95 % half-widths of the envelope's b (at its own m) ...
READING_AGREEMENT = 1.0
#: ... or within this many times the best reading's discrepancy.
READING_AGREEMENT_BEST = 3.0


def _agreeing_inertia(ident: Identification, b_of, r: float, r_ci: tuple[float, float]
                      ) -> tuple[float, tuple[str, ...]]:
    """m from the readings of the torque whose b agrees with the envelope's, and their names (none: ``ident``'s m).

    Readings the interval equations fit alike differ mostly in b: one torque late is kp tau dx, absorbed by b,
    and m moves with it (1-8 % on random disks).  The envelope's r gives b at each reading's m (``b_of``): the
    right reading's b agrees, a wrong one's is off by about kp tau.  Measured on 3 draws of 100 random disks at
    the loop's period with this package's effort convention (position noise 1e-5 rad, velocity noise 1e-2
    rad/s): m within 1 % for 89-96 % of the disks with the pooled readings, 98-100 % with the agreeing ones.  The
    interval stays the hull of all (the agreeing readings' own intervals held the truth for 93-97 %, the hull
    for 97-98 %).
    """
    readings = ident.readings
    if len(readings) < 2:
        return float(ident.inertia), ()
    discrepancy = []
    for _, theta, error, dof in readings:
        b_env = b_of(theta[0], r) if theta[0] > 0.0 else None
        ends = [b_of(theta[0], bound) for bound in r_ci] if b_env is not None else [None]
        if b_env is None or None in ends:
            return float(ident.inertia), ()  # a reading the envelope cannot judge: the data's own pooling
        half = t_quantile(dof) * error[1] + max(abs(end - b_env) for end in ends)
        discrepancy.append(abs(theta[1] - b_env) / half if half > 0.0 else math.inf)
    limit = max(READING_AGREEMENT, READING_AGREEMENT_BEST * min(discrepancy))
    kept = tuple(reading for reading, d in zip(readings, discrepancy) if d <= limit)
    if not kept or len(kept) == len(readings):
        return float(ident.inertia), ()
    return float(_pooled(kept)[0][0]), tuple(name for name, *_ in kept)
