"""Vibration-envelope estimation from a trajectory: half-cycle amplitudes and the map A_{k+1} = r A_k - c.

The signed half-cycle amplitudes ``A_k`` are the successive extrema of the
angle about the setpoint (velocity-zero positions), the sign alternated so that
``A_0 > 0``.  A least-squares fit of ``A_{k+1} = r A_k - c`` over consecutive
pairs gives the envelope shape; theory says ``r = rho^{pi/vartheta}`` and
``c = Delta (1 + r)``.  With ``q = (1 - r) A_0 / c`` (docs/design.md, "Envelope classes"):
``concave`` (q < -0.05), ``linear`` (|q| <= 0.05), ``convex`` (q > 0.05),
``growing`` (amplitudes increase), ``rest`` (no motion), ``too_few_cycles``.

The estimator is incremental -- feed samples with :meth:`EnvelopeEstimator.update`,
read :meth:`EnvelopeEstimator.estimate` at any time -- because the monitor node
runs it online; :func:`estimate_envelope` is the batch form over arrays.
Extrema are detected with a hysteresis (noise and encoder steps below it are
ignored) and refined by the parabola through the extreme sample and its two
neighbours (uneven sampling is fine: the real timestamps are used).

Examples
--------
>>> from sdfric_ros.core.config import load_config
>>> from sdfric_ros.core.simulator import simulate
>>> paper = load_config()                                  # Table 1 disk, Table 2 points
>>> run = simulate(paper.disk, paper.control(paper.point("D")), paper.initial, 5.0)
>>> est = estimate_envelope(run.t, run.x)
>>> str(est.envelope), round(est.r, 3), round(est.c, 4), round(est.friction(0.6), 4)   # fC = 0.0105
('linear', 1.0, 0.035, 0.0105)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from sdfric_ros.core.contracts import Envelope

__all__ = ["LINEAR_BAND", "EnvelopeEstimate", "classify", "EnvelopeEstimator", "estimate_envelope"]

#: |q| at or below this is a linear envelope.
LINEAR_BAND = 0.05
#: A last half-cycle amplitude this many times the first is a growing envelope (the simulators' growth rule).
GROWTH_FACTOR = 1.02


@dataclass(frozen=True)
class EnvelopeEstimate:
    """What the envelope fit says; ``r, c, q`` are None until three amplitudes are seen."""

    envelope: Envelope
    amplitudes: tuple[float, ...]
    amplitude_times: tuple[float, ...]
    r: float | None = None
    c: float | None = None
    q: float | None = None
    limit_cycle_amplitude: float | None = None  # c / (r - 1) where r > 1
    delta: float | None = None  # c / (1 + r): the stick-band half-width fC/kp
    t_rest: float | None = None  # start of the final standstill, if the data end at rest
    x_rest: float | None = None
    n_samples: int = 0

    def friction(self, kp: float) -> float | None:
        """Identified Coulomb friction fC ~ kp Delta [N m]."""
        return None if self.delta is None else kp * self.delta

    def as_dict(self) -> dict:
        return {"envelope": self.envelope, "r": self.r, "c": self.c, "q": self.q,
                "limit_cycle_amplitude": self.limit_cycle_amplitude, "delta": self.delta,
                "t_rest": self.t_rest, "x_rest": self.x_rest, "n_amplitudes": len(self.amplitudes),
                "n_samples": self.n_samples}


def classify(r: float, c: float, first_amplitude: float) -> tuple[Envelope, float | None]:
    """Class and q of the half-cycle map ``A_{k+1} = r A_k - c`` from ``A_0 = first_amplitude``.

    Parameters
    ----------
    r, c : float
        The map's ratio and decrement [rad].
    first_amplitude : float
        A_0 [rad].

    Returns
    -------
    (Envelope, float or None)
        The class and ``q = (1 - r) A_0 / c`` (None where ``c <= 0``: no Coulomb-like decrement).

    Examples
    --------
    >>> [str(classify(r, 0.04, 0.4)[0]) for r in (1.09, 1.0, 0.9, 1.2)]
    ['concave', 'linear', 'convex', 'growing']
    """
    if c <= 0.0 or not math.isfinite(c):
        # no Coulomb-like decrement: exponential growth or decay (viscous), q undefined
        return (Envelope.GROWING if r >= 1.0 else Envelope.CONVEX), None
    q = (1.0 - r) * first_amplitude / c
    if q < -1.0:  # A_1 > A_0: beyond the unstable limit cycle, amplitudes grow
        return Envelope.GROWING, q
    if q < -LINEAR_BAND:
        return Envelope.CONCAVE, q
    if q <= LINEAR_BAND:
        return Envelope.LINEAR, q
    return Envelope.CONVEX, q


@dataclass
class _Extreme:
    t: float
    x: float
    before: tuple[float, float] | None
    after: tuple[float, float] | None = None


def _refine(ext: _Extreme) -> tuple[float, float]:
    """Vertex of the parabola through the extreme sample and its neighbours; raw on a plateau."""
    if ext.before is None or ext.after is None:
        return ext.t, ext.x
    (t0, x0), (t1, x1), (t2, x2) = ext.before, (ext.t, ext.x), ext.after
    if x0 == x1 or x2 == x1:  # standstill at the extreme (stick): the sample is exact
        return t1, x1
    d0, d2 = t1 - t0, t2 - t1
    s0, s2 = (x1 - x0) / d0, (x2 - x1) / d2
    curvature = (s2 - s0) / (t2 - t0)  # half the second derivative
    if curvature == 0.0:
        return t1, x1
    # x(t) = x1 + s (t - t1) + curvature (t - t1)(t - t1 + ...) -> derivative zero
    slope_at_t1 = s0 + curvature * d0
    dt = -slope_at_t1 / (2.0 * curvature)
    if not -d0 <= dt <= d2:
        return t1, x1
    return t1 + dt, x1 + slope_at_t1 * dt + curvature * dt * dt


class EnvelopeEstimator:
    """Online half-cycle amplitude detection and least-squares fit of A_{k+1} = r A_k - c.

    Parameters
    ----------
    setpoint : float
        The angle the amplitudes are measured from [rad].
    hysteresis : float
        A reversal counts once the angle has come back this far from the running
        extreme [rad]; set it above the measurement noise (a few sigma).
    rest_time : float
        A standstill (no change beyond ``hysteresis``) this long is "at rest" [s].

    Examples
    --------
    >>> est = EnvelopeEstimator()
    >>> for k in range(400):
    ...     t = k * 1e-3
    ...     _ = est.update(t, 0.3 * 0.9 ** (t / 0.05) * np.cos(np.pi * t / 0.05))
    >>> e = est.estimate(); str(e.envelope), round(e.r, 2)
    ('convex', 0.9)
    """

    def __init__(self, setpoint: float = 0.0, hysteresis: float = 1e-6, rest_time: float = 0.05) -> None:
        self.setpoint = float(setpoint)
        self.hysteresis = float(hysteresis)
        self.rest_time = float(rest_time)
        self.reset()

    def reset(self) -> None:
        self._n = 0
        self._prev: tuple[float, float] | None = None
        self._direction = 0  # +1 looking for a maximum, -1 for a minimum, 0 not yet known
        self._max: _Extreme | None = None
        self._min: _Extreme | None = None
        self._sign0 = 0.0
        self.amplitudes: list[float] = []
        self.amplitude_times: list[float] = []
        # centred co-moments of the pairs (a, b) = (A_k, A_{k+1})
        self._pairs = 0
        self._mean_a = self._mean_b = self._caa = self._cab = 0.0
        self._still_since: float | None = None
        self._still_x = 0.0
        self._last_t = -math.inf
        self._range = [math.inf, -math.inf]

    # -- feeding ---------------------------------------------------------------------------
    def update(self, t: float, x: float, v: float | None = None) -> float | None:
        """Feed one sample (time [s], angle [rad]); returns a new signed amplitude when one is confirmed.

        ``v`` is accepted for interface symmetry with JointState but not needed.
        Samples must come in time order; an out-of-order or repeated stamp is ignored.
        """
        if not t > self._last_t or not math.isfinite(x):  # also rejects NaN stamps
            return None
        self._last_t = t
        e = float(x) - self.setpoint
        self._n += 1
        if e < self._range[0]:
            self._range[0] = e
        if e > self._range[1]:
            self._range[1] = e
        if self._still_since is None or abs(e - self._still_x) > self.hysteresis:
            self._still_since, self._still_x = t, e
        found = None
        prev = self._prev
        h = self.hysteresis
        if self._direction >= 0:
            ext = self._max
            if ext is None or e > ext.x:
                self._max = _Extreme(t, e, prev)
            elif ext.after is None:
                ext.after = (t, e)
            if self._max is not None and e < self._max.x - h:
                found = self._confirm(self._max)
                self._direction = -1
                self._min = _Extreme(t, e, prev)
        if self._direction <= 0 and found is None:
            ext = self._min
            if ext is None or e < ext.x:
                self._min = _Extreme(t, e, prev)
            elif ext.after is None:
                ext.after = (t, e)
            if self._min is not None and e > self._min.x + h:
                found = self._confirm(self._min)
                self._direction = 1
                self._max = _Extreme(t, e, prev)
        self._prev = (t, e)
        return found

    def update_many(self, t: Iterable[float], x: Iterable[float]) -> None:
        for ti, xi in zip(t, x):
            self.update(float(ti), float(xi))

    def _confirm(self, ext: _Extreme) -> float:
        t_peak, x_peak = _refine(ext)
        if not self.amplitudes:
            self._sign0 = 1.0 if x_peak >= 0.0 else -1.0
        k = len(self.amplitudes)
        amplitude = self._sign0 * (-1.0) ** k * x_peak
        if self.amplitudes:
            self._add_pair(self.amplitudes[-1], amplitude)
        self.amplitudes.append(amplitude)
        self.amplitude_times.append(t_peak)
        return amplitude

    def _add_pair(self, a: float, b: float) -> None:
        self._pairs += 1
        n = self._pairs
        da = a - self._mean_a
        self._mean_a += da / n
        db = b - self._mean_b
        self._mean_b += db / n
        self._caa += da * (a - self._mean_a)
        self._cab += da * (b - self._mean_b)

    # -- reading ---------------------------------------------------------------------------
    def _pending_rest_amplitude(self) -> float | None:
        """The final standstill counts as the last extremum once it has lasted ``rest_time``."""
        if self._still_since is None or self._last_t - self._still_since < self.rest_time:
            return None
        ext = self._max if self._direction > 0 else self._min if self._direction < 0 else None
        if ext is None or not self.amplitudes or abs(ext.x - self._still_x) > self.hysteresis:
            return None
        k = len(self.amplitudes)
        return self._sign0 * (-1.0) ** k * self._still_x

    def estimate(self) -> EnvelopeEstimate:
        """The current estimate (cheap: O(1) beyond copying the amplitude list)."""
        amplitudes = list(self.amplitudes)
        times = list(self.amplitude_times)
        pairs, mean_a, mean_b, caa, cab = self._pairs, self._mean_a, self._mean_b, self._caa, self._cab
        at_rest = self._still_since is not None and self._last_t - self._still_since >= self.rest_time
        tail = self._pending_rest_amplitude()
        if tail is not None:
            a = amplitudes[-1]
            pairs += 1
            da = a - mean_a
            mean_a += da / pairs
            db = tail - mean_b
            mean_b += db / pairs
            caa += da * (a - mean_a)
            cab += da * (tail - mean_b)
            amplitudes.append(tail)
            times.append(self._still_since)
        t_rest = self._still_since if at_rest else None
        x_rest = (self._still_x + self.setpoint) if at_rest else None
        common = dict(amplitudes=tuple(amplitudes), amplitude_times=tuple(times), t_rest=t_rest,
                      x_rest=x_rest, n_samples=self._n)
        if len(amplitudes) < 3:
            moved = self._n > 0 and self._range[1] - self._range[0] > self.hysteresis
            return EnvelopeEstimate(Envelope.TOO_FEW_CYCLES if moved else Envelope.REST, **common)
        if caa <= 1e-24 * max(1.0, mean_a * mean_a) * pairs:
            r = 1.0
        else:
            r = cab / caa
        c = r * mean_a - mean_b
        envelope, q = classify(r, c, amplitudes[0])
        if amplitudes[-1] > GROWTH_FACTOR * amplitudes[0]:  # whatever the fit says: the amplitudes increase
            envelope = Envelope.GROWING
        limit = c / (r - 1.0) if r > 1.0 and c > 0.0 else None
        delta = c / (1.0 + r) if c > 0.0 and r > -1.0 else None
        return EnvelopeEstimate(envelope, r=r, c=c, q=q, limit_cycle_amplitude=limit, delta=delta, **common)


def estimate_envelope(t: np.ndarray, x: np.ndarray, *, setpoint: float = 0.0, hysteresis: float = 1e-6,
                      rest_time: float = 0.05) -> EnvelopeEstimate:
    """The batch form: :class:`EnvelopeEstimator` run over arrays.

    Parameters
    ----------
    t, x : array_like
        Times [s] (increasing; repeated or older stamps are ignored) and angles [rad].
    setpoint : float
        The angle the amplitudes are measured from [rad].
    hysteresis : float
        Reversal hysteresis [rad], above the measurement noise.
    rest_time : float
        A standstill this long is at rest [s].

    Returns
    -------
    EnvelopeEstimate
    """
    est = EnvelopeEstimator(setpoint=setpoint, hysteresis=hysteresis, rest_time=rest_time)
    update = est.update
    for ti, xi in zip(np.asarray(t, dtype=float).tolist(), np.asarray(x, dtype=float).tolist()):
        update(ti, xi)
    return est.estimate()
