"""The exact stick-slip simulator vectorised with numpy over many parameter sets at once.

Same closed-form logic as :func:`sdfric_ros.simulator.propagate` -- slip in
closed form, closed-form velocity-reversal time, stick while ``|u| <= fC``,
restart in ``sgn(u)`` -- written with masks instead of branches, so that a
whole (tau, kp) grid advances by one sampling interval per numpy call.  Cells
have their own sampling period; sample ``j`` of every active cell is computed in
the same sweep, and a cell leaves the active set when it is at rest for ever
(stuck with ``|u| <= fC`` at a sampling instant), when its duration is used up,
or -- with ``stop_growing`` -- once it is known to grow.  ``b = 0`` (parabolic
slip) is supported, also mixed with ``b > 0`` cells.

The arithmetic is the scalar simulator's, operation for operation, so the two
agree to rounding (the tests check 1e-12 on random cells).

Outcome of a cell (:data:`REST`, :data:`GROWING`, :data:`UNDECIDED`):

* ``REST``: stuck with ``|u| <= fC`` at a sampling instant -- nothing changes any more;
* ``GROWING``: a half-cycle amplitude (the distance from the setpoint at a
  velocity-zero instant) exceeds ``growth_factor`` times the first one (``|x0 -
  x_d|`` when ``v0 = 0``), the criterion of :func:`sdfric_ros.simulator.classify_outcome`;
* ``UNDECIDED``: still moving at the end of the duration, not growing.

Examples
--------
>>> import numpy as np
>>> res = simulate_batch(7.58e-5, 1e-4, 1.05e-2, sample_period=[2e-3, 1.25e-3], kp=[0.5, 0.75],
...                      x0=0.4, duration=5.0)
>>> [OUTCOME_NAMES[k] for k in res.outcome], np.round(res.t_rest[:1], 3)
(['rest', 'growing'], array([1.319]))
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike

from sdfric_ros.exponential import phi1_array, phi2_array
from sdfric_ros.parameters import check_real

#: Outcome codes of :attr:`BatchResult.outcome`.
REST, GROWING, UNDECIDED = 0, 1, 2
OUTCOME_NAMES = ("rest", "growing", "undecided")


@dataclass
class BatchResult:
    """Per-cell result of :func:`simulate_batch`; every array has the broadcast shape of the inputs.

    Attributes
    ----------
    outcome : ndarray of int8
        :data:`REST`, :data:`GROWING` or :data:`UNDECIDED`.
    t_rest : ndarray
        The last zero-velocity instant [s] of cells at rest (0 if never moved), NaN otherwise.
    x_final, v_final : ndarray
        State at the last sampling instant computed [rad, rad/s].
    n_samples : ndarray of int
        Sampling instants computed per cell (fewer than the duration's when stopped early).
    n_reversals : ndarray of int
        Velocity reversals counted.
    max_amplitude : ndarray
        The largest half-cycle amplitude seen [rad] (the first one included).
    x, v : ndarray or None
        With ``record=True``: sampled trajectories, shape ``(cells..., n_max)``, NaN after a
        cell stopped (a cell at rest repeats its rest state up to its own last sample).
    """

    outcome: np.ndarray
    t_rest: np.ndarray
    x_final: np.ndarray
    v_final: np.ndarray
    n_samples: np.ndarray
    n_reversals: np.ndarray
    max_amplitude: np.ndarray
    x: np.ndarray | None = None
    v: np.ndarray | None = None

    def fraction(self, code: int) -> float:
        """Fraction of cells with the outcome ``code``."""
        return float(np.mean(self.outcome == code))


def _sign(a: np.ndarray) -> np.ndarray:
    """+1 where a > 0, else -1 (the scalar simulator's ``1.0 if a > 0.0 else -1.0``)."""
    return np.where(a > 0.0, 1.0, -1.0)


def slip(x: np.ndarray, v: np.ndarray, force: np.ndarray, dt: np.ndarray, m: np.ndarray, b: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray]:
    """State after ``dt`` of slip under the constant net force ``force = u - fC s`` (closed form).

    Exponential relaxation where b > 0, parabolic motion where b = 0 (one expression for both).

    >>> x, v = slip(np.array([0.0]), np.array([1.0]), np.array([-1.0]), np.array([0.5]),
    ...             np.array([1.0]), np.array([0.0]))
    >>> float(x[0]), float(v[0])
    (0.375, 0.5)
    """
    # the scalar simulator's cancellation-free form (sdfric_ros.exponential)
    z = b * dt / m
    e1 = phi1_array(z)
    a = force / m
    return x + (v * e1 + a * dt * phi2_array(z)) * dt, v * np.exp(-z) + a * dt * e1


def time_to_zero_velocity(v: np.ndarray, force: np.ndarray, m: np.ndarray, b: np.ndarray,
                          viscous: np.ndarray | bool) -> np.ndarray:
    """Time until ``v != 0`` reaches zero under ``force``; inf where it never does (or ``v == 0``)."""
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
                    b: np.ndarray, fc: np.ndarray, viscous: np.ndarray | bool | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Advance every cell exactly by its ``dt`` with its torque ``u`` held (vectorised ``propagate``).

    Returns ``(x, v, event, t_event, x_event)``: the new states; ``event`` is 0
    (none), 1 (velocity reversal) or 2 (stick) for the zero-velocity event inside
    the interval, at ``t_event`` after its start and angle ``x_event`` (NaN where
    there is none).  A cell at rest with ``|u| <= fC`` stays where it is.

    >>> from sdfric_ros.simulator import propagate
    >>> args = (0.4, 0.0, -0.2, 2e-3, 7.58e-5, 1e-4, 1.05e-2)
    >>> xb = propagate_batch(*[np.array([a]) for a in args])[0][0]
    >>> float(xb) == propagate(*args)[0]
    True
    """
    if viscous is None:
        pos = b > 0.0
        viscous = True if pos.all() else (False if not pos.any() else pos)
    at_rest = v == 0.0
    stuck = at_rest & (np.abs(u) <= fc)
    s = np.where(at_rest, _sign(u), _sign(v))
    force = u - fc * s
    t_zero = time_to_zero_velocity(v, force, m, b, viscous)
    crosses = t_zero < dt
    x_new, v_new = slip(x, v, force, dt, m, b)
    x_new = np.where(stuck, x, x_new)
    v_new = np.where(stuck, 0.0, v_new)
    event = np.zeros(x.shape, dtype=np.int8)
    t_event = np.full(x.shape, np.nan)
    x_event = np.full(x.shape, np.nan)
    idx = np.flatnonzero(crosses)
    if idx.size:
        mi, bi, fci, ui, tz = m[idx], b[idx], fc[idx], u[idx], t_zero[idx]
        xz, _ = slip(x[idx], v[idx], force[idx], tz, mi, bi)
        sticks = np.abs(ui) <= fci
        s2 = _sign(ui)
        x2, v2 = slip(xz, np.zeros_like(xz), ui - fci * s2, dt[idx] - tz, mi, bi)
        x_new[idx] = np.where(sticks, xz, x2)
        v_new[idx] = np.where(sticks, 0.0, v2)
        event[idx] = np.where(sticks, 2, 1)
        t_event[idx] = tz
        x_event[idx] = xz
    return x_new, v_new, event, t_event, x_event


def n_samples_for(duration: float, sample_period: np.ndarray) -> np.ndarray:
    """Sampling instants in ``[0, duration]`` per cell, as :func:`sdfric_ros.simulator.simulate` counts them."""
    return np.floor(duration / sample_period + 1e-9).astype(np.int64) + 1


def simulate_batch(inertia: ArrayLike, viscous_damping: ArrayLike, coulomb_friction: ArrayLike,
                   sample_period: ArrayLike, kp: ArrayLike, x0: ArrayLike, v0: ArrayLike = 0.0, *,
                   duration: float, setpoint: ArrayLike = 0.0, max_effort: ArrayLike = math.inf,
                   growth_factor: float = 1.02, stop_growing: bool = True, record: bool = False,
                   progress: Callable[[float], None] | None = None) -> BatchResult:
    """Exact simulation of Eq. 1 for every cell of broadcast parameter arrays (SI units).

    Parameters
    ----------
    inertia, viscous_damping, coulomb_friction : array_like
        m [kg m^2] (> 0), b [N m s] (>= 0), fC [N m] (>= 0).
    sample_period, kp : array_like
        tau [s] (> 0) and the gain [N m/rad] (>= 0).
    x0, v0 : array_like
        Initial angle [rad] and angular velocity [rad/s].
    duration : float
        Simulated time per cell [s].
    setpoint, max_effort : array_like
        x_d [rad] and the torque clamp [N m] of the P law ``u = clamp(-kp (x - x_d))``.
    growth_factor : float
        A half-cycle amplitude this many times the first one means ``GROWING``.
    stop_growing : bool
        Stop integrating a cell once it is known to grow (it saves most of the time
        on a chart; ``x_final`` is then the state at detection).
    record : bool
        Keep the sampled trajectories (memory: cells x longest run; for tests and small batches).
    progress : callable, optional
        Called with the fraction of sweeps done (0..1), about every 1 % of the sweeps.

    Returns
    -------
    BatchResult
    """
    duration = check_real("duration", duration, low=0.0)
    growth_factor = check_real("growth_factor", growth_factor, low=1.0)
    arrays = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in
                                   (inertia, viscous_damping, coulomb_friction, sample_period, kp, x0, v0,
                                    setpoint, max_effort)])
    shape = arrays[0].shape
    m, b, fc, tau, kp_, x, v, xd, umax = (np.array(a, dtype=float).ravel() for a in arrays)
    for name, arr, ok in (("inertia", m, m > 0), ("viscous_damping", b, b >= 0),
                          ("coulomb_friction", fc, fc >= 0), ("sample_period", tau, tau > 0),
                          ("kp", kp_, kp_ >= 0), ("max_effort", umax, umax > 0)):
        if not np.all(ok & ~np.isnan(arr)):
            bad = arr[~(ok & ~np.isnan(arr))][0]
            raise ValueError(f"{name} = {bad:g} is out of range in simulate_batch")
    n_cells = m.size
    n_total = n_samples_for(duration, tau) if n_cells else np.zeros(0, np.int64)
    n_max = int(n_total.max()) if n_cells else 0

    outcome = np.full(n_cells, UNDECIDED, dtype=np.int8)
    t_rest = np.full(n_cells, np.nan)
    x_final, v_final = x.copy(), v.copy()
    n_done = np.zeros(n_cells, dtype=np.int64)
    n_rev = np.zeros(n_cells, dtype=np.int64)
    first = np.where(v == 0.0, np.abs(x - xd), np.nan)
    max_amp = first.copy()
    last_zero = np.zeros(n_cells)  # time of the last zero-velocity event (0: the start)
    xs = np.full((n_cells, n_max), np.nan) if record else None
    vs = np.full((n_cells, n_max), np.nan) if record else None

    # the active set, compacted as cells finish
    act = np.arange(n_cells)
    cols = dict(m=m, b=b, fc=fc, tau=tau, kp=kp_, xd=xd, umax=umax, n=n_total, first=first, amp=max_amp,
                tz=last_zero, rev=n_rev)
    a = {k: val[act] for k, val in cols.items()}
    cx, cv = x.copy(), v.copy()
    clamp = bool(np.isfinite(umax).any())
    viscous_all = b > 0.0

    def vis_flag(mask: np.ndarray) -> np.ndarray | bool:
        return True if mask.all() else (False if not mask.any() else mask)

    vis = vis_flag(viscous_all)
    step_report = max(1, n_max // 100)
    j = 0
    while act.size and j < n_max:
        u = -a["kp"] * (cx - a["xd"])
        if clamp:
            u = np.clip(u, -a["umax"], a["umax"])
        if record:
            xs[act, j] = cx
            vs[act, j] = cv
        rest = (cv == 0.0) & (np.abs(u) <= a["fc"])
        last = j >= a["n"] - 1
        finished = rest | last
        if finished.any():
            fin = act[finished]
            outcome[fin[rest[finished]]] = REST
            t_rest[fin[rest[finished]]] = a["tz"][finished][rest[finished]]
            if record:
                # a cell at rest stays there: repeat its state up to its own last sample
                sel = rest[finished]
                for i, xi, nn in zip(fin[sel].tolist(), cx[finished][sel].tolist(), a["n"][finished][sel].tolist()):
                    xs[i, j:nn] = xi
                    vs[i, j:nn] = 0.0
            keep = ~finished
            _store(fin, finished, cx, cv, a, x_final, v_final, n_done, n_rev, max_amp, j + 1)
            act, cx, cv, u = act[keep], cx[keep], cv[keep], u[keep]
            a = {k: val[keep] for k, val in a.items()}
            vis = vis_flag(a["b"] > 0.0) if act.size else True
            if not act.size:
                break
        cx, cv, event, t_ev, x_ev = propagate_batch(cx, cv, u, a["tau"], a["m"], a["b"], a["fc"], vis)
        hit = np.flatnonzero(event)
        if hit.size:
            amp = np.abs(x_ev[hit] - a["xd"][hit])
            a["tz"][hit] = j * a["tau"][hit] + t_ev[hit]
            a["rev"][hit] += event[hit] == 1
            ref = a["first"][hit]
            unset = np.isnan(ref)
            a["first"][hit[unset]] = amp[unset]
            a["amp"][hit] = np.fmax(a["amp"][hit], amp)
            grows = ~unset & (amp > growth_factor * ref)
            if grows.any():
                outcome[act[hit[grows]]] = GROWING
                if stop_growing:
                    keep = np.ones(act.size, dtype=bool)
                    keep[hit[grows]] = False
                    done = ~keep
                    _store(act[done], done, cx, cv, a, x_final, v_final, n_done, n_rev, max_amp, j + 2)
                    act, cx, cv = act[keep], cx[keep], cv[keep]
                    a = {k: val[keep] for k, val in a.items()}
                    vis = vis_flag(a["b"] > 0.0) if act.size else True
        j += 1
        if progress is not None and j % step_report == 0:
            progress(min(1.0, j / n_max))
    if act.size:  # n_max reached (only with duration 0 corner cases)
        _store(act, np.ones(act.size, bool), cx, cv, a, x_final, v_final, n_done, n_rev, max_amp, j)
    if progress is not None:
        progress(1.0)
    return BatchResult(outcome.reshape(shape), t_rest.reshape(shape), x_final.reshape(shape),
                       v_final.reshape(shape), n_done.reshape(shape), n_rev.reshape(shape),
                       max_amp.reshape(shape),
                       None if xs is None else xs.reshape(shape + (n_max,)),
                       None if vs is None else vs.reshape(shape + (n_max,)))


def _store(cells: np.ndarray, mask: np.ndarray, cx: np.ndarray, cv: np.ndarray, a: dict,
           x_final: np.ndarray, v_final: np.ndarray, n_done: np.ndarray, n_rev: np.ndarray,
           max_amp: np.ndarray, n: int) -> None:
    """Copy the final state of the cells leaving the active set into the result arrays."""
    x_final[cells] = cx[mask]
    v_final[cells] = cv[mask]
    n_done[cells] = np.minimum(n, a["n"][mask])
    n_rev[cells] = a["rev"][mask]
    max_amp[cells] = a["amp"][mask]
