"""The numpy reference kernel of :func:`~sdfric_ros.core.batch.simulate_batch` (``kernel="numpy"``).

Every active cell advances one sampling interval per numpy call (:mod:`sdfric_ros.core.batch_kernel`'s
masked closed form); a cell leaves the active set (compacted) when it is at rest for
ever, its duration is used up, or -- with ``stop_growing`` -- once it grows.  The compiled kernel
(:mod:`sdfric_ros.core.batch_compiled`) is the default; this one is what it is tested against.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable

import numpy as np

from sdfric_ros.core.batch_kernel import coefficients, propagate_batch
from sdfric_ros.core.contracts import Outcome
from sdfric_ros.core.parameters import delay_split_arrays
from sdfric_ros.core.simulator import DIVERGED

if TYPE_CHECKING:
    from sdfric_ros.core.batch import _Results

__all__ = ["run_numpy"]

REST, GROWING = Outcome.REST.code, Outcome.GROWING.code


def _quantize(x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``q floor(x/q + 1/2)`` where q > 0, x where q = 0 (:meth:`ControlParameters.measure`)."""
    positive = q > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(positive, q * np.floor(x / np.where(positive, q, 1.0) + 0.5), x)


class _ActiveCells:
    """The cells still integrated: their state and parameter columns, compacted as cells finish.

    With an input delay, ``hist`` holds each cell's last commands in a ring (column ``j % width`` is
    sample j's; every active cell is at the same sample j), 0 before the first one.
    """

    def __init__(self, columns: dict[str, np.ndarray], n_total: np.ndarray) -> None:
        x, v, xd = columns["x"], columns["v"], columns["xd"]
        first = np.where(v == 0.0, np.abs(x - xd), np.nan)  # the first half-cycle amplitude, if known
        self.index = np.arange(x.size)
        self.x, self.v = x.copy(), v.copy()
        self.stiction = bool(np.any(columns["fs"] != columns["fc"]))
        self.pd = bool(np.any(columns["kd"] != 0.0))
        self.quantized = bool(np.any(columns["q"] != 0.0))
        self.delayed = bool(np.any(columns["delay"] > 0.0))
        floats = {key: columns[key] for key in ("m", "b", "fc", "tau", "kp", "xd", "umax", "fs")}
        floats.update(first=first, amp=first.copy(), tz=np.zeros(x.size))
        ints = {"n": n_total, "rev": np.zeros(x.size, dtype=np.int64)}
        if self.pd:
            floats.update(kd=columns["kd"], prev=np.zeros(x.size), moved=np.zeros(x.size))
        if self.quantized:
            floats["q"] = columns["q"]
        self.hist = np.zeros((x.size, 0))
        if self.delayed:
            tau = columns["tau"]
            whole, offset = delay_split_arrays(columns["delay"], tau)
            floats["offset"] = offset
            ints["nd"] = whole
            self.hist = np.zeros((x.size, int(whole.max()) + 2))
            for name, dt in (("off", offset), ("rest", tau - offset)):
                for key, value in zip(("e1", "e2", "ex"), coefficients(dt, columns["m"], columns["b"])):
                    floats[f"{key}_{name}"] = value
        else:  # one interval of tau per step: its coefficients once
            for key, value in zip(("e1", "e2", "ex"), coefficients(columns["tau"], columns["m"], columns["b"])):
                floats[f"{key}_tau"] = value
        self.col = {k: np.array(a, dtype=float) for k, a in floats.items()}  # own copies, updated in place
        self.col.update({k: np.array(a, dtype=np.int64) for k, a in ints.items()})
        self.viscous = self._viscous()

    def coef(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.col[f"e1_{name}"], self.col[f"e2_{name}"], self.col[f"ex_{name}"]

    @property
    def size(self) -> int:
        return int(self.index.size)

    def _viscous(self) -> np.ndarray | bool:
        """b > 0 per cell, or one bool when all cells agree (saves a np.where per step)."""
        mask = self.col["b"] > 0.0
        return True if mask.all() else (False if not mask.any() else mask)

    def keep(self, keep: np.ndarray) -> None:
        self.index, self.x, self.v = self.index[keep], self.x[keep], self.v[keep]
        self.col = {k: val[keep] for k, val in self.col.items()}
        if self.delayed:
            self.hist = self.hist[keep]
        self.viscous = self._viscous() if self.size else True

    def torques(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """The delayed torques of interval j: ``c_{j-n-1}`` before ``t_j + offset``, ``c_{j-n}`` after."""
        width = self.hist.shape[1]
        nd = self.col["nd"]
        base = np.arange(0, self.size * width, width)  # the start of each cell's row in the flat ring
        flat = self.hist.ravel()
        # before the first command acts these are columns not written yet: the ring's initial zeros (width > nd + 1)
        return flat.take(base + (j - nd - 1) % width), flat.take(base + (j - nd) % width)

    def settled(self, j: int, rows: np.ndarray) -> np.ndarray:
        """Every command still to act within +-fS (for the cells ``rows``)."""
        width = self.hist.shape[1]
        age = (j - np.arange(width)) % width  # how many samples ago each column was written
        acting = age[None, :] <= (self.col["nd"][rows] + (self.col["offset"][rows] > 0.0))[:, None]
        return np.all((np.abs(self.hist[rows]) <= self.col["fs"][rows, None]) | ~acting, axis=1)


def _finish_at_sample(cells: _ActiveCells, out: _Results, u: np.ndarray, j: int) -> np.ndarray:
    """Cells at rest for ever (stuck with every torque to come within +-fS) or at their last sample leave;
    returns their u removed."""
    rest = (cells.v == 0.0) & (np.abs(u) <= cells.col["fs"])
    if cells.pd:
        rest &= cells.col["moved"] == 0.0
    if cells.delayed and rest.any():
        candidates = np.flatnonzero(rest)
        rest[candidates] = cells.settled(j, candidates)
    finished = rest | (j >= cells.col["n"] - 1)
    if not finished.any():
        return u
    at_rest = cells.index[rest]
    out.outcome[at_rest] = REST
    out.t_rest[at_rest] = cells.col["tz"][rest]
    if out.xs is not None:
        out.record_rest(cells, rest, j)
    out.store(cells, finished, j + 1)
    keep = ~finished
    cells.keep(keep)
    return u[keep]


def _step(cells: _ActiveCells, out: _Results, u: np.ndarray, j: int, growth_factor: float,
          stop_growing: bool) -> None:
    """One sampling interval of every active cell; zero-velocity events update amplitudes and growth."""
    col = cells.col
    fs = col["fs"] if cells.stiction else None
    if not cells.delayed:
        cells.x, cells.v, event, t_ev, x_ev = propagate_batch(cells.x, cells.v, u, col["tau"], col["m"], col["b"],
                                                              col["fc"], cells.viscous, fs, cells.coef("tau"))
        segments = [(event, t_ev, x_ev)]
    else:
        before, after = cells.torques(j)
        offset = col["offset"]
        x1, v1, ev1, t1, xe1 = propagate_batch(cells.x, cells.v, before, offset, col["m"], col["b"], col["fc"],
                                               cells.viscous, fs, cells.coef("off"))
        cells.x, cells.v, ev2, t2, xe2 = propagate_batch(x1, v1, after, col["tau"] - offset, col["m"], col["b"],
                                                         col["fc"], cells.viscous, fs, cells.coef("rest"))
        segments = [(ev1, t1, xe1), (ev2, t2 + offset, xe2)]
    diverged = ~((np.abs(cells.x) <= DIVERGED) & (np.abs(cells.v) <= DIVERGED))  # NaN included
    if diverged.any():  # as the scalar simulator: growing, integration stops before the values overflow
        out.outcome[cells.index[diverged]] = GROWING
        out.store(cells, diverged, j + 1)  # as the scalar simulator counts them: the diverged state is not one
        keep = ~diverged
        cells.keep(keep)
        segments = [(e[keep], t[keep], xe[keep]) for e, t, xe in segments]
        col = cells.col
    grows = np.zeros(cells.size, dtype=bool)
    for event, t_ev, x_ev in segments:
        hit = np.flatnonzero(event)
        if not hit.size:
            continue
        amp = np.abs(x_ev[hit] - col["xd"][hit])
        col["tz"][hit] = j * col["tau"][hit] + t_ev[hit]
        col["rev"][hit] += event[hit] == 1
        ref = col["first"][hit]
        unset = np.isnan(ref)
        col["first"][hit[unset]] = amp[unset]
        col["amp"][hit] = np.fmax(col["amp"][hit], amp)
        grows[hit[~unset & (amp > growth_factor * ref)]] = True
    if not grows.any():
        return
    out.outcome[cells.index[grows]] = GROWING
    if stop_growing:
        out.store(cells, grows, j + 2)
        cells.keep(~grows)


def run_numpy(columns: dict[str, np.ndarray], n_total: np.ndarray, n_max: int, out: _Results,
              growth_factor: float, stop_growing: bool, record: bool,
              progress: Callable[[float], None] | None) -> None:
    """Every cell of :func:`~sdfric_ros.core.batch.simulate_batch` by the numpy kernel, one sample at a time.

    Parameters
    ----------
    columns : dict of str to numpy.ndarray
        The validated, flattened parameter columns of ``simulate_batch`` (``m, b, fc, tau, kp, x, v, xd,
        umax, fs, kd, delay, q``).
    n_total : numpy.ndarray
        Sampling instants per cell.
    n_max : int
        ``n_total.max()``.
    out : _Results
        The result arrays, filled as cells leave the active set.
    growth_factor, stop_growing, record, progress
        As in :func:`~sdfric_ros.core.batch.simulate_batch`.
    """
    cells = _ActiveCells(columns, n_total)
    clamp = bool(np.isfinite(columns["umax"]).any())
    step_report = max(1, n_max // 100)
    j = 0
    while cells.size and j < n_max:
        col = cells.col
        seen = cells.x if not cells.quantized else _quantize(cells.x, col["q"])
        u = -col["kp"] * (seen - col["xd"])
        if cells.pd:
            if j > 0:  # x^_{-1} = x^_0: no derivative term at the first sample
                u = u - col["kd"] * (seen - col["prev"]) / col["tau"]
            col["moved"][:] = ((seen != col["prev"]) & (col["kd"] != 0.0)) if j > 0 else 0.0  # per cell, as scalar
            col["prev"][:] = seen
        if clamp:
            u = np.clip(u, -col["umax"], col["umax"])
        if cells.delayed:
            cells.hist[:, j % cells.hist.shape[1]] = u
        if record:
            out.record(cells, j)
        u = _finish_at_sample(cells, out, u, j)
        if not cells.size:
            break
        _step(cells, out, u, j, growth_factor, stop_growing)
        j += 1
        if progress is not None and j % step_report == 0:
            progress(min(1.0, j / n_max))
    if cells.size:  # n_max reached (only with duration 0 corner cases)
        out.store(cells, np.ones(cells.size, bool), j)
    if progress is not None:
        progress(1.0)
