"""Cancellation-free exponential functions of the closed-form solution and of Eq. 14-16.

With ``z = beta t`` (or ``theta``)::

    phi1(z) = (1 - e^{-z}) / z                    -> 1
    phi2(z) = (z - 1 + e^{-z}) / z^2              -> 1/2
    psi(z)  = (1 - (1 + z) e^{-z}) / z^2 = phi1 - phi2         -> 1/2
    chi(z)  = (z - 2 + (2 + z) e^{-z}) / z^2 = 2 phi2 - phi1   -> z/6

Written plainly they lose every digit as z -> 0 (the paper's Eq. 16 does);
here the small-z branch sums the Taylor series to full double precision, so
a slip phase is exact for any b >= 0 (b = 0 is the z = 0 limit) and the
stability boundary is resolved at theta = 1e-6.

>>> phi2(1e-8), round(chi(1e-8) / 1e-8 * 6, 6)
(0.4999999983333333, 1.0)
"""

from __future__ import annotations

import math

import numpy as np

_SERIES_BELOW = 1.0


def phi1(z: float) -> float:
    """(1 - e^{-z}) / z, exact to rounding (expm1) and 1 at z = 0.

    Parameters
    ----------
    z : float
        b t / m or theta (dimensionless, >= 0 in use).

    Returns
    -------
    float
    """
    return 1.0 if z == 0.0 else -math.expm1(-z) / z


def _series(z: float, first_term: float, ratio) -> float:
    """Sum of terms t_0 = first_term, t_{k+1} = t_k * ratio(k) * z until they no longer matter."""
    total, term, k = first_term, first_term, 0
    while True:
        term *= ratio(k) * z
        k += 1
        if abs(term) <= 1e-17 * abs(total) or k > 60:
            return total + term
        total += term


def phi2(z: float) -> float:
    """(z - 1 + e^{-z}) / z^2 = sum_n (-z)^n / (n + 2)!.

    Parameters
    ----------
    z : float
        b t / m or theta (dimensionless, >= 0 in use).

    Returns
    -------
    float
        1/2 at z = 0 (the series below z = 1).
    """
    if abs(z) < _SERIES_BELOW:
        return _series(z, 0.5, lambda k: -1.0 / (k + 3))
    return (z + math.expm1(-z)) / (z * z)


def psi(z: float) -> float:
    """(1 - (1 + z) e^{-z}) / z^2 = sum_n (-1)^n (n + 1) z^n / (n + 2)!.

    Parameters
    ----------
    z : float
        b t / m or theta (dimensionless, >= 0 in use).

    Returns
    -------
    float
        1/2 at z = 0 (the series below z = 1).
    """
    if abs(z) < _SERIES_BELOW:
        return _series(z, 0.5, lambda k: -(k + 2) / ((k + 1) * (k + 3)))
    return (1.0 - (1.0 + z) * math.exp(-z)) / (z * z)


def chi(z: float) -> float:
    """(z - 2 + (2 + z) e^{-z}) / z^2 = sum_{n>=1} (-1)^{n+1} n z^n / (n + 2)!  (~ z/6).

    Parameters
    ----------
    z : float
        b t / m or theta (dimensionless, >= 0 in use).

    Returns
    -------
    float
        0 at z = 0 (the series below z = 1).
    """
    if abs(z) < _SERIES_BELOW:
        if z == 0.0:
            return 0.0
        return _series(z, z / 6.0, lambda k: -(k + 2) / ((k + 1) * (k + 4)))
    return (z - 2.0 + (2.0 + z) * math.exp(-z)) / (z * z)


def phi1_array(z: np.ndarray) -> np.ndarray:
    """:func:`phi1` elementwise (the batch simulator's form).

    Parameters
    ----------
    z : array_like
        b t / m per cell (dimensionless, >= 0 in use).

    Returns
    -------
    ndarray of float
        The shape of ``z``.
    """
    z = np.asarray(z, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = -np.expm1(-z) / z
    return np.where(z == 0.0, 1.0, out)


def phi2_array(z: np.ndarray) -> np.ndarray:
    """:func:`phi2` elementwise: Taylor terms (Horner) below 1, as many as the largest z needs; direct above.

    Parameters
    ----------
    z : array_like
        b t / m per cell (dimensionless, >= 0 in use).

    Returns
    -------
    ndarray of float
        The shape of ``z``.
    """
    z = np.asarray(z, dtype=float)
    near = np.abs(z) < _SERIES_BELOW
    small = np.abs(z[near])
    z_top = float(np.max(small)) if small.size else 0.0
    terms = 1
    while terms < 24 and z_top**terms / math.factorial(terms + 2) > 1e-18:
        terms += 1
    series = np.zeros_like(z)
    for n in range(terms, -1, -1):  # sum_n (-z)^n / (n + 2)!
        series = series * -z + 1.0 / math.factorial(n + 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = (z + np.expm1(-z)) / (z * z)
    return np.where(near, series, direct)
