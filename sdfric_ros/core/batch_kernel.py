"""One sampling interval of many cells at once: the vectorised :func:`sdfric_ros.core.slip.propagate`.

The kernel of :mod:`sdfric_ros.core.batch` (re-exported there), written with masks instead of branches
and the same arithmetic, operation for operation, as the scalar one.
"""

from __future__ import annotations

import numpy as np

from sdfric_ros.core.exponential import phi1_array, phi2_array

__all__ = ["coefficients", "slip", "time_to_zero_velocity", "propagate_batch"]


def _sign(a: np.ndarray) -> np.ndarray:
    """+1 where a > 0, else -1 (the scalar simulator's ``1.0 if a > 0.0 else -1.0``)."""
    return np.where(a > 0.0, 1.0, -1.0)


def coefficients(dt: np.ndarray, m: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(phi1(z), phi2(z), e^{-z})`` with ``z = b dt / m``: what :func:`slip` needs for an interval ``dt``
    (constant per cell for a whole sampling interval, so the simulator computes them once).

    Parameters
    ----------
    dt, m, b : ndarray
        Interval [s], inertia [kg m^2] and viscous damping [N m s] per cell (broadcast together).

    Returns
    -------
    (ndarray, ndarray, ndarray)
        phi1(z), phi2(z) and e^{-z}, of the broadcast shape.
    """
    z = b * dt / m
    return phi1_array(z), phi2_array(z), np.exp(-z)


def slip(x: np.ndarray, v: np.ndarray, force: np.ndarray, dt: np.ndarray, m: np.ndarray, b: np.ndarray,
         coef: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """State after ``dt`` of slip under the constant net force ``force = u - fC s`` (closed form, elementwise).

    Exponential relaxation where b > 0, parabolic motion where b = 0 (one expression for both).

    Parameters
    ----------
    x, v, force, dt, m, b : ndarray
        Angle [rad], velocity [rad/s], net force [N m], interval [s], inertia, damping per cell.
    coef : tuple of ndarray, optional
        :func:`coefficients` of ``dt`` computed before (the same numbers, not recomputed).

    Returns
    -------
    (ndarray, ndarray)
        x and v after ``dt``.

    Examples
    --------
    >>> x, v = slip(np.array([0.0]), np.array([1.0]), np.array([-1.0]), np.array([0.5]),
    ...             np.array([1.0]), np.array([0.0]))
    >>> float(x[0]), float(v[0])
    (0.375, 0.5)
    """
    # the scalar simulator's cancellation-free form (sdfric_ros.core.exponential)
    e1, e2, decay = coefficients(dt, m, b) if coef is None else coef
    a = force / m
    return x + (v * e1 + a * dt * e2) * dt, v * decay + a * dt * e1


def time_to_zero_velocity(v: np.ndarray, force: np.ndarray, m: np.ndarray, b: np.ndarray,
                          viscous: np.ndarray | bool) -> np.ndarray:
    """Time until ``v != 0`` reaches zero under ``force``, elementwise.

    Parameters
    ----------
    v, force, m, b : ndarray
    viscous : ndarray of bool, or bool
        b > 0 per cell (one bool when all cells agree).

    Returns
    -------
    ndarray
        inf where the velocity never reaches zero (force along the motion, or ``v == 0``).
    """
    opposing = (force * v < 0.0) & (v != 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        if viscous is True:
            t = np.log1p(-v * b / force) * m / b
        elif viscous is False:
            t = -v * m / force
        else:
            t = np.where(viscous, np.log1p(-v * b / force) * m / b, -v * m / force)
    return np.where(opposing, t, np.inf)


def propagate_batch(x: np.ndarray, v: np.ndarray, u: np.ndarray, dt: np.ndarray, m: np.ndarray,
                    b: np.ndarray, fc: np.ndarray, viscous: np.ndarray | bool | None = None,
                    fs: np.ndarray | None = None, coef: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Advance every cell exactly by its ``dt`` with its torque ``u`` held (the vectorised :func:`propagate`).

    Parameters
    ----------
    x, v, u, dt, m, b, fc : ndarray
        State, held torque, interval and disk per cell.
    viscous : ndarray of bool, bool or None
        b > 0 per cell (computed when None).
    fs : ndarray, optional
        Static friction per cell (None: fc): at zero velocity a cell sticks while ``|u| <= fs``.
    coef : tuple of ndarray, optional
        :func:`coefficients` of ``dt`` per cell, computed before.

    Returns
    -------
    (x, v, event, t_event, x_event)
        The new states; ``event`` is 0 (none), 1 (velocity reversal) or 2 (stick) for the
        zero-velocity event inside the interval, at ``t_event`` after its start and angle ``x_event``
        (NaN where there is none).  A cell at rest with ``|u| <= fC`` stays where it is.

    Examples
    --------
    >>> from sdfric_ros.core.simulator import propagate
    >>> args = (0.4, 0.0, -0.2, 2e-3, 7.58e-5, 1e-4, 1.05e-2)
    >>> xb = propagate_batch(*[np.array([a]) for a in args])[0][0]
    >>> float(xb) == propagate(*args)[0]
    True
    """
    if viscous is None:
        pos = b > 0.0
        viscous = True if pos.all() else (False if not pos.any() else pos)
    if fs is None:
        fs = fc
    at_rest = v == 0.0
    stuck = at_rest & (np.abs(u) <= fs)
    s = np.where(at_rest, _sign(u), _sign(v))
    force = u - fc * s
    x_new, v_new = slip(x, v, force, dt, m, b, coef)
    # the velocity is monotonic within a slip phase: only a cell whose free end velocity is not clearly on the
    # side it started can reach zero inside; the exact zero time (the scalar simulator's test) only for those
    candidates = np.flatnonzero(~at_rest & ~(v_new * s > 1e-9 * np.abs(v)))
    t_zero = time_to_zero_velocity(v[candidates], force[candidates], m[candidates], b[candidates],
                                   viscous if isinstance(viscous, bool) else viscous[candidates])
    crosses = t_zero < np.broadcast_to(dt, x.shape)[candidates]
    x_new = np.where(stuck, x, x_new)
    v_new = np.where(stuck, 0.0, v_new)
    event = np.zeros(x.shape, dtype=np.int8)
    t_event = np.full(x.shape, np.nan)
    x_event = np.full(x.shape, np.nan)
    idx = candidates[crosses]
    if idx.size:
        mi, bi, fci, ui, tz = m[idx], b[idx], fc[idx], u[idx], t_zero[crosses]
        xz, _ = slip(x[idx], v[idx], force[idx], tz, mi, bi)
        sticks = np.abs(ui) <= fs[idx]
        s2 = _sign(ui)
        x2, v2 = slip(xz, np.zeros_like(xz), ui - fci * s2, dt[idx] - tz, mi, bi)
        x_new[idx] = np.where(sticks, xz, x2)
        v_new[idx] = np.where(sticks, 0.0, v2)
        event[idx] = np.where(sticks, 2, 1)
        t_event[idx] = tz
        x_event[idx] = xz
    return x_new, v_new, event, t_event, x_event
