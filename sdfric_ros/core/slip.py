"""One sampling interval of the disk, exactly: slip in closed form, the zero-velocity time, stick or restart.

The scalar kernel of :mod:`sdfric_ros.core.simulator` (re-exported there): :func:`propagate` advances the disk
by one stretch of constant torque; :func:`advance_interval` by one sampling interval whose torque switches
inside (the input delay).  See the simulator's docstring for the physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from functools import lru_cache

from sdfric_ros.core.exponential import phi1, phi2
from sdfric_ros.core.parameters import DiskParameters

__all__ = ["EventKind", "REVERSAL", "STICK", "SLIP", "Event", "propagate", "advance_interval"]


class EventKind(StrEnum):
    """Zero-velocity events: the velocity reverses, the disk sticks, the disk starts to slip from rest."""

    REVERSAL = "reversal"
    STICK = "stick"
    SLIP = "slip"


REVERSAL, STICK, SLIP = EventKind.REVERSAL, EventKind.STICK, EventKind.SLIP


@dataclass(frozen=True)
class Event:
    """A zero-velocity event at time ``t`` [s] and angle ``x`` [rad]."""

    t: float
    kind: EventKind
    x: float


@lru_cache(maxsize=256)
def _coefficients(z: float) -> tuple[float, float, float]:
    """(phi1(z), phi2(z), e^{-z}); cached because a run uses the same full-interval z over and over."""
    return phi1(z), phi2(z), math.exp(-z)


def _slip(x: float, v: float, force: float, dt: float, m: float, b: float) -> tuple[float, float]:
    """State after ``dt`` of slip under the constant net force ``force = u - fC s`` (closed form).

    ``x + v dt phi1(z) + (force/m) dt^2 phi2(z)`` and ``v e^{-z} + (force/m) dt phi1(z)`` with
    ``z = b dt / m``: the same expression for b > 0 and its exact limit b = 0, free of cancellation.
    """
    e1, e2, decay = _coefficients(b * dt / m)
    a = force / m
    return x + (v * e1 + a * dt * e2) * dt, v * decay + a * dt * e1


def _time_to_zero_velocity(v: float, force: float, m: float, b: float) -> float:
    """Time until the velocity ``v != 0`` reaches zero under ``force``; inf if it never does."""
    if force * v >= 0.0:
        return math.inf
    if b > 0.0:
        # e^{-beta t} = -w / (v - w)  <=>  t = log1p(-v / w) / beta, with w = force/b of opposite sign
        return math.log1p(-v * b / force) * m / b
    return -v * m / force


def propagate(x: float, v: float, u: float, dt: float, m: float, b: float, fc: float, fs: float | None = None
              ) -> tuple[float, float, EventKind | None, float, EventKind | None, float]:
    """Advance the disk exactly by ``dt`` with the torque ``u`` held.

    Parameters
    ----------
    x, v : float
        Angle [rad] and angular velocity [rad/s] at the start; ``v == 0`` exactly means at rest.
    u : float
        The held torque [N m].
    dt : float
        The interval [s].
    m, b, fc : float
        Inertia [kg m^2], viscous damping [N m s] (>= 0), Coulomb friction [N m].
    fs : float, optional
        Static friction [N m] >= fc (None: fc): at zero velocity the disk sticks while ``|u| <= fs``.

    Returns
    -------
    (x, v, start_kind, event_offset, event_kind, event_x)
        The new state; ``SLIP`` as ``start_kind`` if the disk broke away from rest at the start;
        the zero-velocity event inside the interval (``REVERSAL`` or ``STICK``) at ``event_offset``
        seconds after the start and angle ``event_x``, or None (offset inf, angle NaN).  The velocity
        is set to exactly 0 at every zero-velocity event.

    Examples
    --------
    >>> x, v, start, t_ev, kind, x_ev = propagate(0.4, 0.0, -0.2, 2e-3, 7.58e-5, 1e-4, 1.05e-2)
    >>> start, kind, round(x, 6), v < 0
    (<EventKind.SLIP: 'slip'>, None, 0.395004, True)
    >>> propagate(0.4, 0.0, -0.2, 2e-3, 7.58e-5, 1e-4, 1.05e-2, fs=0.25)[:3]  # stiction holds it
    (0.4, 0.0, None)
    """
    if fs is None:
        fs = fc
    start_kind = None
    if v == 0.0:
        if abs(u) <= fs:
            return x, 0.0, None, math.inf, None, math.nan
        start_kind = SLIP
        s = 1.0 if u > 0.0 else -1.0
    else:
        s = 1.0 if v > 0.0 else -1.0
    force = u - fc * s
    t_zero = _time_to_zero_velocity(v, force, m, b) if v != 0.0 else math.inf
    if t_zero >= dt:
        x, v = _slip(x, v, force, dt, m, b)
        return x, v, start_kind, math.inf, None, math.nan
    x_zero, _ = _slip(x, v, force, t_zero, m, b)
    if abs(u) <= fs:
        return x_zero, 0.0, start_kind, t_zero, STICK, x_zero
    s = 1.0 if u > 0.0 else -1.0  # necessarily opposite to the old direction
    x, v = _slip(x_zero, 0.0, u - fc * s, dt - t_zero, m, b)
    return x, v, start_kind, t_zero, REVERSAL, x_zero


def advance_interval(x: float, v: float, u_before: float, u_after: float, offset: float, dt: float,
                     disk: DiskParameters) -> tuple[float, float, list[tuple[float, EventKind, float]]]:
    """One sampling interval of length ``dt``: ``u_before`` over ``[0, offset)``, ``u_after`` over ``[offset, dt)``.

    The delayed loop's interval (the command switches ``offset`` after the sample); ``offset == 0``
    is one :func:`propagate` with ``u_after`` -- the paper's loop, operation for operation.

    Parameters
    ----------
    x, v : float
        Angle [rad] and angular velocity [rad/s] at the sample (``v == 0`` exactly: at rest).
    u_before, u_after : float
        The torques [N m] acting before and after the switch.
    offset, dt : float
        The switching instant after the sample, ``0 <= offset < dt``, and the interval [s].
    disk : DiskParameters
        m, b, fC and fS.

    Returns
    -------
    (x, v, events)
        The state after ``dt`` and the events ``(time after the start, kind, angle)`` inside it.
    """
    m, b, fc, fs = disk.inertia, disk.viscous_damping, disk.coulomb_friction, disk.static_friction
    events: list[tuple[float, EventKind, float]] = []
    t0 = 0.0
    if offset > 0.0:
        x0 = x
        x, v, start, t_ev, kind, x_ev = propagate(x, v, u_before, offset, m, b, fc, fs)
        if start is not None:
            events.append((0.0, start, x0))
        if kind is not None:
            events.append((t_ev, kind, x_ev))
        t0, dt = offset, dt - offset
    x0 = x
    x, v, start, t_ev, kind, x_ev = propagate(x, v, u_after, dt, m, b, fc, fs)
    if start is not None:
        events.append((t0, start, x0))
    if kind is not None:
        events.append((t0 + t_ev, kind, x_ev))
    return x, v, events
