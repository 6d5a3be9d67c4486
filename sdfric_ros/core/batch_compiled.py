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

import numba
import numpy as np

__all__ = ["run_cells", "REST", "GROWING", "UNDECIDED"]

REST, GROWING, UNDECIDED = 0, 1, 2  # Outcome.code (contracts.py); the tests check they agree
_DIVERGED = 1e100  # simulator.DIVERGED
_SERIES_BELOW = 1.0  # exponential._SERIES_BELOW

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _phi1(z: float) -> float:
    if z == 0.0:
        return 1.0
    return -math.expm1(-z) / z


@_jit
def _phi2(z: float) -> float:
    if z < _SERIES_BELOW:  # exponential._series(z, 0.5, lambda k: -1.0 / (k + 3))
        total = 0.5
        term = 0.5
        k = 0
        while True:
            term *= (-1.0 / (k + 3)) * z
            k += 1
            if abs(term) <= 1e-17 * abs(total) or k > 60:
                return total + term
            total += term
    return (z + math.expm1(-z)) / (z * z)


@_jit
def _slip(x: float, v: float, force: float, dt: float, m: float, b: float) -> tuple[float, float]:
    z = b * dt / m
    e1 = _phi1(z)
    e2 = _phi2(z)
    decay = math.exp(-z)
    a = force / m
    return x + (v * e1 + a * dt * e2) * dt, v * decay + a * dt * e1


@_jit
def _time_to_zero_velocity(v: float, force: float, m: float, b: float) -> float:
    if force * v >= 0.0:
        return math.inf
    if b > 0.0:
        return math.log1p(-v * b / force) * m / b
    return -v * m / force


@_jit
def _propagate(x: float, v: float, u: float, dt: float, m: float, b: float, fc: float, fs: float
               ) -> tuple[float, float, int, float, float]:
    """slip.propagate: ``(x, v, event, t_event, x_event)``; event 0 none, 1 reversal, 2 stick."""
    if v == 0.0:
        if abs(u) <= fs:
            return x, 0.0, 0, math.inf, math.nan
        s = 1.0 if u > 0.0 else -1.0
    else:
        s = 1.0 if v > 0.0 else -1.0
    force = u - fc * s
    t_zero = _time_to_zero_velocity(v, force, m, b) if v != 0.0 else math.inf
    if t_zero >= dt:
        x, v = _slip(x, v, force, dt, m, b)
        return x, v, 0, math.inf, math.nan
    x_zero, _ = _slip(x, v, force, t_zero, m, b)
    if abs(u) <= fs:
        return x_zero, 0.0, 2, t_zero, x_zero
    s = 1.0 if u > 0.0 else -1.0
    x, v = _slip(x_zero, 0.0, u - fc * s, dt - t_zero, m, b)
    return x, v, 1, t_zero, x_zero


@_jit
def _cell(i, m, b, fc, tau, kp, x0, v0, xd, umax, fs, kd, whole, offset, q, n_total, growth_factor,
          stop_growing, outcome, t_rest, x_final, v_final, n_done, n_rev, max_amp, xs, vs, record, ring, amps):
    """One cell from sample 0 to its rest, growth, divergence or last sample; results written at index i."""
    x = x0[i]
    v = v0[i]
    target = xd[i]
    gain, dgain, period, limit = kp[i], kd[i], tau[i], umax[i]
    mi, bi, fci, fsi, qi = m[i], b[i], fc[i], fs[i], q[i]
    n = n_total[i]
    nd = whole[i]
    off = offset[i]
    delayed = nd > 0 or off > 0.0
    pd = dgain != 0.0
    width = nd + 2
    for k in range(width):
        ring[k] = 0.0
    first = abs(x - target) if v == 0.0 else math.nan
    amp = first
    keep = amps.shape[1]  # the first half-cycle amplitudes kept (0: none)
    kept = 0
    if keep > 0 and v == 0.0:
        amps[i, 0] = first
        kept = 1
    tz = 0.0
    rev = 0
    prev = 0.0
    code = UNDECIDED
    done = n
    for j in range(n):
        seen = x if qi == 0.0 else qi * np.floor(x / qi + 0.5)  # np.floor: a float (math.floor is int64 here)
        u = -gain * (seen - target)
        moved = False
        if pd and j > 0:
            u -= dgain * (seen - prev) / period
            moved = seen != prev
        prev = seen
        if u > limit:
            u = limit
        elif u < -limit:
            u = -limit
        if delayed:
            ring[j % width] = u
        if record:
            xs[i, j] = x
            vs[i, j] = v
        rest = v == 0.0 and abs(u) <= fsi and not moved
        if rest and delayed:  # every command still to act within +-fS
            acting = nd + (1 if off > 0.0 else 0)
            for age in range(acting + 1):
                if abs(ring[(j - age) % width]) > fsi:
                    rest = False
                    break
        if rest or j >= n - 1:
            if rest:
                code = REST
                t_rest[i] = tz
                if record:
                    for jj in range(j, n):
                        xs[i, jj] = x
                        vs[i, jj] = 0.0
            done = j + 1
            break
        t_j = j * period
        if not delayed:
            x, v, ev, t_ev, x_ev = _propagate(x, v, u, period, mi, bi, fci, fsi)
            ev2, t_ev2, x_ev2 = 0, math.inf, math.nan
        else:
            before = ring[(j - nd - 1) % width]
            after = ring[(j - nd) % width]
            ev, t_ev, x_ev = 0, math.inf, math.nan
            if off > 0.0:
                x, v, ev, t_ev, x_ev = _propagate(x, v, before, off, mi, bi, fci, fsi)
            x, v, ev2, t_ev2, x_ev2 = _propagate(x, v, after, period - off, mi, bi, fci, fsi)
        if not (abs(x) <= _DIVERGED and abs(v) <= _DIVERGED):
            code = GROWING
            done = j + 1
            break
        grows = False
        for piece in range(2):
            e, te, xe = (ev, t_ev, x_ev) if piece == 0 else (ev2, t_ev2, x_ev2)
            if e == 0:
                continue
            a = abs(xe - target)
            tz = t_j + te if piece == 0 else (t_j + off) + te  # the scalar simulator's event times
            if e == 1:
                rev += 1
            if kept < keep:
                amps[i, kept] = a
                kept += 1
            if math.isnan(first):
                first = a
            elif a > growth_factor * first:
                grows = True
            if not a <= amp:  # np.fmax: a NaN running maximum takes a
                amp = a
        if grows:
            code = GROWING
            if stop_growing:
                done = min(j + 2, n)
                break
    outcome[i] = code
    x_final[i] = x
    v_final[i] = v
    n_done[i] = done
    n_rev[i] = rev
    max_amp[i] = amp


@_jit
def run_cells(start, stop, m, b, fc, tau, kp, x0, v0, xd, umax, fs, kd, whole, offset, q, n_total,
              growth_factor, stop_growing, outcome, t_rest, x_final, v_final, n_done, n_rev, max_amp, xs, vs,
              record, amps):
    """Simulate cells ``start..stop-1`` (flat parameter columns; results written into the output arrays).

    ``amps`` (cells x K, NaN-filled; K = 0 for none) receives each cell's first K half-cycle amplitudes
    ``|x - x_d|`` at zero velocity, the initial one first when ``v0 = 0``.
    """
    ring = np.zeros(int(whole[start:stop].max()) + 2 if stop > start else 2)
    for i in range(start, stop):
        _cell(i, m, b, fc, tau, kp, x0, v0, xd, umax, fs, kd, whole, offset, q, n_total, growth_factor,
              stop_growing, outcome, t_rest, x_final, v_final, n_done, n_rev, max_amp, xs, vs, record, ring, amps)
