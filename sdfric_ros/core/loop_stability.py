"""Frictionless stability of the sampled PD loop with an input delay: the augmented one-step map.

The disk ``m x'' + b x' = u`` (Coulomb friction ignored: linear theory) is
sampled at ``t_j = j tau``; the controller computes from the sample ``x_j``
(setpoint 0)::

    c_j = -kp x_j - kd (x_j - x_{j-1}) / tau      (backward difference; kd = 0: the paper's P loop)

and ``c_j`` acts from ``t_j + d`` to ``t_{j+1} + d``.  With
``d = n tau + phi tau`` (integer ``n >= 0``, ``0 <= phi < 1``; ``phi`` within
1e-12 of 0 or 1 is taken as exactly 0 or the next ``n``, so ``d = tau`` is
``n = 1, phi = 0``) the torque is ``c_{j-n-1}`` on ``[t_j, t_j + phi tau)``
and ``c_{j-n}`` on ``[t_j + phi tau, t_{j+1})``.  Exact zero-order hold over
each piece (``phi1, phi2`` of :mod:`sdfric_ros.core.exponential`, exact also
at b = 0) makes the loop linear in the state::

    s_j = [x_j, v_j, x_{j-1}, c_{j-n-1}, ..., c_{j-1}]      (n + 4 components)

and ``s_{j+1} = M s_j``; the frictionless loop is stable iff the spectral
radius of ``M`` is below 1.  For ``d = kd = 0`` the nonzero eigenvalues of
``M`` are the multipliers of Eq. 14-15 (:mod:`sdfric_ros.core.stability`).

Internally everything is computed in the scaled state
``[x, tau v, x_{j-1}, c tau^2/m, ...]`` (a diagonal similarity: the same
eigenvalues) from ``theta = b tau/m``, the gain number ``kappa = kp tau^2/m``
and the derivative number ``gamma = kd tau/m``; the matrix is affine in
``kappa``, so a whole scan in ``kappa`` is one stacked eigenvalue call.

Small-theta asymptote (Colgate; Gil et al.)::

    kp_max ~ 2 (b + kd) / ((1 + 2 d/tau) tau)

holds as ``(b + kd) tau / m -> 0`` (kd / b and d / tau fixed): for the P
loop, the PD loop and -- measured, not proved -- the PD loop with a delay
together, with relative error ``O((b + kd) tau / m)`` (``theta = 1e-3``,
kd = b, d = tau: -0.08 %).  It fails where ``kd tau / m`` is not small (at
``kd tau / m = 0.3``, d = tau: 0.66 of the asymptote; at 1 with d >= tau the
loop is unstable for every kp); see :func:`small_theta_kp_max`.

Examples
--------
>>> from sdfric_ros.core.parameters import DiskParameters
>>> disk = DiskParameters(inertia=7.58e-5, viscous_damping=1e-4, coulomb_friction=0.0)
>>> round(loop_kp_max(disk, 1e-3), 4), round(loop_kp_max(disk, 1e-3, input_delay=1e-3), 4)
(0.2, 0.0667)
>>> loop_spectral_radius(disk, 1e-3, kp=0.1) < 1.0 < loop_spectral_radius(disk, 1e-3, kp=0.1, input_delay=1e-3)
True
>>> round(loop_p_max(1e-4, delay_ratio=0.5) * 1e-4, 4)
1.0
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from sdfric_ros.core.errors import ParameterError
from sdfric_ros.core.exponential import phi1, phi2
from sdfric_ros.core.parameters import DiskParameters, check_real, delay_split

__all__ = ["split_delay", "loop_matrix", "loop_spectral_radius", "loop_kp_max", "loop_p_max", "small_theta_kp_max",
           "KP_SCAN_TOP", "MAX_DELAY_RATIO"]

#: The top of the scan in kp [N m/rad] of :func:`loop_kp_max` (inf is returned if stable up to here).
KP_SCAN_TOP = 1e6
#: The top of the scan in the gain number kappa = p theta^2 of :func:`loop_p_max`.
_KAPPA_SCAN_TOP = 1e6
#: Scan points per decade of kappa (the first crossing of radius 1 is bracketed on this grid).
_PER_DECADE = 16
#: The largest d / tau allowed: the state has d / tau + 4 components (a dense eigenvalue problem).
MAX_DELAY_RATIO = 100.0


def split_delay(delay_ratio: float) -> tuple[int, float]:
    """``d / tau = n + phi`` with integer ``n >= 0`` and ``0 <= phi < 1`` (phi within 1e-9 of 0 or 1 snapped): the
    simulators' split (:func:`sdfric_ros.core.parameters.delay_split`), as a ratio.

    Parameters
    ----------
    delay_ratio : float
        0 <= d / tau <= :data:`MAX_DELAY_RATIO` (100: the matrix grows with the delay).

    Returns
    -------
    (int, float)
        n and phi.

    Raises
    ------
    ParameterError
        delay_ratio out of range or not finite.

    Examples
    --------
    >>> split_delay(0.0), split_delay(1.0), split_delay(2.5), split_delay(3e-3 / 1e-3)
    ((0, 0.0), (1, 0.0), (2, 0.5), (3, 0.0))
    """
    delay_ratio = check_real("delay_ratio", delay_ratio, low=0.0, high=MAX_DELAY_RATIO)
    return delay_split(delay_ratio, 1.0)


def _zoh(theta: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Scaled ZOH over h (a fraction of tau): ``[x, w] -> F [x, w] + g u`` with w = tau v, u = c tau^2 / m."""
    z = theta * h
    e1 = h * phi1(z)
    return np.array([[1.0, e1], [0.0, math.exp(-z)]]), np.array([h * h * phi2(z), e1])


def _affine_parts(theta: float, gamma: float, n: int, phi: float) -> tuple[np.ndarray, np.ndarray]:
    """(M0, M1) with the scaled one-step matrix ``M = M0 + kappa M1`` (M1 has rank one)."""
    size = n + 4
    # the command c_j = -kappa x_j - gamma (x_j - x_{j-1}) as rows over the state: k0 + kappa k1
    k0 = np.zeros(size)
    k0[0], k0[2] = -gamma, gamma
    k1 = np.zeros(size)
    k1[0] = -1.0
    f1, g1 = _zoh(theta, phi)  # [t_j, t_j + phi tau): c_{j-n-1} (buffer slot 3)
    f2, g2 = _zoh(theta, 1.0 - phi)  # [t_j + phi tau, t_{j+1}): c_{j-n} (slot 4, or c_j itself if n = 0)
    m0 = np.zeros((size, size))
    m1 = np.zeros((size, size))
    m0[:2, :2] = f2 @ f1
    m0[:2, 3] = f2 @ g1
    if n >= 1:
        m0[:2, 4] = g2
    else:
        m0[:2] += np.outer(g2, k0)
        m1[:2] = np.outer(g2, k1)
    m0[2, 0] = 1.0  # x_{j-1} <- x_j
    for i in range(n):  # the buffer shifts: slot 3 + i <- slot 4 + i
        m0[3 + i, 4 + i] = 1.0
    m0[3 + n] = k0  # the newest command c_j
    m1[3 + n] = k1
    return m0, m1


def _scaled(disk: DiskParameters, sample_period: float, kd: float, input_delay: float
            ) -> tuple[float, float, int, float, float]:
    """Validated (theta, gamma, n, phi, tau^2/m)."""
    tau = check_real("sample_period", sample_period, low=0.0, low_open=True)
    kd = check_real("kd", kd, low=0.0)
    d = check_real("input_delay", input_delay, low=0.0)
    if d / tau > MAX_DELAY_RATIO:
        raise ParameterError(f"input_delay = {d:g} s is {d / tau:.4g} sample periods of {tau:g} s: allowed at most "
                             f"{MAX_DELAY_RATIO:g} for the frictionless theory (the state grows with the delay)")
    n, phi = split_delay(d / tau)
    return disk.beta * tau, kd * tau / disk.inertia, n, phi, tau * tau / disk.inertia


def _radius(m0: np.ndarray, m1: np.ndarray, kappa: float) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(m0 + kappa * m1))))


def loop_matrix(disk: DiskParameters, sample_period: float, kp: float, kd: float = 0.0,
                input_delay: float = 0.0) -> np.ndarray:
    """The augmented one-step matrix ``s_{j+1} = M s_j`` of the frictionless sampled loop (SI state).

    Parameters
    ----------
    disk : DiskParameters
        m and b (the Coulomb friction is ignored).
    sample_period : float
        tau > 0 [s].
    kp : float
        Proportional gain >= 0 [N m/rad].
    kd : float
        Derivative gain >= 0 [N m s/rad] (backward difference of the samples).
    input_delay : float
        d >= 0 [s], may exceed tau.

    Returns
    -------
    ndarray
        ``(n + 4) x (n + 4)`` for ``s_j = [x_j, v_j, x_{j-1}, c_{j-n-1}, ..., c_{j-1}]`` (rad, rad/s, rad, N m),
        ``n = floor(d / tau)``.

    Raises
    ------
    ParameterError
        A value out of range or not finite.

    Examples
    --------
    >>> disk = DiskParameters(inertia=1.0, viscous_damping=1.0, coulomb_friction=0.0)
    >>> loop_matrix(disk, 0.1, kp=2.0, input_delay=0.25).shape
    (6, 6)
    """
    theta, gamma, n, phi, scale = _scaled(disk, sample_period, kd, input_delay)
    kp = check_real("kp", kp, low=0.0)
    m0, m1 = _affine_parts(theta, gamma, n, phi)
    scaled = m0 + kp * scale * m1
    s = np.array([1.0, sample_period, 1.0] + [scale] * (n + 1))  # scaled state = s * SI state
    return scaled * s[None, :] / s[:, None]


def loop_spectral_radius(disk: DiskParameters, sample_period: float, kp: float, kd: float = 0.0,
                         input_delay: float = 0.0) -> float:
    """max |eigenvalue| of :func:`loop_matrix`: below 1 iff the frictionless loop is stable.

    Parameters
    ----------
    disk, sample_period, kp, kd, input_delay
        As in :func:`loop_matrix`.

    Returns
    -------
    float
        The spectral radius (computed in the scaled state; 1 exactly at kp = 0).

    Examples
    --------
    >>> disk = DiskParameters(inertia=1.0, viscous_damping=1.0, coulomb_friction=0.0)
    >>> from sdfric_ros.core.stability import multipliers
    >>> bool(abs(loop_spectral_radius(disk, 0.1, 5.0) - multipliers(0.1, 5.0).rho) < 1e-14)
    True
    """
    theta, gamma, n, phi, scale = _scaled(disk, sample_period, kd, input_delay)
    kp = check_real("kp", kp, low=0.0)
    return _radius(*_affine_parts(theta, gamma, n, phi), kp * scale)


def _kappa_max(theta: float, gamma: float, n: int, phi: float, kappa_top: float) -> float:
    """The first kappa > 0 where the radius reaches 1; 0.0 if unstable at small kappa, inf if stable to the top."""
    if theta + gamma == 0.0:
        return 0.0  # undamped P loop: the slow multiplier leaves 1 outward for every kappa > 0
    m0, m1 = _affine_parts(theta, gamma, n, phi)
    # the slow multiplier is ~ 1 - kappa / (theta + gamma): start where it is 1 - 1e-7 (resolved, and far
    # below any limit, which scales as theta + gamma)
    low = 1e-7 * (theta + gamma) / (1.0 + theta + gamma)
    low = max(low, kappa_top * 1e-250)  # nearly undamped: a limit below this is reported as 0 (unstable)
    if low >= kappa_top:
        return math.inf
    decades = math.log10(kappa_top / low)
    grid = np.geomspace(low, kappa_top, max(2, int(math.ceil(decades * _PER_DECADE)) + 1))
    radius = np.max(np.abs(np.linalg.eigvals(m0[None] + grid[:, None, None] * m1[None])), axis=1)
    if radius[0] >= 1.0:
        return 0.0  # e.g. a derivative gain too large for the delay: unstable already at tiny kp
    above = np.nonzero(radius >= 1.0)[0]
    if above.size == 0:
        return math.inf
    i = int(above[0])
    a, b = float(grid[i - 1]), float(grid[i])
    return brentq(lambda k: _radius(m0, m1, k) - 1.0, a, b, xtol=1e-15 * a, rtol=1e-13, maxiter=200)


def loop_kp_max(disk: DiskParameters, sample_period: float, kd: float = 0.0, input_delay: float = 0.0) -> float:
    """The frictionless stability limit in kp: the smallest kp > 0 where the spectral radius reaches 1.

    Found on a geometric scan of kp (16 points a decade, from where the slow multiplier is ``1 - 1e-7`` up to
    :data:`KP_SCAN_TOP` = 1e6 N m/rad), then Brent's method on ``radius - 1`` to relative 1e-13.

    Parameters
    ----------
    disk, sample_period, kd, input_delay
        As in :func:`loop_matrix`.

    Returns
    -------
    float
        kp_max [N m/rad]: stable for ``0 < kp < kp_max``.  ``math.inf`` if stable up to 1e6 N m/rad;
        ``0.0`` if unstable for small kp > 0 -- the undamped P loop (b = 0 and kd = 0: the radius is
        exactly 1 at kp = 0 and above 1 for every kp > 0), or a derivative gain too large for the delay.
        With b = 0 and kd > 0 the derivative term supplies the damping and the limit is finite.

    Examples
    --------
    >>> disk = DiskParameters(inertia=1.0, viscous_damping=0.0, coulomb_friction=0.0)
    >>> loop_kp_max(disk, 0.01), round(loop_kp_max(disk, 0.01, kd=0.01), 4)
    (0.0, 1.9998)
    """
    theta, gamma, n, phi, scale = _scaled(disk, sample_period, kd, input_delay)
    return _kappa_max(theta, gamma, n, phi, KP_SCAN_TOP * scale) / scale


def loop_p_max(theta: float, delay_ratio: float = 0.0, kd_ratio: float = 0.0) -> float:
    """:func:`loop_kp_max` in the paper's groups: p_max = m kp_max / b^2.

    Parameters
    ----------
    theta : float
        b tau / m > 0.
    delay_ratio : float
        d / tau >= 0.
    kd_ratio : float
        kd / b >= 0.

    Returns
    -------
    float
        p_max (``2 / theta + 1/3`` at small theta without delay or kd; ``p_max theta -> 2 / (1 + 2 d/tau)``);
        ``math.inf`` if stable up to ``kappa = p theta^2 = 1e6``; 0.0 if unstable at small p.

    Raises
    ------
    ParameterError
        A value out of range or not finite.

    Examples
    --------
    >>> from sdfric_ros.core.stability import p_max
    >>> bool(abs(loop_p_max(0.5) / p_max(0.5)[0] - 1) < 1e-12)
    True
    """
    theta = check_real("theta", theta, low=0.0, low_open=True)
    kd_ratio = check_real("kd_ratio", kd_ratio, low=0.0)
    n, phi = split_delay(delay_ratio)
    return _kappa_max(theta, kd_ratio * theta, n, phi, _KAPPA_SCAN_TOP) / (theta * theta)


def small_theta_kp_max(disk: DiskParameters, sample_period: float, kd: float = 0.0,
                       input_delay: float = 0.0) -> float:
    """The small-theta asymptote ``2 (b + kd) / ((1 + 2 d/tau) tau)`` of :func:`loop_kp_max`.

    Exact as ``(b + kd) tau / m -> 0`` with kd / b and d / tau fixed, for the P loop with any delay, the PD
    loop without delay and (found numerically) the PD loop with a delay as well: the relative error is
    ``O((b + kd) tau / m)``, e.g. ``loop_kp_max / asymptote`` = 0.9992 at theta = 1e-3, kd = b, d = tau and
    0.9999 at theta = 1e-4.  Where ``kd tau / m`` is not small the true limit falls below it (b = 0,
    ``kd tau / m = 0.1``: 0.90 at d = 0, 0.89 at d = tau; 0.3: 0.74 and 0.66), the more so with delay.

    Parameters
    ----------
    disk, sample_period, kd, input_delay
        As in :func:`loop_matrix`.

    Returns
    -------
    float
        [N m/rad]; 0 for b = kd = 0.

    Examples
    --------
    >>> disk = DiskParameters(inertia=7.58e-5, viscous_damping=1e-4, coulomb_friction=0.0)
    >>> round(small_theta_kp_max(disk, 1e-3, input_delay=5e-4), 6)
    0.1
    """
    tau = check_real("sample_period", sample_period, low=0.0, low_open=True)
    kd = check_real("kd", kd, low=0.0)
    d = check_real("input_delay", input_delay, low=0.0)
    return 2.0 * (disk.viscous_damping + kd) / ((1.0 + 2.0 * d / tau) * tau)
