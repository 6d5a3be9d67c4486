"""The robust fit of the half-cycle map A_{k+1} = r A_k - c, its 95 % intervals, and the confident class.

:func:`fit_map` fits ``(A_0, r, c)`` to the whole sequence of half-cycle amplitudes
(Gauss-Newton, Huber-weighted from :data:`ROBUST_MIN_PAIRS` pairs on), with the
covariance of the weighted fit and Student-t quantiles on ``n - 3`` degrees of
freedom.  :func:`confident_class` names an envelope class only when the 95 %
interval of ``q = (1 - r) A_0 / c`` is clear of the class limits (docs/design.md,
"Envelope classes"); the limits ``q = k`` are tested as the linear combinations
``L(k) = (1 - r) A_0 - k c`` of the fitted parameters, whose intervals are exact
for a linear fit (no delta method across ``c = 0``).  Anything else is
``undecided``.

Examples
--------
>>> import numpy as np
>>> a = [0.4]
>>> for k in range(11):
...     a.append(0.9 * a[-1] - 0.004 + 1e-5 * (-1) ** k)          # r = 0.9, c = 0.004: convex
>>> a = np.array(a)
>>> fit = fit_map(a, amplitude_std=1e-5)
>>> round(fit.r, 3), round(fit.c, 4), str(confident_class(fit))
(0.9, 0.004, 'convex')
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from sdfric_ros.core.contracts import Envelope
from sdfric_ros.core.errors import InputError

__all__ = ["LINEAR_BAND", "GROWTH_FACTOR", "ROBUST_MIN_PAIRS", "MapFit", "sequence", "fit_map",
           "confident_class", "point_class"]

#: |q| at or below this is a linear envelope.
LINEAR_BAND = 0.05
#: A last half-cycle amplitude this many times the first is a growing envelope (the simulators' growth rule).
GROWTH_FACTOR = 1.02
#: Pairs below which the fit is ordinary least squares (Huber weights need a residual scale).
ROBUST_MIN_PAIRS = 6
_HUBER = 1.345
_LEVEL = 0.95


@dataclass(frozen=True)
class MapFit:
    """``A_{k+1} = r A_k - c`` fitted to the amplitude sequence; intervals are None without degrees of freedom.

    The parameters are ``(A_0, r, c)``: the sequence ``A_k`` is fitted as a whole, each measured amplitude
    entering once (more precise than regressing pairs, where each amplitude is also a noisy regressor).
    """

    first_amplitude: float  # A_0 as fitted
    r: float
    c: float
    cov: np.ndarray  # 3 x 3 covariance of (A_0, r, c)
    dof: int
    amplitudes: np.ndarray  # the measured A_0, A_1, ...
    amplitude_std: float
    residual_std: float

    @property
    def n_amplitudes(self) -> int:
        return int(self.amplitudes.size)

    @property
    def t_quantile(self) -> float:
        return t_quantile(self.dof) if self.dof > 0 else math.inf

    def _interval(self, value: float, grad: np.ndarray) -> tuple[float, float] | None:
        if self.dof <= 0 or not np.all(np.isfinite(self.cov)):
            return None
        with np.errstate(all="ignore"):  # a diverging run's amplitudes reach 1e100
            var = float(grad @ self.cov @ grad)
        if not math.isfinite(var) or var < 0.0:
            return None
        half = self.t_quantile * math.sqrt(var)
        return value - half, value + half

    @property
    def r_ci(self) -> tuple[float, float] | None:
        return self._interval(self.r, np.array([0.0, 1.0, 0.0]))

    @property
    def c_ci(self) -> tuple[float, float] | None:
        return self._interval(self.c, np.array([0.0, 0.0, 1.0]))

    @property
    def q(self) -> float | None:
        return (1.0 - self.r) * self.first_amplitude / self.c if self.c > 0.0 else None

    @property
    def q_ci(self) -> tuple[float, float] | None:
        """The delta-method interval of q (for reading; the class decision uses :meth:`limit_interval`)."""
        q = self.q
        if q is None:
            return None
        a0, r, c = self.first_amplitude, self.r, self.c
        return self._interval(q, np.array([(1.0 - r) / c, -a0 / c, -q / c]))

    def delta(self) -> float | None:
        """Delta = c / (1 + r), the stick-band half-width fC/kp [rad].

        Returns
        -------
        float or None
            None unless c > 0 and r > -1.
        """
        return self.c / (1.0 + self.r) if self.c > 0.0 and self.r > -1.0 else None

    def delta_ci(self) -> tuple[float, float] | None:
        """The 95 % interval of :meth:`delta` [rad] (delta method from the covariance of ``(A_0, r, c)``).

        Returns
        -------
        (float, float) or None
            None where :meth:`delta` is None, without degrees of freedom or with a non-finite covariance.
        """
        d = self.delta()
        if d is None:
            return None
        return self._interval(d, np.array([0.0, -d / (1.0 + self.r), 1.0 / (1.0 + self.r)]))

    def limit_interval(self, k: float) -> tuple[float, float] | None:
        """The interval of ``L(k) = (1 - r) A_0 - k c``: q > k  <=>  L(k) > 0 where c > 0.

        Parameters
        ----------
        k : float
            The class limit in q (e.g. -1, -:data:`LINEAR_BAND`, :data:`LINEAR_BAND`).

        Returns
        -------
        (float, float) or None
            The 95 % interval of L(k) [rad]; None without degrees of freedom or with a non-finite covariance.
        """
        a0, r = self.first_amplitude, self.r
        return self._interval((1.0 - r) * a0 - k * self.c, np.array([1.0 - r, -a0, -k]))


@functools.lru_cache(maxsize=256)
def t_quantile(dof: int) -> float:
    """Student's t quantile of the 95 % intervals (of the map fit and the identification) for ``dof`` degrees of
    freedom; cached: scipy's ppf costs ~0.2 ms and every monitor status asks for several.

    Parameters
    ----------
    dof : int
        Degrees of freedom > 0.

    Returns
    -------
    float
        The 97.5 % quantile (12.71 at one degree of freedom, -> 1.96 for many).
    """
    return float(stats.t.ppf(0.5 + _LEVEL / 2, dof))


def sequence(first: float, r: float, c: float, n: int) -> np.ndarray:
    """``A_0 .. A_{n-1}`` of the map ``A_{k+1} = r A_k - c`` (closed form; r = 1 is the linear sequence).

    Parameters
    ----------
    first, r, c : float
        A_0 [rad], the ratio and the decrement [rad] of the map.
    n : int
        Number of amplitudes.

    Returns
    -------
    ndarray
        Shape ``(n,)`` [rad]; within 1e-9 of r = 1 the expansion to first order in ``r - 1``.

    Examples
    --------
    >>> sequence(0.4, 0.5, 0.1, 3).round(12).tolist(), sequence(0.4, 1.0, 0.1, 3).round(12).tolist()
    ([0.4, 0.1, -0.05], [0.4, 0.3, 0.2])
    """
    k = np.arange(n, dtype=float)
    if abs(r - 1.0) < 1e-9:
        return first - c * k + 0.5 * (r - 1.0) * k * (2.0 * first - c * (k - 1.0))
    rk = r ** k
    return first * rk - c * (rk - 1.0) / (r - 1.0)


def _jacobian(first: float, r: float, c: float, n: int) -> np.ndarray:
    """d A_k / d (A_0, r, c) by recursion (exact, any r)."""
    J = np.zeros((n, 3))
    a = first
    da = np.array([1.0, 0.0, 0.0])
    J[0] = da
    for k in range(1, n):
        da = np.array([r * da[0], a + r * da[1], r * da[2] - 1.0])
        a = r * a - c
        J[k] = da
    return J


def fit_map(amplitudes: np.ndarray, *, amplitude_std: float = 0.0, relative_std: np.ndarray | None = None,
            iterations: int = 50) -> MapFit:
    """Fit ``(A_0, r, c)`` of the map ``A_{k+1} = r A_k - c`` to the measured amplitudes; see :class:`MapFit`.

    Gauss-Newton from the pairs' least-squares line, Huber-weighted from :data:`ROBUST_MIN_PAIRS` pairs on.

    Parameters
    ----------
    amplitudes : array_like
        ``A_0, A_1, ...`` [rad], at least three.
    amplitude_std : float
        The measurement error of one amplitude [rad]: a floor for the Huber scale.
    relative_std : array_like, optional
        Each amplitude's error relative to the others' (weights 1 / relative_std**2; default all equal).
    iterations : int
        The most Gauss-Newton steps.

    Returns
    -------
    MapFit
        The fit on ``n - 3`` degrees of freedom (intervals None below four amplitudes); below
        :data:`ROBUST_MIN_PAIRS` pairs its scale is at least ``amplitude_std`` (a few residuals can be near
        zero by chance).

    Raises
    ------
    InputError
        Fewer than three amplitudes (a ValueError too).
    """
    with np.errstate(all="ignore"):  # a diverging run's amplitudes reach 1e100: non-finite results are handled
        return _fit_map(np.asarray(amplitudes, dtype=float), amplitude_std, relative_std, iterations)


def _fit_map(y: np.ndarray, amplitude_std: float, relative_std: np.ndarray | None, iterations: int) -> MapFit:
    n = y.size
    if n < 3:
        raise InputError(f"fit_map needs at least three amplitudes, got {n}")
    X = np.column_stack([y[:-1], -np.ones(n - 1)])
    r0, c0 = np.linalg.lstsq(X, y[1:], rcond=None)[0]
    theta = np.array([y[0], r0, c0])
    floor = max(float(amplitude_std), 1e-15 * max(1.0, float(np.max(np.abs(y)))))
    prior = np.ones(n) if relative_std is None else 1.0 / np.maximum(np.asarray(relative_std, float), 1e-3) ** 2
    w = prior.copy()
    robust = n - 1 >= ROBUST_MIN_PAIRS
    for _ in range(iterations):
        res = y - sequence(*theta, n)
        if robust:
            z = res * np.sqrt(prior)
            scale = max(1.4826 * float(np.median(np.abs(z - np.median(z)))), floor)
            w = prior * np.minimum(1.0, _HUBER * scale / np.maximum(np.abs(z), 1e-300))
        J = _jacobian(*theta, n)
        sw = np.sqrt(w)
        step, *_ = np.linalg.lstsq(J * sw[:, None], res * sw, rcond=None)
        if not np.all(np.isfinite(step)):
            break
        # a Gauss-Newton step may overshoot where r^k is far from linear (r well above 1): halve it until the
        # weighted squared residuals do not grow
        before = float(np.sum(w * res * res))
        for _ in range(30):
            trial = y - sequence(*(theta + step), n)
            if np.all(np.isfinite(trial)) and float(np.sum(w * trial * trial)) <= before:
                break
            step = 0.5 * step
        theta = theta + step
        if np.all(np.abs(step) <= 1e-13 * np.maximum(1.0, np.abs(theta))):
            break
    res = y - sequence(*theta, n)
    J = _jacobian(*theta, n)
    dof = n - 3
    try:
        inv = np.linalg.inv(J.T @ (w[:, None] * J))
    except np.linalg.LinAlgError:
        inv = np.full((3, 3), np.inf)
    # the scatter of all residuals (unweighted): Huber weights pick the estimate, not a smaller interval
    s2 = float(np.sum(prior * res ** 2)) / dof if dof > 0 else math.inf
    s2 = max(s2, (1e-15 * max(1.0, float(np.max(np.abs(y))))) ** 2)  # exact data: keep it finite
    if not robust:  # a scale from 1-3 residuals can be near zero by chance: not below the known error
        s2 = max(s2, float(amplitude_std) ** 2)
    cov = s2 * inv if dof > 0 else np.full((3, 3), np.inf)
    return MapFit(float(theta[0]), float(theta[1]), float(theta[2]), cov, dof, y, float(amplitude_std),
                  math.sqrt(s2) if math.isfinite(s2) else math.inf)


def point_class(r: float, c: float, first_amplitude: float) -> tuple[Envelope, float | None]:
    """The class of the point estimate alone (no interval): what the fitted numbers say.

    Parameters
    ----------
    r, c : float
        The map's ratio and decrement [rad].
    first_amplitude : float
        A_0 [rad].

    Returns
    -------
    (Envelope, float or None)
        The class from ``q = (1 - r) A_0 / c`` (growing below -1, concave below -:data:`LINEAR_BAND`, linear
        up to :data:`LINEAR_BAND`, else convex) and q; where c <= 0 or not finite, growing for r >= 1 else
        convex, and q None.

    Examples
    --------
    >>> [str(point_class(r, 0.04, 0.4)[0]) for r in (1.09, 1.0, 0.9, 1.2)]
    ['concave', 'linear', 'convex', 'growing']
    """
    if c <= 0.0 or not math.isfinite(c):
        return (Envelope.GROWING if r >= 1.0 else Envelope.CONVEX), None
    q = (1.0 - r) * first_amplitude / c
    if q < -1.0:
        return Envelope.GROWING, q
    if q < -LINEAR_BAND:
        return Envelope.CONCAVE, q
    if q <= LINEAR_BAND:
        return Envelope.LINEAR, q
    return Envelope.CONVEX, q


def _below(iv: tuple[float, float] | None) -> bool:
    return iv is not None and iv[1] < 0.0


def _above(iv: tuple[float, float] | None) -> bool:
    return iv is not None and iv[0] > 0.0


def confident_class(fit: MapFit) -> Envelope:
    """The class whose region holds q's whole 95 % interval, else ``undecided`` (see the module docstring).

    Parameters
    ----------
    fit : MapFit

    Returns
    -------
    Envelope
        ``growing`` also where the last amplitude exceeds the first by more than ``GROWTH_FACTOR - 1`` of it
        and by more than ``4 sqrt 2`` amplitude_std, whatever the fit says.
    """
    amplitudes = fit.amplitudes
    rise = float(amplitudes[-1] - amplitudes[0])
    if rise > (GROWTH_FACTOR - 1.0) * abs(amplitudes[0]) and rise > 4.0 * math.sqrt(2.0) * fit.amplitude_std:
        return Envelope.GROWING  # the amplitudes clearly increase, whatever the fit says
    grow, con, lin = (fit.limit_interval(k) for k in (-1.0, -LINEAR_BAND, LINEAR_BAND))
    if _below(grow):
        return Envelope.GROWING
    c_positive = _above(fit.c_ci)
    if c_positive and _below(con) and _above(grow):
        return Envelope.CONCAVE
    if c_positive and _above(con) and _below(lin):
        return Envelope.LINEAR
    if _above(lin):
        return Envelope.CONVEX
    return Envelope.UNDECIDED
