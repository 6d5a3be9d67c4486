"""Stability of the sampled disk: Eq. 3 and 14-17, the frictionless boundary, Eq. 23-24, the DF model.

Everything is computed from the dimensionless sampling time ``theta = beta tau``
and the *gain number* ``kappa = kp tau^2 / m = p theta^2``, which stays finite
at b = 0 (the undamped disk).  The characteristic polynomial of Eq. 14 is
``z^2 - trace z + det`` with the cancellation-free forms::

    trace = 1 + e^{-theta} - kappa H(theta),   H = (theta - 1 + e^{-theta}) / theta^2
    det   = e^{-theta} + kappa G(theta),       G = (1 - (1 + theta) e^{-theta}) / theta^2
    delta / 4 = a^2 - kappa E(theta),          a = (kappa H + theta E) / 2,  E = (1 - e^{-theta}) / theta

(``delta`` is the discriminant of Eq. 16; ``H, G, E`` are summed as series for
small ``theta``, so ``rho - 1 ~ 1e-6`` is resolved at ``theta = 1e-6``.)

Examples
--------
>>> ch = characteristic(theta=0.002639, kappa=3790 * 0.002639**2)
>>> ch.region, ch.rho > 1
('complex', True)
>>> p, kind = p_max(1e-3)
>>> kind, round(p - 2 / 1e-3, 3)
('neimark_sacker', 0.333)
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from sdfric_ros.core.exponential import chi, phi1, phi2, psi
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, check_real

# the paper's H, G, E and H - G in cancellation-free form (sdfric_ros.core.exponential)
_h_coef, _g_coef, _e_coef, _h_minus_g = phi2, psi, phi1, chi


def transition_matrix(theta: float, p: float, sigma: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Matrix A and vector a of Eq. 3: ``x_{j+1} = A x_j - a sgn(x')`` on an interval without velocity reversal.

    Parameters
    ----------
    theta : float
        Dimensionless sampling time b tau / m.
    p : float
        Dimensionless gain m kp / b^2.
    sigma : float
        Dimensionless friction m fC / b^2.

    Returns
    -------
    (ndarray, ndarray)
        A (2 x 2) and a (2,) for the dimensionless state ``[x, x']``, with epsilon = e^{-theta} - 1
        evaluated without cancellation.

    Examples
    --------
    >>> A, a = transition_matrix(0.002639, 3790.0)
    >>> z = np.linalg.eigvals(A)
    >>> bool(np.isclose(abs(z[0]), multipliers(0.002639, 3790.0).rho, rtol=1e-9))
    True
    """
    eps = math.expm1(-theta)
    h = theta * theta * _h_coef(theta)  # eps + theta without cancellation
    matrix = np.array([[1.0 - p * h, -eps], [p * eps, eps + 1.0]])
    vector = np.array([sigma * h, -sigma * eps])
    return matrix, vector


@dataclass(frozen=True)
class Characteristic:
    """Characteristic multipliers z1, z2 of Eq. 14-15 and their polar form (Eq. 17)."""

    z1: complex
    z2: complex
    region: str  # complex | real_positive | real_negative
    rho: float  # max |z|
    log_rho: float  # ln rho, accurate where rho ~ 1
    vartheta: float  # arg of the dominant multiplier (Eq. 17: vartheta = arg z1)
    discriminant: float  # delta of Eq. 16, in the kappa scaling: delta

    @property
    def stable(self) -> bool:
        return self.rho < 1.0


def _trace_det(theta: float, kappa: float) -> tuple[float, float, float]:
    """(trace/2, det - 1, delta/4) without cancellation."""
    big_e = _e_coef(theta)
    a = 0.5 * (kappa * _h_coef(theta) + theta * big_e)
    det_minus_one = math.expm1(-theta) + kappa * _g_coef(theta)
    quarter_delta = a * a - kappa * big_e
    return 1.0 - a, det_minus_one, quarter_delta


def characteristic(theta: float, kappa: float) -> Characteristic:
    """The characteristic multipliers of Eq. 14-17 in the gain number ``kappa``.

    Parameters
    ----------
    theta : float
        ``b tau / m >= 0`` (0: the undamped disk).
    kappa : float
        ``kp tau^2 / m = p theta^2``, finite also at b = 0.

    Returns
    -------
    Characteristic
        z1, z2, the region, rho = max |z|, ln rho (accurate where rho ~ 1), vartheta = arg z1 (Eq. 17)
        and the discriminant.
    """
    half_trace, det_minus_one, quarter_delta = _trace_det(theta, kappa)
    if quarter_delta < 0.0:
        imag = math.sqrt(-quarter_delta)
        z1 = complex(half_trace, imag)
        log_rho = 0.5 * math.log1p(det_minus_one) if det_minus_one > -1.0 else -math.inf
        return Characteristic(z1, z1.conjugate(), "complex", math.exp(log_rho), log_rho,
                              math.atan2(imag, half_trace), 4.0 * quarter_delta)
    root = math.sqrt(quarter_delta)
    # the larger-magnitude root first, the other from the product (no cancellation)
    big = half_trace + math.copysign(root, half_trace) if half_trace != 0.0 else root
    small = (1.0 + det_minus_one) / big if big != 0.0 else 0.0
    region = "real_positive" if big > 0.0 and small > 0.0 else "real_negative"
    dominant = big if abs(big) >= abs(small) else small
    rho = abs(dominant)
    log_rho = math.log(rho) if rho > 0.0 else -math.inf
    return Characteristic(complex(big), complex(small), region, rho, log_rho,
                          cmath.phase(complex(dominant)), 4.0 * quarter_delta)


def multipliers(theta: float, p: float) -> Characteristic:
    """Eq. 14-17 in the paper's groups.

    Parameters
    ----------
    theta, p : float
        b tau / m and m kp / b^2 (b > 0).

    Returns
    -------
    Characteristic
    """
    return characteristic(theta, p * theta * theta)


def kappa_complex_range(theta: float) -> tuple[float, float]:
    """The gain numbers between which the multipliers are complex (the discriminant of Eq. 16 is negative).

    Parameters
    ----------
    theta : float
        b tau / m.

    Returns
    -------
    (float, float)
        ``(kappa_low, kappa_high)``.
    """
    h, e = _h_coef(theta), _e_coef(theta)
    root = math.sqrt(max(0.0, 1.0 - h * theta))
    high = 2.0 * e * ((1.0 - 0.5 * h * theta) + root) / (h * h)
    low = (theta * e / h) ** 2 / high
    return low, high


def kappa_max(theta: float) -> tuple[float, str]:
    """The frictionless stability limit in the gain number kappa.

    Parameters
    ----------
    theta : float
        b tau / m.

    Returns
    -------
    (float, str)
        The limit and its kind: ``neimark_sacker`` (|z| = 1, complex multipliers) or ``flip`` (z = -1).
    """
    kappa_ns = -math.expm1(-theta) / _g_coef(theta)
    _, high = kappa_complex_range(theta)
    if kappa_ns < high:
        return kappa_ns, "neimark_sacker"
    return 2.0 * (1.0 + math.exp(-theta)) / _h_minus_g(theta), "flip"


def p_max(theta: float) -> tuple[float, str]:
    """The frictionless limit p_max(theta) of Fig. 1: stable for 0 < p < p_max.

    Parameters
    ----------
    theta : float
        b tau / m > 0.

    Returns
    -------
    (float, str)
        p_max (~ 2/theta + 1/3 at small theta) and its kind (see :func:`kappa_max`).

    Raises
    ------
    ParameterError
        theta not positive and finite.
    """
    theta = check_real("theta", theta, low=0.0, low_open=True)
    kappa, kind = kappa_max(theta)
    return kappa / theta**2, kind


def half_cycle_ratio(ch: Characteristic) -> float:
    """r = rho^{pi / vartheta}: the amplitude ratio per half cycle of the linear part.

    Parameters
    ----------
    ch : Characteristic

    Returns
    -------
    float
        inf (growing) or 0 (decaying) where the dominant multiplier is real.
    """
    if ch.vartheta <= 0.0:
        return math.inf if ch.log_rho > 0 else 0.0
    return math.exp(math.pi * ch.log_rho / ch.vartheta)


def critical_amplitude_ratio(ch: Characteristic) -> float | None:
    """x0_cr / Delta = coth(pi ln rho / (2 vartheta)) of Eq. 23.

    Parameters
    ----------
    ch : Characteristic

    Returns
    -------
    float or None
        None where rho <= 1 (no unstable limit cycle: the point is stable for any x0).
    """
    if not ch.log_rho > 0.0:
        return None
    if ch.vartheta <= 0.0:
        return 1.0
    return 1.0 / math.tanh(math.pi * ch.log_rho / (2.0 * ch.vartheta))


def kappa_critical(theta: float, friction_number: float) -> float | None:
    """The root in kappa of the implicit Eq. 24, ``kappa tanh(pi ln rho / 2 vartheta) = friction_number``.

    Parameters
    ----------
    theta : float
        b tau / m.
    friction_number : float
        ``fC tau^2 / (m x0) = (sigma / x0) theta^2``.

    Returns
    -------
    float or None
        The root, searched in the complex region above the Neimark-Sacker limit (where rho > 1); None
        where there is none (no Neimark-Sacker limit at this theta, or friction too weak).
    """
    kappa_ns, kind = kappa_max(theta)
    if kind != "neimark_sacker" or not friction_number > 0.0:
        return None
    _, high = kappa_complex_range(theta)

    def residual(kappa: float) -> float:
        ratio = critical_amplitude_ratio(characteristic(theta, kappa))
        return (kappa / ratio if ratio else 0.0) - friction_number

    def root(low: float, high_: float) -> float:
        return brentq(residual, low, high_, xtol=1e-14 * high_, rtol=1e-15, maxiter=200)

    # the residual is -friction_number at the Neimark-Sacker limit itself (rho = 1): the bracket's left end
    # (theta = 0, b = 0, the undamped disk: kappa_ns = 0 and rho > 1 for every kappa > 0)
    start = kappa_ns * (1 + 1e-12) if kappa_ns > 0.0 else high * 1e-12
    grid = np.geomspace(start, high * (1 - 1e-12), 97)
    values = np.empty(grid.size)
    previous, f_prev = kappa_ns, -friction_number
    for i, kappa in enumerate(grid.tolist()):
        values[i] = f = residual(kappa)
        if f_prev < 0.0 <= f:
            return root(previous, kappa)
        previous, f_prev = kappa, f
    # no sign change on the grid: a narrow positive bump between two grid points (just before the root
    # disappears, about theta = 1.85 at sigma/x0 = 1) -- the residual's maximum, found by bounded Brent
    i = int(np.argmax(values))
    low, top = float(grid[max(i - 1, 0)]), float(grid[min(i + 1, grid.size - 1)])
    peak = minimize_scalar(lambda k: -residual(k), bounds=(low, top), method="bounded",
                           options={"xatol": 1e-15 * top, "maxiter": 500})
    if -peak.fun >= 0.0 and residual(low) < 0.0:
        return root(low, float(peak.x))
    return None


def p_critical(theta: float, sigma_over_x0: float) -> float | None:
    """The Eq. 24 boundary p_cr(theta; sigma/x0) of Fig. 3.

    Parameters
    ----------
    theta : float
        b tau / m > 0.
    sigma_over_x0 : float
        sigma / x0 > 0 (x0 dimensionless: the initial amplitude in units of the scaled position).

    Returns
    -------
    float or None
        None where Eq. 24 has no root.

    Raises
    ------
    ParameterError
        theta or sigma_over_x0 not positive and finite.
    """
    theta = check_real("theta", theta, low=0.0, low_open=True)
    sigma_over_x0 = check_real("sigma_over_x0", sigma_over_x0, low=0.0, low_open=True)
    kappa = kappa_critical(theta, sigma_over_x0 * theta * theta)
    return None if kappa is None else kappa / theta**2


# --- the same in SI units for one disk -------------------------------------------------------

def groups(disk: DiskParameters, sample_period: float, kp: float) -> tuple[float, float]:
    """(theta, kappa) = (b tau / m, kp tau^2 / m) for a disk, a sampling period [s] and a gain [N m/rad].

    Parameters
    ----------
    disk : DiskParameters
    sample_period, kp : float
        tau [s] and kp [N m/rad].

    Returns
    -------
    (float, float)
    """
    return disk.beta * sample_period, kp * sample_period**2 / disk.inertia


def characteristic_si(disk: DiskParameters, control: ControlParameters) -> Characteristic:
    """:func:`characteristic` for a disk and a controller in SI units.

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
        b, m; tau and kp (fC and the extensions are ignored).

    Returns
    -------
    Characteristic
    """
    return characteristic(*groups(disk, control.sample_period, control.kp))


def kp_max(disk: DiskParameters, sample_period: float) -> tuple[float, str]:
    """The frictionless stability limit in kp at this sampling period (viscous damping only).

    Parameters
    ----------
    disk : DiskParameters
    sample_period : float
        tau [s].

    Returns
    -------
    (float, str)
        kp_max [N m/rad] and its kind (see :func:`kappa_max`).
    """
    kappa, kind = kappa_max(disk.beta * sample_period)
    return kappa * disk.inertia / sample_period**2, kind


def kp_critical(disk: DiskParameters, sample_period: float, x0: float) -> float | None:
    """The gain on the Eq. 24 boundary at this period for the initial amplitude x0.

    Parameters
    ----------
    disk : DiskParameters
    sample_period : float
        tau [s].
    x0 : float
        Initial angle about the setpoint [rad], v0 = 0 (its sign does not matter: the loop is symmetric).

    Returns
    -------
    float or None
        kp_cr [N m/rad], None where Eq. 24 has no root (and for x0 = 0: no motion to be unstable).
    """
    if x0 == 0.0:
        return None
    friction_number = disk.coulomb_friction * sample_period**2 / (disk.inertia * abs(x0))
    kappa = kappa_critical(disk.beta * sample_period, friction_number)
    return None if kappa is None else kappa * disk.inertia / sample_period**2


def x0_critical(disk: DiskParameters, control: ControlParameters) -> float | None:
    """Eq. 23: the initial angle (v0 = 0) of the unstable limit cycle, x0_cr = Delta coth(pi ln rho / 2 vartheta).

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters

    Returns
    -------
    float or None
        x0_cr [rad]; None where rho <= 1 or kp = 0.
    """
    ratio = critical_amplitude_ratio(characteristic_si(disk, control))
    if ratio is None or control.kp <= 0.0:
        return None
    return disk.coulomb_friction / control.kp * ratio


def coulomb_stable(disk: DiskParameters, control: ControlParameters, x0: float) -> bool:
    """The Eq. 24 verdict: stable where rho <= 1, else iff ``|x0| < x0_cr``.

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
    x0 : float
        Initial amplitude about the setpoint [rad].

    Returns
    -------
    bool
    """
    ch = characteristic_si(disk, control)
    if ch.rho <= 1.0:
        return True
    cr = x0_critical(disk, control)
    return cr is not None and abs(x0) < cr


def frictionless_stable(disk: DiskParameters, control: ControlParameters) -> bool:
    """|z| < 1 with viscous damping only (kp > 0 required: kp = 0 leaves z = 1).

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
        As in :func:`characteristic_si`.

    Returns
    -------
    bool
    """
    return control.kp > 0.0 and characteristic_si(disk.with_damping(disk.viscous_damping, 0.0), control).rho < 1.0


# --- describing function (Sec. 3.2): in sdfric_ros.core.describing_function, reachable from here -------

_DESCRIBING_FUNCTION = ("describing_function_damping", "effective_disk", "self_consistent_velocity_amplitude",
                        "df_stable", "kp_df_max")


def __getattr__(name: str):
    """``stability.effective_disk`` and the other describing-function names (imported when first used)."""
    if name in _DESCRIBING_FUNCTION:
        from sdfric_ros.core import describing_function
        return getattr(describing_function, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
