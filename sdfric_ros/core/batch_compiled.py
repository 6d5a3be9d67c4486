"""The batch simulator's compiled kernel: every cell stepped by the scalar simulator's arithmetic, in numba.

:func:`run_cells` integrates each cell on its own, sample after sample, with the operations of
:func:`sdfric_ros.core.slip.propagate` and :func:`sdfric_ros.core.simulator.simulate` in the same order
(``phi1``/``phi2`` by the same series, the same ``exp``/``expm1``/``log1p`` of the C library, no
``fastmath``), so a cell's trajectory is the scalar simulator's bit for bit (the tests check it).  It is
what :func:`sdfric_ros.core.batch.simulate_batch` runs; the numpy kernel of
:mod:`sdfric_ros.core.batch_kernel` is kept as the independent reference it is tested against.

Compiled once per machine (``cache=True``: the machine code is stored beside this file, or in
``NUMBA_CACHE_DIR``), so worker processes and reruns load it instead of compiling again.  numba is
imported only when a batch is first simulated.
"""

from __future__ import annotations

import math
from typing import Callable

import numba
import numpy as np

from sdfric_ros.core import slip
from sdfric_ros.core.parameters import delay_split_arrays

__all__ = ["run_cells", "run_compiled", "LANES", "REST", "GROWING", "UNDECIDED"]

REST, GROWING, UNDECIDED = 0, 1, 2  # Outcome.code (contracts.py); the tests check they agree
_DIVERGED = 1e100  # simulator.DIVERGED
_SERIES_BELOW = 1.0  # exponential._SERIES_BELOW

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_jit
def _phi1(z: float) -> float:
    if z == 0.0:
        return 1.0
    return -math.expm1(-z) / z


#: ``-1.0 / (k + 3)``, k = 0..61: the ratios of phi2's series, the same doubles the scalar code divides out.
_PHI2_RATIO = np.array([-1.0 / (k + 3) for k in range(62)])


@_jit
def _phi2(z: float) -> float:
    if z < _SERIES_BELOW:  # exponential._series(z, 0.5, lambda k: -1.0 / (k + 3))
        total = 0.5
        term = 0.5
        k = 0
        while True:
            term *= _PHI2_RATIO[k] * z
            k += 1
            if abs(term) <= 1e-17 * abs(total) or k > 60:
                return total + term
            total += term
    return (z + math.expm1(-z)) / (z * z)


@_jit
def _coefficients(dt: float, m: float, b: float) -> tuple[float, float, float]:
    """(phi1(z), phi2(z), e^{-z}) with z = b dt / m: slip._coefficients."""
    z = b * dt / m
    return _phi1(z), _phi2(z), math.exp(-z)


@_jit
def _edge(dt: float, m: float, b: float) -> float:
    """``expm1(b dt / m) (1 + 1e-9)``: above it, ``-v b / force`` means no zero velocity within dt."""
    if b <= 0.0:
        return math.inf
    return math.expm1(b * dt / m) * (1.0 + 1e-9)


@_inline
def _slip_with(x: float, v: float, force: float, dt: float, m: float, e1: float, e2: float, decay: float
               ) -> tuple[float, float]:
    a = force / m
    return x + (v * e1 + a * dt * e2) * dt, v * decay + a * dt * e1


@_jit
def _slip(x: float, v: float, force: float, dt: float, m: float, b: float) -> tuple[float, float]:
    e1, e2, decay = _coefficients(dt, m, b)
    return _slip_with(x, v, force, dt, m, e1, e2, decay)


#: The scalar kernel's own function, compiled: one formula for the zero-velocity time (plain Python numba takes).
_time_to_zero_velocity = _inline(slip._time_to_zero_velocity)


@_inline
def _propagate(x: float, v: float, u: float, dt: float, m: float, b: float, fc: float, fs: float,
               e1: float, e2: float, decay: float, edge: float) -> tuple[float, float, int, float, float]:
    """slip.propagate: ``(x, v, event, t_event, x_event)``; event 0 none, 1 reversal, 2 stick.

    ``e1, e2, decay`` are :func:`_coefficients` of ``dt`` (the same for every whole interval of a cell,
    computed once, as the scalar simulator's cache does).  ``edge`` is ``expm1(b dt / m) (1 + 1e-9)``:
    where ``-v b / force`` is above it, ``log1p`` of it is surely above ``b dt / m`` -- the velocity cannot
    reach zero inside ``dt`` -- and the logarithm is not needed for the scalar simulator's verdict
    ``t_zero >= dt`` (rounding errors are 1e-16, the margin 1e-9)."""
    if v == 0.0:
        if abs(u) <= fs:
            return x, 0.0, 0, math.inf, math.nan
        s = 1.0 if u > 0.0 else -1.0
    else:
        s = 1.0 if v > 0.0 else -1.0
    force = u - fc * s
    if v == 0.0 or force * v >= 0.0:
        t_zero = math.inf
    elif b > 0.0 and -v * b / force > edge:
        t_zero = math.inf  # surely >= dt (see above)
    else:
        t_zero = _time_to_zero_velocity(v, force, m, b)
    if t_zero >= dt:
        x, v = _slip_with(x, v, force, dt, m, e1, e2, decay)
        return x, v, 0, math.inf, math.nan
    x_zero, _ = _slip(x, v, force, t_zero, m, b)
    if abs(u) <= fs:
        return x_zero, 0.0, 2, t_zero, x_zero
    s = 1.0 if u > 0.0 else -1.0
    x, v = _slip(x_zero, 0.0, u - fc * s, dt - t_zero, m, b)
    return x, v, 1, t_zero, x_zero


#: Cells stepped side by side by :func:`run_cells`.
LANES = 16
#: Per-cell state columns of :func:`run_cells` (float): x, v, first amplitude, largest amplitude, last zero-velocity
#: time, previous seen position, then the interval coefficients (whole, before and after the delayed switch).
_X, _V, _FIRST, _AMP, _TZ, _PREV = range(6)
_C1, _C2, _C3, _CE, _O1, _O2, _O3, _OE, _R1, _R2, _R3, _RE = range(6, 18)
_FLOATS = 18
#: (int): outcome so far, reversals, amplitudes kept.
_CODE, _REV, _KEPT = range(3)


@_jit
def _start(li, i, m, b, tau, x0, v0, xd, whole, offset, ring, fstate, istate, amps):
    """The state of cell i (row li) before sample 0."""
    x, v = x0[i], v0[i]
    first = abs(x - xd[i]) if v == 0.0 else math.nan
    fstate[li, _X], fstate[li, _V], fstate[li, _FIRST], fstate[li, _AMP] = x, v, first, first
    fstate[li, _TZ], fstate[li, _PREV] = 0.0, 0.0
    period, off, mi, bi = tau[i], offset[i], m[i], b[i]
    # the whole interval's coefficients once (the scalar simulator's cache), and the delayed loop's two pieces'
    fstate[li, _C1], fstate[li, _C2], fstate[li, _C3] = _coefficients(period, mi, bi)
    fstate[li, _CE] = _edge(period, mi, bi)
    fstate[li, _O1], fstate[li, _O2], fstate[li, _O3] = _coefficients(off, mi, bi)
    fstate[li, _OE] = _edge(off, mi, bi)
    fstate[li, _R1], fstate[li, _R2], fstate[li, _R3] = _coefficients(period - off, mi, bi)
    fstate[li, _RE] = _edge(period - off, mi, bi)
    for k in range(whole[i] + 2):
        ring[li, k] = 0.0
    istate[li, _CODE], istate[li, _REV], istate[li, _KEPT] = UNDECIDED, 0, 0
    if amps.shape[1] > 0 and v == 0.0:
        amps[i, 0] = first
        istate[li, _KEPT] = 1


@_jit
def run_cells(start, stop, m, b, fc, tau, kp, x0, v0, xd, umax, fs, kd, whole, offset, q, n_total,
              growth_factor, stop_growing, outcome, t_rest, x_final, v_final, n_done, n_rev, max_amp, xs, vs,
              record, amps):
    """Simulate cells ``start..stop-1`` (flat parameter columns; results written into the output arrays).

    :data:`LANES` cells at a time, one sample of each in turn: their steps are independent, so the processor
    overlaps them (one cell alone is a chain of dependent divisions and multiplications), and a few lanes
    keep the branches predictable (every cell's own pattern); a finished cell's lane takes the next cell.
    The state lives in 2-D arrays indexed directly (a row view would cost two atomic reference counts per
    step).  ``amps`` (cells x K, NaN-filled; K = 0 for none) receives each cell's first K half-cycle
    amplitudes ``|x - x_d|`` at zero velocity, the initial one first when ``v0 = 0``.

    Long on purpose: one loop body, written as the scalar simulator's sample step
    (:func:`~sdfric_ros.core.simulator.simulate`) so that the two read side by side and agree bit for bit
    (tested), then the lane bookkeeping (a finished cell's lane takes the next cell).  Split, the lane's
    dozen state values would cross every call as arguments or array reads.

    Parameters
    ----------
    start, stop : int
        The cells to run (flat indices, ``stop`` excluded).
    m, b, fc, tau, kp, x0, v0, xd, umax, fs, kd : numpy.ndarray
        Per-cell parameter columns (SI units), as in :func:`~sdfric_ros.core.batch.simulate_batch`.
    whole, offset : numpy.ndarray
        The input delay split into whole samples (int64) and the remaining offset [s].
    q : numpy.ndarray
        The encoder quantum per cell [rad] (0: the exact angle).
    n_total : numpy.ndarray
        Sampling instants per cell.
    growth_factor : float
        Growing once an amplitude exceeds the first one by this factor.
    stop_growing : bool
        Stop a cell once it is known to grow.
    outcome, t_rest, x_final, v_final, n_done, n_rev, max_amp : numpy.ndarray
        The result columns (written for cells ``start..stop-1``).
    xs, vs : numpy.ndarray
        The sampled trajectories (cells x samples) when ``record``, else empty.
    record : bool
        Write ``xs`` and ``vs``.
    amps : numpy.ndarray
        The first half-cycle amplitudes (cells x K).
    """
    cells = stop - start
    if cells <= 0:
        return
    lanes = min(LANES, cells)
    ring = np.zeros((lanes, int(whole[start:stop].max()) + 2))
    fstate = np.empty((lanes, _FLOATS))
    istate = np.empty((lanes, 3), dtype=np.int64)
    cell = np.empty(lanes, dtype=np.int64)  # the cell in each lane
    sample = np.zeros(lanes, dtype=np.int64)  # and its next sample j
    for li in range(lanes):
        cell[li] = start + li
        _start(li, start + li, m, b, tau, x0, v0, xd, whole, offset, ring, fstate, istate, amps)
    following = start + lanes  # the next cell to enter a lane
    busy = lanes
    while busy > 0:
        for li in range(lanes):  # sample j of the lane's cell i, then its interval: the scalar simulator's body
            i = cell[li]
            if i < 0:
                continue
            j = sample[li]
            x, v = fstate[li, _X], fstate[li, _V]
            target, period, qi, fsi, n = xd[i], tau[i], q[i], fs[i], n_total[i]
            nd, off = whole[i], offset[i]
            delayed = nd > 0 or off > 0.0
            width = nd + 2
            seen = x if qi == 0.0 else qi * np.floor(x / qi + 0.5)  # np.floor: a float (math.floor: int64)
            u = -kp[i] * (seen - target)
            moved = False
            if kd[i] != 0.0 and j > 0:
                u -= kd[i] * (seen - fstate[li, _PREV]) / period
                moved = seen != fstate[li, _PREV]
            fstate[li, _PREV] = seen
            limit = umax[i]
            if u > limit:
                u = limit
            elif u < -limit:
                u = -limit
            if delayed:
                ring[li, j % width] = u
            if record:
                xs[i, j] = x
                vs[i, j] = v
            rest = v == 0.0 and abs(u) <= fsi and not moved
            if rest and delayed:  # every command still to act within +-fS
                for age in range(nd + (1 if off > 0.0 else 0) + 1):
                    if abs(ring[li, (j - age) % width]) > fsi:
                        rest = False
                        break
            done = -1
            if rest or j >= n - 1:
                if rest:
                    istate[li, _CODE] = REST
                    t_rest[i] = fstate[li, _TZ]
                    if record:
                        for jj in range(j, n):
                            xs[i, jj] = x
                            vs[i, jj] = 0.0
                done = j + 1
            else:
                mi, bi, fci = m[i], b[i], fc[i]
                ev, t_ev, x_ev = 0, math.inf, math.nan
                if not delayed:
                    x, v, ev, t_ev, x_ev = _propagate(x, v, u, period, mi, bi, fci, fsi, fstate[li, _C1],
                                                      fstate[li, _C2], fstate[li, _C3], fstate[li, _CE])
                    ev2, t_ev2, x_ev2 = 0, math.inf, math.nan
                else:
                    before = ring[li, (j - nd - 1) % width]
                    after = ring[li, (j - nd) % width]
                    if off > 0.0:
                        x, v, ev, t_ev, x_ev = _propagate(x, v, before, off, mi, bi, fci, fsi, fstate[li, _O1],
                                                          fstate[li, _O2], fstate[li, _O3], fstate[li, _OE])
                    x, v, ev2, t_ev2, x_ev2 = _propagate(x, v, after, period - off, mi, bi, fci, fsi, fstate[li, _R1],
                                                         fstate[li, _R2], fstate[li, _R3], fstate[li, _RE])
                if not (abs(x) <= _DIVERGED and abs(v) <= _DIVERGED):
                    istate[li, _CODE] = GROWING
                    done = j + 1
                elif ev != 0 or ev2 != 0:  # a zero-velocity event inside the interval
                    t_j = j * period
                    grows = False
                    for piece in range(2):
                        e, te, xe = (ev, t_ev, x_ev) if piece == 0 else (ev2, t_ev2, x_ev2)
                        if e == 0:
                            continue
                        a = abs(xe - target)
                        fstate[li, _TZ] = t_j + te if piece == 0 else (t_j + off) + te  # the scalar simulator's times
                        if e == 1:
                            istate[li, _REV] += 1
                        n_amps = istate[li, _KEPT]
                        if n_amps < amps.shape[1]:
                            amps[i, n_amps] = a
                            istate[li, _KEPT] = n_amps + 1
                        if math.isnan(fstate[li, _FIRST]):
                            fstate[li, _FIRST] = a
                        elif a > growth_factor * fstate[li, _FIRST]:
                            grows = True
                        if not a <= fstate[li, _AMP]:  # np.fmax: a NaN running maximum takes a
                            fstate[li, _AMP] = a
                    if grows:
                        istate[li, _CODE] = GROWING
                        if stop_growing:
                            done = min(j + 2, n)
            fstate[li, _X], fstate[li, _V] = x, v
            sample[li] = j + 1
            if done < 0:
                continue
            outcome[i] = istate[li, _CODE]
            x_final[i] = x
            v_final[i] = v
            n_done[i] = done
            n_rev[i] = istate[li, _REV]
            max_amp[i] = fstate[li, _AMP]
            if following < stop:  # the lane takes the next cell
                cell[li] = following
                sample[li] = 0
                _start(li, following, m, b, tau, x0, v0, xd, whole, offset, ring, fstate, istate, amps)
                following += 1
            else:
                cell[li] = -1
                busy -= 1


def run_compiled(columns: dict[str, np.ndarray], n_total: np.ndarray, out: object, growth_factor: float,
                  stop_growing: bool, record: bool, progress: Callable[[float], None] | None,
                  amps: np.ndarray, threads: int) -> None:
    """Every cell of :func:`~sdfric_ros.core.batch.simulate_batch` through :func:`run_cells`.

    In about 100 slices of equal work on ``threads`` threads (the kernel releases the GIL; slices write
    disjoint cells, so the result does not depend on the threads).  Progress is reported as the slices
    finish, in order; an exception from it cancels the slices not begun.

    Parameters
    ----------
    columns : dict of str to numpy.ndarray
        The validated, flattened parameter columns of ``simulate_batch``.
    n_total : numpy.ndarray
        Sampling instants per cell.
    out : object
        The result arrays (``outcome, t_rest, x_final, v_final, n_done, n_rev, max_amp``; ``xs, vs`` when
        recording), written in place.
    growth_factor, stop_growing, record, progress
        As in :func:`~sdfric_ros.core.batch.simulate_batch`.
    amps : numpy.ndarray
        The first half-cycle amplitudes (cells x K), written in place.
    threads : int
        Worker threads (1: this thread).
    """
    whole, offset = delay_split_arrays(columns["delay"], columns["tau"])
    work = np.cumsum(n_total, dtype=float)
    total = float(work[-1]) if work.size else 0.0
    ends = np.searchsorted(work, np.linspace(0.0, total, 101)[1:], side="left") + 1 if total else np.zeros(0, int)
    ends = np.unique(np.minimum(ends, n_total.size)).tolist()
    slices = list(zip([0] + ends[:-1], ends))
    empty = np.empty((0, 0))
    xs = out.xs if record else empty
    vs = out.vs if record else empty

    def run(start: int, stop: int) -> None:
        run_cells(start, stop, columns["m"], columns["b"], columns["fc"], columns["tau"], columns["kp"], columns["x"],
                  columns["v"], columns["xd"], columns["umax"], columns["fs"], columns["kd"], whole, offset,
                  columns["q"], n_total, growth_factor, stop_growing, out.outcome, out.t_rest, out.x_final,
                  out.v_final, out.n_done, out.n_rev, out.max_amp, xs, vs, record, amps)

    def done(stop: int) -> None:
        if progress is not None:
            progress(work[stop - 1] / total)
    if threads <= 1 or len(slices) <= 1:
        for start, stop in slices:
            run(start, stop)
            done(stop)
    else:
        from concurrent.futures import ThreadPoolExecutor
        pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="sdfric-batch")
        futures = [pool.submit(run, start, stop) for start, stop in slices]
        try:
            for future, (_, stop) in zip(futures, slices):
                future.result()
                done(stop)
        finally:
            for future in futures:
                future.cancel()
            pool.shutdown(wait=True)
    if progress is not None:
        progress(1.0)
