"""Identify the disk (m, b, fC) from measured position, velocity and applied torque, with 95 % intervals.

Integrating Eq. 1 over one interval between samples, with the torque ``U``
constant on it and no velocity reversal or stick inside (the sign ``s`` of the
velocity constant), is exact and *linear* in the unknowns::

    m (v[j+1] - v[j]) + b (x[j+1] - x[j]) + fC s (t[j+1] - t[j]) = U (t[j+1] - t[j])

:func:`identify` solves these equations, divided by the interval length, by least
squares over every usable interval.  The positions enter only through
``x[j+1] - x[j]``, the velocities only through ``v[j+1] - v[j]``; both are large
against their noise over a slip, so the errors-in-variables bias is negligible
(the velocity-only interval map ``v[j+1] = a v[j] + g u[j] - g fC s``, with a noisy
``v[j]`` as regressor, is biased by the noise: BENCHMARKS.md, "identification").
Usable intervals: the torque the same at both ends (so it is known over the
interval whichever of the two JointState ``effort`` conventions a driver uses),
the velocity of one sign and above five times its noise at both ends.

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
from sdfric_ros.core.noise import NoiseEstimator

__all__ = ["Identification", "Identifier", "identify", "MIN_INTERVALS"]

#: Usable chunk equations needed for an identification.
MIN_INTERVALS = 20
#: Intervals between samples summed into one equation (the velocity noise enters at a chunk's ends only).
CHUNK = 16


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


class _Equations:
    """Normal equations of the chunk equations under one reading of the torque between samples."""

    def __init__(self) -> None:
        # the sums of the normal equations as floats (a closed chunk adds a few products: numpy's small-array
        # calls would cost more than the products): AtA's upper triangle 00 01 02 11 12 22, Aty, yty
        self.sums = [0.0] * 10
        self.n = 0
        self.chunk: list[float] | None = None  # [dv, dx, s dt, integral of u, intervals]

    @property
    def AtA(self) -> np.ndarray:
        s = self.sums
        return np.array([[s[0], s[1], s[2]], [s[1], s[3], s[4]], [s[2], s[4], s[5]]])

    @property
    def Aty(self) -> np.ndarray:
        return np.array(self.sums[6:9])

    @property
    def yty(self) -> float:
        return self.sums[9]

    def state(self) -> tuple:
        """What :meth:`restore` puts back (the sums, the count and the open chunk)."""
        return list(self.sums), self.n, self.chunk and list(self.chunk)

    def restore(self, state: tuple) -> None:
        self.sums, self.n, self.chunk = state

    def add_interval(self, dv: float, dx: float, sdt: float, torque: float | None, dt: float) -> None:
        if torque is None:
            self.close()
            return
        c = self.chunk
        if c is None:
            self.chunk = [dv, dx, sdt, torque * dt, 1.0]
        else:
            c[0] += dv
            c[1] += dx
            c[2] += sdt
            c[3] += torque * dt
            c[4] += 1.0
        if self.chunk[4] >= CHUNK:
            self.close()

    def close(self) -> None:
        c, self.chunk = self.chunk, None
        if c is None:
            return
        T = abs(c[2])
        r0, r1, r2, y = c[0] / T, c[1] / T, c[2] / T, c[3] / T
        s = self.sums
        s[0] += r0 * r0
        s[1] += r0 * r1
        s[2] += r0 * r2
        s[3] += r1 * r1
        s[4] += r1 * r2
        s[5] += r2 * r2
        s[6] += r0 * y
        s[7] += r1 * y
        s[8] += r2 * y
        s[9] += y * y
        self.n += 1

    def solve(self) -> tuple[np.ndarray, np.ndarray, float] | None:
        """theta, the inverse of the normal matrix and the residual variance (None when singular or too few)."""
        if self.n < MIN_INTERVALS:
            return None
        AtA, Aty = self.AtA, self.Aty
        scale = np.sqrt(np.maximum(np.diag(AtA), 1e-300))
        try:
            inv = np.linalg.inv(AtA / np.outer(scale, scale))
        except np.linalg.LinAlgError:
            return None
        theta = inv @ (Aty / scale) / scale
        rss = max(self.yty - 2.0 * float(theta @ Aty) + float(theta @ AtA @ theta), 0.0)
        return theta, inv / np.outer(scale, scale), rss / (self.n - 3)


#: How the applied torque between two samples is read from the ``effort`` of the two.
CONVENTIONS = {
    "held": "the effort at a sample is held until the next one (ros2_control's state, torque changes at samples)",
    "interval": "the effort at a sample was applied over the interval that ended at it (this package's plant)",
    "equal": "only intervals whose two efforts agree (both readings agree: fewer equations)",
}


class Identifier:
    """The interval equations accumulated online (normal equations: bounded memory); :meth:`result` any time.

    Feed samples in time order with :meth:`update` (position, velocity, applied torque; None where the
    data have none); :meth:`break_run` forgets the previous sample (a reset: no interval across it).
    Consecutive intervals of one slip are summed into chunks of up to :data:`CHUNK` intervals (the
    velocity noise then enters at the chunk's ends only); the torque between samples is read all three
    ways of :data:`CONVENTIONS` and the reading that fits best is used.  The velocity threshold of a usable
    interval (five times sigma-hat of the velocity, estimated online like the position noise) is the one
    in force when the interval ends, so the monitor (sample by sample) and ``sdfric analyze`` (a whole
    bag) accumulate the same equations.
    """

    def __init__(self) -> None:
        self.velocity_noise = NoiseEstimator()
        self.equations = {name: _Equations() for name in CONVENTIONS}
        self._equations = tuple(self.equations[name] for name in ("held", "interval", "equal"))  # update's order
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
        if self._open:  # most samples of a rest or a reversal close nothing: skip the three calls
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
        held, interval, equal = self._equations
        held.add_interval(dv, dx, sdt, u0, dt)
        interval.add_interval(dv, dx, sdt, u, dt)
        equal.add_interval(dv, dx, sdt, u if u == u0 else None, dt)
        self._open = True

    def result(self) -> Identification:
        """m, b, fC and their 95 % intervals from the equations so far (or why not).

        The open chunk counts too; the accumulated state is left as it was, so :meth:`update` may go on.

        Returns
        -------
        Identification
            From the reading of the torque (:data:`CONVENTIONS`) with the smallest residual variance; without
            torque, velocity or :data:`MIN_INTERVALS` chunks, nothing identified and ``notes`` saying why.
        """
        if self.samples and not self.with_torque:
            return Identification(notes=("no applied torque in the data: m, b, fC cannot be identified (fC "
                                         "follows from the envelope when kp is known)",))
        if self.samples and not self.with_velocity:
            return Identification(notes=("no velocity in the data: m and b are not identifiable from positions "
                                         "of a closed P loop; fC follows from the envelope when kp is known",))
        pending = {name: eq.n + (eq.chunk is not None) for name, eq in self.equations.items()}
        solved = {}
        for name, eq in self.equations.items():
            saved = eq.state()
            eq.close()  # the open chunk counts too (put back after: more samples may extend it)
            sol = eq.solve()
            eq.restore(saved)
            if sol is not None:
                solved[name] = (pending[name], sol)
        if not solved:
            n = max(pending.values())
            return Identification(n_intervals=n, notes=(f"{n} slip chunks with a known torque: at least "
                                                        f"{MIN_INTERVALS} are needed",))
        # the reading of the torque with the smallest scatter ("equal" is right whatever the convention)
        name = min(solved, key=lambda k: solved[k][1][2])
        n, (theta, inv, s2) = solved[name]
        dof = n - 3
        half = t_quantile(dof) * np.sqrt(np.maximum(np.diag(s2 * inv), 0.0))
        m, b, fc = (float(value) for value in theta)
        notes = [f"torque between samples: {CONVENTIONS[name]}"]
        if m <= 0.0:
            notes.append(f"identified inertia {m:.3g} kg m^2 is not positive: the data do not fit Eq. 1")
        if b < 0.0 or fc < 0.0:
            notes.append("a negative damping or friction was identified: check the torque's sign and units")
        ci = [(value - w, value + w) for value, w in zip((m, b, fc), half)]
        return Identification(m, b, fc, ci[0], ci[1], ci[2], n, math.sqrt(s2), tuple(notes),
                              np.asarray(s2 * inv))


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

    m = ident.inertia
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
    return replace(ident, viscous_damping=b, viscous_damping_ci=b_ci, coulomb_friction=fc,
                   coulomb_friction_ci=fc_ci,
                   notes=(*ident.notes, "b from the envelope's half-cycle ratio r given m, kp and tau; fC = kp c / "
                                        "(1 + r) from the envelope"))
