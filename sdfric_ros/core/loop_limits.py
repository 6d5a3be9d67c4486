"""Stability limits of the loop with friction where the paper's Eq. 23/24 does not carry over.

Eq. 23/24 rest on the paper's two-multiplier map: with an input delay, a derivative term or
static friction above the Coulomb level the half-cycle recursion is no longer ``A_{k+1} = r A_k - c``
with ``c = Delta (1 + r)``.  There the Coulomb-extended limit ``kp_cr`` (the largest gain at this
sampling period from which the run from ``x0`` comes to rest) and the ``coulomb_stable`` verdict are
computed from the exact batch simulator (:func:`sdfric_ros.core.batch.simulate_batch`): a geometric
scan in kp, then rounds of finer scans between the last gain at rest and the first one not at rest,
to a relative tolerance of :data:`KP_CR_RTOL`.  A run still moving at the end of the duration counts
as not at rest (the limit found is then a lower bound).

Quantization has its own bounds: Abbott & Okamura's passivity limit ``kp < min(2 b/tau, 2 fC/q)``
and the rest band ``+-(fS/kp + q/2)`` about the setpoint.

Examples
--------
>>> from sdfric_ros.core.parameters import ControlParameters, DiskParameters
>>> disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2)
>>> kp_cr_method(ControlParameters(2e-3, 0.5), disk), kp_cr_method(ControlParameters(2e-3, 0.5, kd=1e-4), disk)
('eq24', 'simulated')
>>> round(passivity_kp(disk, ControlParameters(1e-3, 0.1, position_quantum=1e-3)), 3)
0.2
"""

from __future__ import annotations

import math
import threading
from contextlib import contextmanager
from dataclasses import replace
from functools import lru_cache
from typing import Iterator

import numpy as np

from sdfric_ros.core.batch import REST, simulate_batch
from sdfric_ros.core.parameters import ControlParameters, DiskParameters
from sdfric_ros.core.loop_stability import loop_kp_max

__all__ = ["KP_CR_RTOL", "MAX_RUN_SAMPLES", "Cancelled", "cancellable", "eq24_applies", "kp_cr_method", "simulated_coulomb_stable", "simulated_kp_critical", "simulated_tau_safe",
           "passivity_kp", "rest_band"]

#: Relative tolerance of the simulated kp_cr.
KP_CR_RTOL = 1e-3
_SCAN = 40  # gains per scan


def eq24_applies(control: ControlParameters, disk: DiskParameters) -> bool:
    """Whether the paper's Eq. 23/24 describe this loop: no delay, no derivative term, fS = fC.

    (Quantization alone keeps them: the controller's error is below q/2; its bounds are reported apart.)

    Parameters
    ----------
    control, disk : ControlParameters, DiskParameters

    Returns
    -------
    bool
    """
    return control.input_delay == 0.0 and control.kd == 0.0 and not disk.has_stiction


def kp_cr_method(control: ControlParameters, disk: DiskParameters) -> str:
    """``eq24`` where :func:`eq24_applies`, else ``simulated``.

    Parameters
    ----------
    control, disk : ControlParameters, DiskParameters

    Returns
    -------
    str
        How kp_cr and the Coulomb verdict are computed (the ``kp_cr_method`` key).
    """
    return "eq24" if eq24_applies(control, disk) else "simulated"


class Cancelled(Exception):
    """A simulated limit was abandoned: the :func:`cancellable` event of its thread was set."""


_CANCEL = threading.local()


@contextmanager
def cancellable(event: threading.Event, kernel: str = "compiled") -> Iterator[None]:
    """The simulated limits computed inside stop with :class:`Cancelled` soon after ``event`` is set (checked
    every 1 % of a batch run): a process that stops need not wait for them.

    ``kernel`` is the batch kernel they run (:func:`~sdfric_ros.core.batch.simulate_batch`): a node's
    background thread takes ``"numpy"``, which never compiles -- the first compiled call of a fresh install
    holds the interpreter for seconds (numba's JIT), and a node must keep serving its callbacks and stop on a
    signal meanwhile; the verdicts agree to rounding.

    Parameters
    ----------
    event : threading.Event
        Set (from any thread) to abandon the limits being computed in this thread.
    kernel : str
        ``"compiled"`` or ``"numpy"``.

    Yields
    ------
    None
        The block runs with the event and kernel in force for its thread; both are reset after it.
    """
    _CANCEL.event, _CANCEL.kernel = event, kernel
    try:
        yield
    finally:
        _CANCEL.event, _CANCEL.kernel = None, "compiled"


def _check_cancel(_fraction: float) -> None:
    event = getattr(_CANCEL, "event", None)
    if event is not None and event.is_set():
        raise Cancelled("the simulated limit was abandoned")


def _batch(disk: DiskParameters, control: ControlParameters, taus: np.ndarray, kps: np.ndarray, x0: float,
           duration: float, delays: np.ndarray | float | None = None) -> np.ndarray:
    res = simulate_batch(disk.inertia, disk.viscous_damping, disk.coulomb_friction, taus, kps,
                         x0 + control.setpoint, 0.0, duration=duration, setpoint=control.setpoint,
                         max_effort=control.max_effort, static_friction=disk.static_friction, kd=control.kd,
                         input_delay=control.input_delay if delays is None else delays,
                         position_quantum=control.position_quantum, progress=_check_cancel,
                         kernel=getattr(_CANCEL, "kernel", "compiled"))
    return res.outcome == REST


#: A simulated verdict integrates at most this many sampling intervals per run (the duration is cut there).
MAX_RUN_SAMPLES = 20_000


def _span(duration: float, taus: np.ndarray) -> float:
    """The duration, cut to :data:`MAX_RUN_SAMPLES` intervals of the shortest period."""
    return float(min(duration, MAX_RUN_SAMPLES * float(np.min(taus))))


def simulated_coulomb_stable(disk: DiskParameters, control: ControlParameters, x0: float,
                             duration: float = 5.0) -> bool:
    """Whether the exact run from the amplitude ``x0`` about the setpoint (v0 = 0) comes to rest within
    ``duration`` (at most :data:`MAX_RUN_SAMPLES` intervals).

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
        Every extension included (fS, kd, delay, quantum, clamp).
    x0 : float
        Initial amplitude about the setpoint [rad] (its sign is ignored).
    duration : float
        Simulated time [s].

    Returns
    -------
    bool
        True if the outcome is ``rest``; a run still moving at the end is not.
    """
    tau = np.array([control.sample_period])
    return bool(_batch(disk, control, tau, np.array([control.kp]), abs(x0), _span(duration, tau))[0])


def simulated_kp_critical(disk: DiskParameters, control: ControlParameters, x0: float,
                          duration: float = 5.0, sample_periods: np.ndarray | None = None,
                          delay_ratio: float | None = None, rtol: float = KP_CR_RTOL,
                          kp_top: float | None = None, scan: int = _SCAN) -> np.ndarray | float | None:
    """The largest kp at rest from ``x0`` before the first gain that is not (per sampling period).

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
        ``control.kp`` is ignored; its kd, delay, quantum, setpoint and clamp are kept.
    x0 : float
        Initial amplitude about the setpoint [rad], v0 = 0.
    duration : float
        Simulated time per run [s] (at most :data:`MAX_RUN_SAMPLES` intervals of the shortest period).
    sample_periods : ndarray, optional
        Compute for these periods at once (default: ``control.sample_period``, returns a float).
    delay_ratio : float, optional
        The delay as a fraction of each period (d = delay_ratio tau) instead of ``control.input_delay``.
    rtol, kp_top, scan : float, float, int
        The relative tolerance; the largest gain of interest (a chart's top: NaN where every gain up to it
        rests); gains per scan (a chart: 64 and rtol 4e-3 take two rounds).

    Returns
    -------
    float, ndarray or None
        kp_cr [N m/rad] to :data:`KP_CR_RTOL`; None/NaN where even the smallest gain scanned
        (1e-3 kp_max) does not come to rest, or every gain up to 1e6 does.
    """
    single = sample_periods is None
    if single and delay_ratio is None and rtol == KP_CR_RTOL and kp_top is None and scan == _SCAN:
        # the monitor, analytic and margins ask for the same one: computed once
        return _kp_critical_one(disk, replace(control, kp=0.0), abs(float(x0)), float(duration))
    taus = np.atleast_1d(np.asarray([control.sample_period] if single else sample_periods, dtype=float))
    delays = np.full(taus.shape, control.input_delay) if delay_ratio is None else delay_ratio * taus
    x0 = abs(float(x0))
    span = _span(duration, taus)
    low = np.empty(taus.size)
    high = np.empty(taus.size)
    for i, (tau, delay) in enumerate(zip(taus.tolist(), delays.tolist())):
        limit = loop_kp_max(disk, tau, control.kd, delay)
        limit = limit if math.isfinite(limit) and limit > 0 else 2.0 * (disk.viscous_damping + control.kd) / tau
        low[i], high[i] = max(limit * 1e-3, 1e-12), min(limit * 1e3, 1e6, kp_top or math.inf)
    result = np.full(taus.size, np.nan)
    active = np.ones(taus.size, bool)
    for _ in range(8):  # each round narrows [low, high] to one scan step
        if not active.any():
            break
        idx = np.flatnonzero(active & (high > low))
        active[:] = False
        active[idx] = True
        if not idx.size:
            break
        grid = np.geomspace(low[idx], high[idx], scan, axis=1)  # (cells, scan)
        shape = grid.shape
        rest = _batch(disk, control, np.repeat(taus[idx], scan).reshape(shape), grid, x0, span,
                      np.repeat(delays[idx], scan).reshape(shape))
        for row, i in enumerate(idx.tolist()):
            flags = rest[row]
            first_bad = int(np.argmin(flags)) if not flags.all() else scan
            if first_bad in (0, scan):  # not at rest at the bottom of the range, or at rest up to the top
                active[i] = False
                continue
            low[i], high[i] = grid[row, first_bad - 1], grid[row, first_bad]
            result[i] = low[i]
            if high[i] / low[i] - 1.0 <= rtol:
                active[i] = False
    if single:
        value = float(result[0])
        return value if math.isfinite(value) else None
    return result


def simulated_tau_safe(disk: DiskParameters, control: ControlParameters, x0: float,
                       duration: float = 5.0) -> float | None:
    """The largest tau at this kp whose exact run from ``x0`` comes to rest, to :data:`KP_CR_RTOL` relative.

    Scanned from tau/10 to 10 tau; None where even tau/10 does not come to rest or 10 tau still does.

    Parameters
    ----------
    disk, control, x0, duration
        As in :func:`simulated_coulomb_stable`; ``control.sample_period`` is the centre of the scan.

    Returns
    -------
    float or None
        tau_safe [s] (the last period at rest before the first one that is not); None also for kp = 0 or x0 = 0.
    """
    if control.kp <= 0.0 or x0 == 0.0:
        return None
    low, high = control.sample_period * 0.1, control.sample_period * 10.0
    for round_ in range(8):
        grid = np.geomspace(low, high, _SCAN)
        rest = _batch(disk, control, grid, np.full(grid.shape, control.kp), abs(x0), _span(duration, grid))
        bad = np.flatnonzero(~rest)
        if round_ == 0 and (not rest[0] or not bad.size):
            return None
        if not bad.size:
            return float(high)
        first_bad = int(bad[0])
        if first_bad == 0:
            return float(low)
        low, high = float(grid[first_bad - 1]), float(grid[first_bad])
        if high / low - 1.0 <= KP_CR_RTOL:
            break
    return low


@lru_cache(maxsize=64)
def _kp_critical_one(disk: DiskParameters, control: ControlParameters, x0: float, duration: float) -> float | None:
    return _as_value(simulated_kp_critical(disk, control, x0, duration, np.array([control.sample_period])))


def _as_value(values: np.ndarray) -> float | None:
    value = float(values[0])
    return value if math.isfinite(value) else None


def passivity_kp(disk: DiskParameters, control: ControlParameters) -> float:
    """Abbott & Okamura's passivity bound ``min(2 b/tau, 2 fC/q)`` [N m/rad] (2 b/tau for q = 0).

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
        b, fC; tau and the position quantum q.

    Returns
    -------
    float
    """
    bound = 2.0 * disk.viscous_damping / control.sample_period
    if control.position_quantum > 0.0:
        bound = min(bound, 2.0 * disk.coulomb_friction / control.position_quantum)
    return bound


def rest_band(disk: DiskParameters, control: ControlParameters) -> float:
    """Half-width [rad] of the band about the setpoint where the disk can rest: fS/kp + q/2 (inf for kp = 0).

    Parameters
    ----------
    disk, control : DiskParameters, ControlParameters
        fS; kp and the position quantum q.

    Returns
    -------
    float
    """
    if control.kp <= 0.0:
        return math.inf
    return disk.static_friction / control.kp + 0.5 * control.position_quantum
