"""The pieces of the envelope estimator: its result record, the state of a run, and the half-cycle helpers
(refined extrema, the data's centre, signed amplitudes, the estimate from a fit).

Used by :mod:`sdfric_ros.core.envelope` (which re-exports :class:`EnvelopeEstimate`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from sdfric_ros.core.contracts import Envelope
from sdfric_ros.core.halfcycle_fit import GROWTH_FACTOR, MapFit, confident_class, point_class

__all__ = ["EnvelopeEstimate"]


@dataclass(frozen=True)
class EnvelopeEstimate:
    """What the envelope fit of one run says; ``r, c, q`` are None until three amplitudes are seen.

    Times are relative to the run's first sample [s]; ``t_start`` is that sample's time as given.
    """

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
    r_ci: tuple[float, float] | None = None
    c_ci: tuple[float, float] | None = None
    q_ci: tuple[float, float] | None = None
    delta_ci: tuple[float, float] | None = None
    point_envelope: Envelope | None = None  # the class of the point estimate alone
    noise_std: float | None = None
    quantum: float = 0.0
    hysteresis: float | None = None
    setpoint: float = 0.0  # the centre the amplitudes are measured about
    setpoint_estimated: float | None = None
    warnings: tuple[str, ...] = ()
    run: int = 0
    t_start: float = 0.0
    end: str = "data"  # why the run ended: data (still going), moved (after a rest), jump, reset (told)

    def friction(self, kp: float) -> float | None:
        """Identified Coulomb friction fC ~ kp Delta [N m].

        Parameters
        ----------
        kp : float
            The loop's gain [N m/rad].

        Returns
        -------
        float or None
            None where :attr:`delta` is None.
        """
        return None if self.delta is None else kp * self.delta

    def friction_ci(self, kp: float) -> tuple[float, float] | None:
        """The 95 % interval of :meth:`friction` [N m]: kp times :attr:`delta_ci`.

        Parameters
        ----------
        kp : float
            As in :meth:`friction`.

        Returns
        -------
        (float, float) or None
            None where :attr:`delta_ci` is None.
        """
        return None if self.delta_ci is None else (kp * self.delta_ci[0], kp * self.delta_ci[1])

    def as_dict(self) -> dict:
        """The estimate as a plain mapping.

        Returns
        -------
        dict
            The fields except ``amplitudes``/``amplitude_times`` (``n_amplitudes`` instead), ``point_envelope``,
            ``t_start`` and ``end``; intervals as ``[low, high]`` lists, ``warnings`` as a list; non-finite
            values kept (:func:`~sdfric_ros.core.run_report.run_keys` makes them None).
        """
        return {"envelope": self.envelope, "r": self.r, "c": self.c, "q": self.q,
                "limit_cycle_amplitude": self.limit_cycle_amplitude, "delta": self.delta,
                "t_rest": self.t_rest, "x_rest": self.x_rest, "n_amplitudes": len(self.amplitudes),
                "n_samples": self.n_samples, "r_ci": _pair(self.r_ci), "c_ci": _pair(self.c_ci),
                "q_ci": _pair(self.q_ci), "delta_ci": _pair(self.delta_ci), "noise_std": self.noise_std,
                "quantum": self.quantum, "hysteresis": self.hysteresis, "setpoint": self.setpoint,
                "setpoint_estimated": self.setpoint_estimated, "warnings": list(self.warnings), "run": self.run}


def _pair(iv: tuple[float, float] | None) -> list[float] | None:
    return None if iv is None else [float(iv[0]), float(iv[1])]


@dataclass
class _Extreme:
    t: float
    x: float  # raw position of the extreme sample
    index: int  # global sample index
    kind: int  # +1 maximum, -1 minimum


@dataclass
class _Run:
    """The state of one run."""

    index: int
    t0: float
    first_index: int
    n: int = 0
    extrema: list[tuple[float, float]] = field(default_factory=list)  # (t, refined x) of confirmed extrema
    kinds: list[int] = field(default_factory=list)
    errors: list[float] = field(default_factory=list)  # each extremum's standard error / one sample's
    direction: int = 0  # +1 looking for a maximum, -1 for a minimum, 0 not yet known
    hi: _Extreme | None = None
    lo: _Extreme | None = None
    started: bool = False  # the zigzag runs (after the first noise window)
    pending: list[tuple[float, float, int]] = field(default_factory=list)  # samples before that
    at_rest: bool = False
    centre: float = 0.0
    rest_scale: float = 0.0
    band: float = 0.0
    exit: float = math.inf
    t_rest: float | None = None  # where the samples entered the rest band for good
    t_stop: float | None = None  # the fitted end of the approach (extrema.refine_stop), reported as t_rest
    final: tuple[float, float] | None = None  # the last extremum, set at rest (None: the last confirmed one)
    final_spread: float = 0.0  # how far the last reversal may lie from the rest position (unresolved creep)
    final_error: float = 1.0  # the rest position's standard error / one sample's
    rest_n: int = 0
    dv_max: float = 0.0
    v_prev: float | None = None
    x_min: float = math.inf
    x_max: float = -math.inf
    end: str = "data"
    first_extreme: int | None = None  # the stream index of the first confirmed extremum's sample
    start_checked: bool = False  # whether the run started in motion was judged (at the second extremum)
    samples: tuple[np.ndarray, np.ndarray] | None = None  # at rest: its (t, x) from the first reversal to the stop
    # sliding rest window: monotonic deques of (t, x)
    win_max: deque = field(default_factory=deque)
    win_min: deque = field(default_factory=deque)


def _solve3(G: list[list[float]], b: list[float]) -> list[float] | None:
    """The solution of the 3 x 3 system ``G c = b`` (Cramer's rule), None when singular.

    The refinements solve thousands of these normal equations of three columns scaled to [-1, 1] (well
    conditioned): a few float operations, where ``numpy.linalg.lstsq`` spends tens of microseconds on each.
    """
    (a, b1, c), (d, e, f), (g, h, i) = G
    co0, co1, co2 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * co0 + b1 * co1 + c * co2
    if not det or not math.isfinite(det):
        return None
    y0, y1, y2 = b
    return [(y0 * co0 + b1 * (f * y2 - y1 * i) + c * (y1 * h - e * y2)) / det,
            (a * (y1 * i - f * y2) + y0 * co1 + c * (d * y2 - y1 * g)) / det,
            (a * (e * y2 - y1 * h) + b1 * (y1 * g - d * y2) + y0 * co2) / det]


def _least_squares3(X: np.ndarray, y: np.ndarray) -> tuple[list[float], list[list[float]]] | None:
    """The least-squares coefficients of the three columns of ``X`` and their normal matrix ``X'X``."""
    G = (X.T @ X).tolist()
    coef = _solve3(G, (X.T @ y).tolist())
    return None if coef is None else (coef, G)


def _vertex(ts: np.ndarray, xs: np.ndarray, kind: int) -> tuple[float, float, float, float] | None:
    """``(t, x, curvature, relative error)`` of the LS parabola's vertex when it is an extreme of ``kind`` inside
    the samples; the relative error is the vertex value's standard error over one sample's (independent errors)."""
    scale = max(float(np.max(np.abs(ts))), 1e-300)
    u = ts / scale
    V = np.column_stack([u * u, u, np.ones_like(u)])
    fit = _least_squares3(V, xs)
    if fit is None:
        return None
    (a2, a1, a0), G = fit
    if kind * a2 >= 0.0:
        return None
    u_peak = -a1 / (2.0 * a2)
    if not u[0] <= u_peak <= u[-1]:
        return None
    return u_peak * scale, a0 - a1 * a1 / (4.0 * a2), a2 / (scale * scale), \
        _value_error(G, [u_peak * u_peak, u_peak, 1.0])


def _buffer_window(buffer, start: float, end: float, first_index: int) -> tuple[np.ndarray, np.ndarray]:
    """The buffered ``(t, x, index)`` samples' times and positions from ``start`` to ``end`` (not before the
    run's ``first_index``), oldest first."""
    ts, xs = [], []
    for s in reversed(buffer):
        if s[0] > end:
            continue
        if s[0] < start or s[2] < first_index:
            break
        ts.append(s[0])
        xs.append(s[1])
    return np.asarray(ts[::-1]), np.asarray(xs[::-1])


def _stop(run: _Run) -> float | None:
    """Where a run at rest stopped (the fitted stop, not before the band's entry); None while it moves."""
    if not run.at_rest:
        return None
    return run.t_rest if run.t_stop is None else max(run.t_stop, run.t_rest)


def _holds_run(buffer, run: _Run) -> bool:
    """Whether the ring still holds ``run`` from its first reversal on (not for a run longer than the ring)."""
    return bool(run.extrema and buffer) and (buffer[0][0] <= run.extrema[0][0] or buffer[0][2] <= run.first_index)


def _run_samples(buffer, run: _Run, end: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The buffered samples of ``run`` from its first reversal to ``end``; None where the ring no longer holds
    that reversal (:func:`_holds_run`)."""
    if not _holds_run(buffer, run):
        return None
    t, x = _buffer_window(buffer, run.extrema[0][0], end, run.first_index)
    return (t, x) if t.size else None


def _band_entry(buffer, t: float, first_index: int, centre: float, band: float) -> float:
    """Back from ``t`` while the buffered samples sit in the rest band: where the approach entered it for good.
    A lone noise sample beyond it (4 scales: ~1 in 700 samples with a scale from 50) is passed over."""
    t_rest = t
    outside = False
    for s in reversed(buffer):
        if s[0] > t:
            continue
        if s[2] < first_index:
            break
        if abs(s[1] - centre) > band:
            if outside:
                break
            outside = True
            continue
        outside = False
        t_rest = s[0]
    return t_rest


def _plausible_vertex(t_peak: float, x_peak: float, x_sample: float, h: float, curvature: float,
                      ts: np.ndarray, near: np.ndarray) -> bool:
    """A fitted vertex lies among the times of the samples ``near`` the extreme one (within ``h`` of it) and
    within the noise (``h``) and the sampling miss (half the curvature times the largest spacing of the fitted
    samples ``ts`` squared) of its value; beyond, one side was no parabola (a reversal into a creep and a stick:
    the flat side put a vertex 0.12 s before the stop) and the fit extrapolates."""
    dt = float(np.max(np.diff(ts))) if ts.size > 1 else 0.0
    return bool(near[0] <= t_peak <= near[-1]) and \
        abs(x_peak - x_sample) <= h + 0.5 * abs(curvature) * dt * dt + 1e-12 * max(1.0, abs(x_sample))


def _rest_error(scale: float, quantum: float, n: int, floor: float) -> float:
    """The rest position's standard error over one sample's: the median of ``n`` noisy samples, or a lattice
    value (an encoder's count: its rounding error stays), at least ``floor``, at most 1."""
    one = max(scale, quantum / math.sqrt(12.0))
    if one <= 0.0 or n <= 0:
        return 1.0
    return max(floor, min(1.0, max(quantum / math.sqrt(12.0), 1.2533 * scale / math.sqrt(n)) / one))


def _value_error(G: list[list[float]], g: list[float]) -> float:
    """sqrt(g' G^-1 g) for the normal matrix ``G = X'X``: the standard error of the fitted ``g . coef`` over one
    sample's (1: no gain)."""
    w = _solve3(G, g)
    if w is None:
        return 1.0
    var = g[0] * w[0] + g[1] * w[1] + g[2] * w[2]
    return math.sqrt(var) if 0.0 <= var < 1.0 else 1.0


def _golden_minimum(f, a: float, b: float, iterations: int) -> float:
    """The middle of the bracket a golden-section search for the minimum of ``f`` on [a, b] leaves after
    ``iterations`` steps (one evaluation each)."""
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - golden * (b - a), a + golden * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - golden * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + golden * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def _kinked_vertex(ts: np.ndarray, xs: np.ndarray, kind: int, guess: float
                   ) -> tuple[float, float, float] | None:
    """``(t, x, relative error)`` of the extreme of two parabolas meeting with zero slope at t: a reversal
    under Coulomb friction.

    The friction torque flips with the velocity, so the deceleration before a reversal differs from the
    acceleration after it by 2 fC / m: the curvature jumps at the extreme.  For a given t the model
    ``x + c_left (s - t)^2 [s < t] + c_right (s - t)^2 [s >= t]`` is linear; t minimises the squared
    residuals (golden section in the samples' span around ``guess``).
    """
    scale = max(float(np.max(np.abs(ts))), 1e-300)
    u = ts / scale

    def design(tc: float) -> np.ndarray:
        d2 = (u - tc) ** 2
        left = u < tc
        return np.column_stack([np.ones_like(u), np.where(left, d2, 0.0), np.where(left, 0.0, d2)])

    def fit(tc: float) -> tuple[float, list[float], list[list[float]]]:
        X = design(tc)
        solved = _least_squares3(X, xs)
        if solved is None:
            return math.inf, [0.0, 0.0, 0.0], [[0.0] * 3] * 3
        coef, G = solved
        res = xs - X @ np.array(coef)
        return float(res @ res), coef, G

    inner = np.sort(u)
    lo, hi = float(inner[1]), float(inner[-2])
    if not lo < guess / scale < hi:
        return None
    tc = _golden_minimum(lambda trial: fit(trial)[0], lo, hi, 40)
    sse, coef, G = fit(tc)
    if not math.isfinite(sse) or kind * coef[1] >= 0.0 or kind * coef[2] >= 0.0:  # not that kind on both sides
        return None
    return tc * scale, float(coef[0]), _value_error(G, [1.0, 0.0, 0.0])


def _from_fit(fit: MapFit, common: dict, exact: bool = False) -> EnvelopeEstimate:
    r, c = fit.r, fit.c
    point, q = point_class(r, c, fit.first_amplitude)
    if exact and fit.amplitudes[-1] > GROWTH_FACTOR * fit.amplitudes[0]:
        point = Envelope.GROWING
    envelope = point if exact else confident_class(fit)
    limit = c / (r - 1.0) if r > 1.0 and c > 0.0 else None
    return EnvelopeEstimate(envelope, r=r, c=c, q=q, limit_cycle_amplitude=limit, delta=fit.delta(),
                            r_ci=fit.r_ci, c_ci=fit.c_ci, q_ci=fit.q_ci, delta_ci=fit.delta_ci(),
                            point_envelope=point, **common)


def _data_centre(extrema: list[tuple[float, float]]) -> float | None:
    """The median of (e_k + 2 e_{k+1} + e_{k+2}) / 4: the centre of the oscillation (Coulomb offsets cancel);
    None below four reversals (one triple is no evidence against a setpoint)."""
    if len(extrema) < 4:
        return None
    e = np.array([x for _, x in extrema])
    return float(np.median((e[:-2] + 2.0 * e[1:-1] + e[2:]) / 4.0))


#: A setpoint this far from the data's centre, relative to the first amplitude, is a mismatch.
SETPOINT_TOLERANCE = 0.1


def _measured_about(reversals: list[tuple[float, float]], setpoint: float, h: float
                    ) -> tuple[float, float | None, list[str]]:
    """``(centre, data's centre, warnings)``: the amplitudes are measured about the given setpoint unless the
    data's centre (:func:`_data_centre` of the reversals) is off it by more than :data:`SETPOINT_TOLERANCE` of
    the first amplitude and ``3 h``; then about that centre, with a warning naming both."""
    estimated = _data_centre(reversals)
    if estimated is not None and reversals:
        first = abs(reversals[0][1] - estimated)
        if abs(estimated - setpoint) > max(SETPOINT_TOLERANCE * first, 3.0 * h):
            return estimated, estimated, [f"the setpoint {setpoint:.6g} rad is not the data's centre "
                                          f"{estimated:.6g} rad: amplitudes measured about the data's centre"]
    return setpoint, estimated, []


def _off_setpoint(amplitudes: list[float], extrema: list[tuple[float, float]], final: bool, h: float,
                  creep_near: bool, setpoint: float) -> str | None:
    """The warning where the motion is not about the setpoint the amplitudes are measured from, else None.

    In a loop that pulls the disk towards the setpoint a reversal short of it is a stop, and the stop that
    lasts lies inside the stick band, nearer than any reversal: every reversal but the last crosses it
    (A_k > 0), at rest the rest lies no farther from it than the last reversal (within ``h``), and a last
    reversal short of it is a creep of the noise just before the rest (``creep_near``: it lay near the rest, or
    there was none).  A setpoint outside the motion breaks these where too few reversals give the data's centre
    (:func:`_measured_about`).
    """
    crossed = all(a > 0.0 for a in amplitudes[1:-1])  # A_0 >= 0 by its sign
    nearer = not final or len(amplitudes) < 2 or abs(amplitudes[-1]) <= amplitudes[-2] + h
    if crossed and nearer and creep_near:
        return None
    xs = [x for _, x in extrema]
    return (f"the setpoint {setpoint:.6g} rad is not the centre of the motion ({min(xs):.6g} to {max(xs):.6g} rad: "
            "a reversal short of it, or a rest farther from it than the last reversal) and too few reversals give "
            "the data's centre: no class")


def _amplitudes(extrema: list[tuple[float, float]], kinds: list[int], setpoint: float
                ) -> tuple[list[float], list[float]]:
    """Signed amplitudes about ``setpoint``: maxima and minima alternate, A_0 > 0."""
    if not extrema:
        return [], []
    sign0 = 1.0 if extrema[0][1] - setpoint >= 0.0 else -1.0
    kind0 = kinds[0]
    amplitudes = [sign0 * (kind * kind0) * (x - setpoint) for (_, x), kind in zip(extrema, kinds)]
    return amplitudes, [t for t, _ in extrema]
