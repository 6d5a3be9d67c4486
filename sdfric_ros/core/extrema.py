"""The sample-level geometry of the envelope estimator: refined extrema and the rest window.

:func:`refine_extreme` places a confirmed reversal between samples (a least-squares
parabola, or a plateau's middle on an encoder lattice); :func:`rest_window` decides
whether a window of samples is a standstill and where its centre and band lie.
Both read the estimator's ring of recent samples ``(t, x, index)`` and keep no
state; :mod:`sdfric_ros.core.envelope` calls them (docs/design.md, "Envelope
estimation on measured data").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sdfric_ros.core.halfcycles import _golden_minimum, _kinked_vertex, _least_squares3, _plausible_vertex, _vertex

__all__ = ["REFINE_WIDTH", "REFINE_FRACTION", "LATTICE_COUNTS", "LATTICE_FRACTION", "MIN_RELATIVE_ERROR",
           "LATTICE_LEVEL_ERROR", "LATTICE_FEW_COUNTS",
           "FLOOR", "START_REACH", "START_SPAN", "START_TOLERANCE", "START_RELATIVE",
           "START_SCATTER", "REST_HALF_CYCLES", "REST_NOISE_RANGE", "STOP_FRACTION", "STOP_SIGNAL", "STOP_SCATTER",
           "STOP_CANDIDATES", "STOP_SAMPLES", "RestWindow",
           "refine_extreme", "refine_stop", "starts_in_motion", "rest_range", "rest_span", "rest_window"]

#: Extrema are refined over the samples where the parabola drops by up to this many hysteresis widths ...
REFINE_WIDTH = 3.0
#: ... but at most this fraction of the half swing (the parabola's misfit grows with the window).
REFINE_FRACTION = 0.1
#: On an encoder lattice the parabola spans up to this many counts below the extreme ...
LATTICE_COUNTS = 8.0
#: ... and at most this fraction of the half swing.
LATTICE_FRACTION = 0.25
#: The smallest standard error of a refined extremum over one sample's (quantization errors of nearby samples
#: are not independent: the least-squares value alone would overstate the gain).
MIN_RELATIVE_ERROR = 0.25
#: On a lattice, a vertex fitted through L <= LATTICE_FEW_COUNTS distinct counts is uncertain by at least this
#: over sqrt(L), over one sample's q/sqrt(12) (measured over A, C, D, E at 2^8-2^12 counts/rev, 30 zeros each:
#: the rms error through 2 and 3 counts was 0.60 and 0.49 where the least-squares value said 0.36 and 0.33;
#: through 4 and more the least-squares value held, 0.40 against 0.34 at 2^8 and 0.37 against 0.36 at 2^10).
LATTICE_LEVEL_ERROR = 0.85
LATTICE_FEW_COUNTS = 3
#: Relative: the smallest hysteresis and rest band, for noise-free data.
FLOOR = 1e-12
#: Whether a run starts in motion is judged on the samples within this many hysteresis widths of its start
#: (at least :data:`REFINE_FRACTION` of the first swing) ...
START_REACH = 4.0
#: ... but within this fraction of it (over a quarter of a cosine's swing, the parabola's own misfit implies
#: an extremum 5e-4 of the swing away; over half, 6.5e-3) ...
START_SPAN = 0.25
#: ... and it does where the extremum their parabola implies lies beyond this many hysteresis widths ...
START_TOLERANCE = 0.5
#: ... (at least this fraction of the first swing, and this many times the scatter about the parabola) from
#: the parabola's start.
START_RELATIVE = 1e-3
START_SCATTER = 2.0

#: The stop of a rest is fitted over the approach within this fraction of the last half swing of the rest ...
STOP_FRACTION = 0.5
#: ... where the approach rises at least this many samples' errors above the rest (else it is not seen) ...
STOP_SIGNAL = 8.0
#: ... and the fit's residual scatter stays within this many samples' errors (else no parabola: a misfit);
STOP_SCATTER = 2.0
#: the stop is searched among at most about this many sample times, then between the best one's neighbours,
STOP_CANDIDATES = 200
#: in at most about this many samples (a longer approach and rest are thinned out evenly).
STOP_SAMPLES = 2000

Sample = tuple[float, float, int]  # (time [s], angle [rad], index of the sample in the whole stream)


def refine_extreme(buffer: Sequence[Sample], t: float, x: float, index: int, kind: int, h: float,
                   quantum: float, swing: float = math.inf, first_index: int = 0) -> tuple[float, float, float]:
    """The extreme's time, position and relative error: an LS parabola, plateau middle, or the raw sample.

    Two stages: a parabola through the samples within ``h`` of the extreme sample gives the vertex
    time and the curvature; then the samples within the time the curvature needs to drop by
    ``REFINE_WIDTH h`` (at most :data:`REFINE_FRACTION` of the half swing from the last extremum, so
    that the parabola still fits) on either side of the vertex -- chosen by time, not by their noisy
    values, which would bias the vertex -- give the final parabola.

    Parameters
    ----------
    buffer : sequence of (float, float, int)
        The recent samples ``(t, x, index)`` in order (the estimator's ring).
    t, x, index
        The extreme sample: its time [s], angle [rad] and stream index.
    kind : int
        +1 for a maximum, -1 for a minimum.
    h : float
        The hysteresis in force [rad] (0 when none yet).
    quantum : float
        The encoder step q-hat [rad]; 0 without a lattice.
    swing : float
        The distance from the previous extremum [rad] (bounds the refinement window).
    first_index : int
        The run's first stream index: the refinement never reaches across it (a reset).

    Returns
    -------
    (float, float, float)
        The vertex time [s] and angle [rad], and its standard error over one sample's (at least
        :data:`MIN_RELATIVE_ERROR`; 1 for the raw sample or a plateau's middle): the amplitude fit weighs
        the amplitudes by it.

    Examples
    --------
    >>> ts = np.arange(-5, 6) * 1e-3
    >>> buf = [(float(s), float(1.0 - 50.0 * (s - 2e-4) ** 2), k) for k, s in enumerate(ts)]
    >>> t_peak, x_peak, err = refine_extreme(buf, *buf[5], kind=1, h=1e-4, quantum=0.0)
    >>> round(t_peak, 9), round(x_peak, 12)
    (0.0002, 1.0)
    """
    n = len(buffer)
    k = index - buffer[0][2]
    if k < 0 or k >= n:
        return t, x, 1.0
    first = max(0, first_index - buffer[0][2])  # never across the start of the run (a reset)
    width = min(REFINE_WIDTH * h, REFINE_FRACTION * 0.5 * swing)
    if quantum > 0.0:  # an encoder: interpolate across more counts (its error is q, not the parabola's)
        width = max(width, min(LATTICE_COUNTS * quantum, LATTICE_FRACTION * 0.5 * swing))
    lo = k
    while lo > first and kind * (x - buffer[lo - 1][1]) <= h:
        lo -= 1
    hi = k
    while hi < n - 1 and kind * (x - buffer[hi + 1][1]) <= h:
        hi += 1
    lo, hi = min(lo, max(k - 1, first)), max(hi, min(k + 1, n - 1))
    ts = np.array([buffer[i][0] for i in range(lo, hi + 1)]) - t
    xs = np.array([buffer[i][1] for i in range(lo, hi + 1)])
    equal = xs == x
    if np.count_nonzero(equal) > 1 and np.unique(xs).size < 3:
        # a plateau (a stick; an encoder count with too few counts below it to interpolate): its middle
        return t + 0.5 * (ts[equal][0] + ts[equal][-1]), x, 1.0
    if xs.size < 3 or k == lo or k == hi:
        return t, x, 1.0  # one-sided (the start of the run): the sample itself
    stage1 = _vertex(ts, xs, kind)
    if stage1 is None:
        return t, x, 1.0
    t_peak, x_peak, curvature, error = stage1
    if not _plausible_vertex(t_peak, x_peak, x, h, curvature, ts, ts):
        return t, x, 1.0
    fitted = xs
    if width > 0.0:
        reach = math.sqrt(width / abs(curvature))
        lo2, hi2 = k, k
        while lo2 > first and buffer[lo2 - 1][0] - t >= t_peak - reach:
            lo2 -= 1
        while hi2 < n - 1 and buffer[hi2 + 1][0] - t <= t_peak + reach:
            hi2 += 1
        if hi2 - lo2 >= 2 and lo2 < k < hi2:
            ts2 = np.array([buffer[i][0] for i in range(lo2, hi2 + 1)]) - t
            xs2 = np.array([buffer[i][1] for i in range(lo2, hi2 + 1)])
            second = _kinked_vertex(ts2, xs2, kind, t_peak) if ts2.size >= 6 else _vertex(ts2, xs2, kind)
            if second is not None and _plausible_vertex(second[0], second[1], x, h, curvature, ts2, ts):
                t_peak, x_peak, error, fitted = second[0], second[1], second[-1], xs2
    if quantum > 0.0:  # through few counts the samples' quantization errors are one error, not many
        levels = np.unique(fitted).size
        if levels <= LATTICE_FEW_COUNTS:
            error = max(error, LATTICE_LEVEL_ERROR / math.sqrt(levels))
    return t + t_peak, x_peak, max(error, MIN_RELATIVE_ERROR)


def starts_in_motion(buffer: Sequence[Sample], start_index: int, h: float, swing: float,
                     end_index: int | None = None) -> bool:
    """Whether the data begin with the disk already moving: then the run's first sample is no extremum.

    A run that starts at rest (the paper's x0, v0 = 0; a reset) starts at a vertex of its motion; one whose
    data begin mid-swing (a monitor started late, a recording cut) starts past a reversal it did not see, or
    short of one.  A parabola through the samples from the first on, within
    ``max(START_REACH h, REFINE_FRACTION swing)`` of it (at most ``START_SPAN swing``), implies where that
    reversal is; farther from the parabola's start than ``max(START_TOLERANCE h, START_RELATIVE swing,
    START_SCATTER scatter)``, the run started in motion.

    Parameters
    ----------
    buffer : sequence of (float, float, int)
        The recent samples ``(t, x, index)`` in order (the estimator's ring).
    start_index : int
        The run's first stream index, where its first extremum is.
    h : float
        The hysteresis in force [rad].
    swing : float
        The distance from the first extremum to the next [rad].
    end_index : int, optional
        The stream index of the next extremum's sample: the window ends there at the latest.

    Returns
    -------
    bool
        False also where the run's first samples are no longer in ``buffer`` or fewer than three lie in the
        window (nothing to tell: the caller decides).

    Examples
    --------
    >>> ts = np.arange(40) * 1e-3
    >>> at_rest = [(float(s), float(0.4 * np.cos(30.0 * s)), k) for k, s in enumerate(ts)]
    >>> past_peak = [(float(s), float(0.4 * np.cos(30.0 * s + 0.3)), k) for k, s in enumerate(ts)]
    >>> starts_in_motion(at_rest, 0, 1e-3, 0.8), starts_in_motion(past_peak, 0, 1e-3, 0.8)
    (False, True)
    """
    if not buffer:
        return False
    k0 = start_index - buffer[0][2]
    if k0 < 0 or k0 >= len(buffer):
        return False
    reach = min(max(START_REACH * h, REFINE_FRACTION * swing), START_SPAN * swing)
    t0, x0, _ = buffer[k0]
    ts, xs = [], []
    for i in range(k0, len(buffer)):
        t, x, index = buffer[i]
        if (end_index is not None and index > end_index) or (len(ts) >= 3 and abs(x - x0) > reach):
            break
        ts.append(t - t0)
        xs.append(x - x0)
    if len(ts) < 3:
        return False
    u = np.asarray(ts) / ts[-1]  # time scaled to [0, 1], as the refinements' parabolas
    y = np.asarray(xs)
    V = np.column_stack([u * u, u, np.ones_like(u)])
    fit = _least_squares3(V, y)
    if fit is None:
        return False
    (a2, a1, _), _ = fit
    # the fit's own scatter (noise; an encoder's steps, before the hysteresis knows of them) is no motion
    scatter = math.sqrt(float(np.sum((y - V @ np.array(fit[0])) ** 2)) / (u.size - 3)) if u.size > 3 else 0.0
    tolerance = max(START_TOLERANCE * h, START_RELATIVE * swing, START_SCATTER * scatter)
    if a2 == 0.0:
        return abs(a1) > tolerance
    # the parabola's extremum from its own start (not from the first sample: that sample's noise is no motion)
    return bool(a1 * a1 / (4.0 * abs(a2)) > tolerance)


#: A standstill must also outlast this many of the run's recent half-cycles to be a rest (:func:`rest_span`).
REST_HALF_CYCLES = 2.0
#: A standstill of n samples may span the hysteresis or this many sigma-hat times sqrt(2 ln n), whichever is
#: wider: white noise's range over n samples has its 99.9 % quantile near 2.4 sqrt(2 ln n) sigma (n = 50 to
#: 4096), and sigma-hat runs near 0.85 sigma.  Without it a rest longer than a few hundred samples outgrew the
#: hysteresis (8 sigma-hat, ~6.5 sigma): noise was confirmed as reversals, which lengthened the standstill
#: :func:`rest_span` asks for, and the rest was never found.  (3.2, for sigma-hat = 0.75 sigma, widened the
#: windows of a few tens of samples too, which the hysteresis bounded well: rests up to 7 ms early at A.)
REST_NOISE_RANGE = 2.8


def rest_span(rest_time: float, extrema: Sequence[tuple[float, float]], t: float, t_start: float) -> float:
    """How long a standstill ending at ``t`` must last to be a rest [s].

    ``rest_time``, or longer where the run's own time scale says a slow motion may hold still that long: a
    slow reversal at a small amplitude stays within the hysteresis for much of a half-cycle (on a coarse
    encoder, one count for tens of ms).  So also two recent half-cycles (any window of two holds a whole
    swing: spanning less than the hysteresis, the motion after it stays within the hysteresis of the
    window's centre) and half the time since the last extremum (a swing slowing into its reversal is no
    rest before it has held still for as long as it moved; a rest reached at the end of a swing is).

    Parameters
    ----------
    rest_time : float
        The shortest rest [s].
    extrema : sequence of (float, float)
        The run's extrema so far, (time [s], angle [rad]); the half-cycle is the longest of the last three.
    t, t_start : float
        Now and the run's first sample [s].

    Returns
    -------
    float

    Examples
    --------
    >>> round(rest_span(0.05, [(0.0, 0.4), (0.065, -0.37), (0.13, 0.35)], 0.2, 0.0), 6)
    0.13
    >>> rest_span(0.05, [], 0.3, 0.0)     # the first swing has lasted 0.3 s
    0.15
    """
    recent = [te for te, _ in extrema[-4:]]
    half_cycle = max((b - a for a, b in zip(recent, recent[1:])), default=0.0)
    since = t - (recent[-1] if recent else t_start)
    return max(float(rest_time), REST_HALF_CYCLES * half_cycle, 0.5 * since)


def rest_range(hysteresis: float, noise: float | None, n: int) -> float:
    """The widest a standstill of ``n`` samples may span [rad]: the hysteresis, or the range white noise of
    sigma-hat ``noise`` reaches over ``n`` samples (:data:`REST_NOISE_RANGE`), whichever is wider.

    Parameters
    ----------
    hysteresis : float
        The hysteresis in force [rad].
    noise : float or None
        sigma-hat [rad]; None or 0: the hysteresis alone (a given hysteresis, an encoder's lattice).
    n : int
        The samples in the standstill's window.

    Returns
    -------
    float

    Examples
    --------
    >>> [round(rest_range(8e-3, sigma, n), 4) for sigma, n in ((1e-3, 50), (1e-3, 1000), (0.0, 1000))]
    [0.008, 0.0104, 0.008]
    """
    if not noise or n < 2:
        return hysteresis
    return max(hysteresis, REST_NOISE_RANGE * noise * math.sqrt(2.0 * math.log(n)))


@dataclass(frozen=True)
class RestWindow:
    """A standstill's robust centre [rad], scale (MAD, as a standard deviation) [rad] and band half-width [rad]."""

    centre: float
    scale: float
    band: float


def rest_window(times: np.ndarray, window: np.ndarray, quantum: float, value_range: float) -> RestWindow | None:
    """Whether a window of samples that spans less than the hysteresis is a standstill, and its band.

    A slow last creep (a half-cycle smaller than the hysteresis) is no rest yet: the drift of a line fitted
    to the window must stay within its own residual scatter (a creep is a line, not noise) and within one
    encoder step.

    Parameters
    ----------
    times, window : numpy.ndarray
        The window's sample times [s] and angles [rad] (at least two samples).
    quantum : float
        The encoder step q-hat [rad]; 0 without a lattice.
    value_range : float
        max - min of the window [rad]: the band where most samples sit on one count (an encoder's flicker).

    Returns
    -------
    RestWindow or None
        None when the window drifts.

    Examples
    --------
    >>> t = np.linspace(0.0, 0.05, 51)
    >>> round(rest_window(t, 0.2 + 1e-6 * np.cos(7e3 * t), 0.0, 2e-6).centre, 6)
    0.2
    >>> rest_window(t, 0.2 + 1e-3 * t, 0.0, 5e-5) is None      # a creep
    True
    """
    centre = float(np.median(window))
    scale = 1.4826 * float(np.median(np.abs(window - centre)))
    u = times - times.mean()
    suu = float(u @ u)
    slope = float(u @ (window - window.mean())) / suu if suu > 0.0 else 0.0
    residual = window - window.mean() - slope * u
    scatter = 1.4826 * float(np.median(np.abs(residual - np.median(residual))))
    span = float(times[-1] - times[0])
    if abs(slope) * span > max(4.0 * scatter * span / math.sqrt(suu) if suu > 0.0 else 0.0, 1.01 * quantum,
                               FLOOR * max(1.0, abs(centre))):
        return None
    band = max(4.0 * scale, 1.01 * quantum, FLOOR * max(1.0, abs(centre)))
    if scale == 0.0 and quantum > 0.0:  # most samples on one count (an encoder's flicker): the window's range
        band = max(band, value_range)
    return RestWindow(centre, scale, band)


def refine_stop(times: np.ndarray, xs: np.ndarray, t_band: float, centre: float, one_error: float,
                swing: float) -> float | None:
    """When the disk stopped: the vertex ``t_s`` of ``X + c s^2 + e s^3``, ``s = max(t_s - t, 0)``, fitted through
    the approach and the rest (the cubic: the deceleration changes with the velocity, viscous damping).

    A disk that sticks decelerates to zero velocity, so just before the stop its angle is a parabola whose
    vertex is the stop, and after it a constant.  Where that approach is slow, its last samples lie inside
    the rest band long before the stop (``t_band``, where the samples entered the band for good, is then
    early by the time the approach spends within the noise); the fit puts the stop where the motion ends,
    whichever side of ``t_band`` it lies.  The widest approach within :data:`STOP_FRACTION` of the swing
    (halved while the fit's scatter exceeds the noise) is used, with as many rest samples after it (ten at
    least); on an encoder lattice the counts' rounding is the noise.

    Parameters
    ----------
    times, xs : numpy.ndarray
        The samples after the last reversal up to now [s], [rad] (the rest window among them).
    t_band : float
        Where the samples entered the rest band for good [s].
    centre : float
        The rest position [rad].
    one_error : float
        One sample's standard error (the rest's noise scale, or an encoder's q/sqrt(12)) [rad]; 0 (exact data):
        no fit, ``t_band`` is the sample at the stop.
    swing : float
        The distance from the last reversal to the rest position [rad]: the approach is fitted within
        :data:`STOP_FRACTION` of it.

    Returns
    -------
    float or None
        t_s [s]; None where the approach is not seen above the noise (:data:`STOP_SIGNAL`), is no parabola
        (:data:`STOP_SCATTER`) or has fewer than three samples.

    Examples
    --------
    >>> t = np.arange(200) * 1e-3
    >>> x = 0.01 + 0.02 * np.minimum(t - 0.1234, 0.0) ** 2 + 1e-7 * np.cos(9e3 * t)
    >>> round(refine_stop(t, x, 0.09, 0.01, 1e-7, 0.01), 4)
    0.1234
    """
    if one_error <= 0.0 or times.size < 6:
        return None
    k = int(np.searchsorted(times, t_band))
    fraction = STOP_FRACTION
    while True:  # the widest approach the model fits within the noise (a long one is no parabola)
        first = k
        while first > 0 and abs(xs[first - 1] - centre) <= fraction * swing:
            first -= 1
        if k - first < 3:
            return None
        end = min(times.size, k + max(k - first, 10))
        step = max(1, (end - first) // STOP_SAMPLES)  # a long approach: every step-th sample is enough
        t, x = times[first:end:step], xs[first:end:step]
        t_s = _stop_search(t, x, t[2::max(1, (t.size - 2) // STOP_CANDIDATES)])
        level, curvature, sse = _stop_fit(t, x, t_s)
        side = 1.0 if x[0] > level else -1.0
        if side * curvature <= 0.0 or side * (x[0] - level) < STOP_SIGNAL * one_error:
            return None
        if math.sqrt(sse / max(t.size - 4, 1)) <= STOP_SCATTER * one_error:
            return t_s
        fraction *= 0.5


def _stop_fit(t: np.ndarray, x: np.ndarray, t_s: float) -> tuple[float, float, float]:
    """``(X, c, squared residuals)`` of the least-squares ``X + c s^2 + e s^3``, ``s = max(t_s - t, 0)``: the
    approach's deceleration changes with the velocity (viscous damping), hence the cubic term."""
    s = np.maximum(t_s - t, 0.0)
    X = np.column_stack([np.ones_like(s), s * s, s * s * s])
    coef, *_ = np.linalg.lstsq(X, x, rcond=None)
    res = x - X @ coef
    return float(coef[0]), float(coef[1]), float(res @ res)


def _stop_search(t: np.ndarray, x: np.ndarray, candidates: np.ndarray) -> float:
    """The t_s of the least squares: the best of ``candidates`` (increasing sample times), then a golden section
    between its neighbours."""
    s = np.maximum(candidates[:, None] - t[None, :], 0.0)  # (candidates, samples)
    s2 = s * s
    s3 = s2 * s
    moments = [np.full(candidates.size, float(t.size)), s2.sum(axis=1), s3.sum(axis=1), (s2 * s2).sum(axis=1),
               (s2 * s3).sum(axis=1), (s3 * s3).sum(axis=1)]  # sums of s^0, s^2, s^3, s^4, s^5, s^6
    G = np.stack([np.stack([moments[0], moments[1], moments[2]], axis=1),
                  np.stack([moments[1], moments[3], moments[4]], axis=1),
                  np.stack([moments[2], moments[4], moments[5]], axis=1)], axis=1)
    rhs = np.stack([np.full(candidates.size, float(x.sum())), s2 @ x, s3 @ x], axis=1)
    ok = np.abs(np.linalg.det(G)) > 1e-300
    sse = np.full(candidates.size, np.inf)
    if np.any(ok):
        coef = np.linalg.solve(G[ok], rhs[ok][..., None])[..., 0]
        sse[ok] = float(x @ x) - np.einsum("ki,ki->k", coef, rhs[ok])  # the normal equations' identity
    best = int(np.argmin(sse))
    lo, hi = float(candidates[max(best - 1, 0)]), float(candidates[min(best + 1, candidates.size - 1)])
    return _golden_minimum(lambda t_s: _stop_fit(t, x, t_s)[2], lo, hi, 30)
