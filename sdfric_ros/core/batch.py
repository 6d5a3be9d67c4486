"""The exact stick-slip simulator vectorised with numpy over many parameter sets at once.

Same closed-form logic as :func:`sdfric_ros.core.simulator.propagate` -- slip in
closed form, closed-form velocity-reversal time, stick while ``|u| <= fC``,
restart in ``sgn(u)`` -- written with masks instead of branches, so that a
whole (tau, kp) grid advances by one sampling interval per numpy call.  Cells
have their own sampling period; sample ``j`` of every active cell is computed in
the same sweep, and a cell leaves the active set when it is at rest for ever
(stuck with ``|u| <= fC`` at a sampling instant), when its duration is used up,
or -- with ``stop_growing`` -- once it is known to grow.  ``b = 0`` (parabolic
slip) is supported, also mixed with ``b > 0`` cells.

That vectorised numpy form is the checked reference (``kernel="numpy"``); by default each cell runs
through the compiled kernel of :mod:`sdfric_ros.core.batch_compiled` (numba), which repeats the scalar
simulator's arithmetic operation for operation: its trajectories are the scalar ones bit for bit, and the
numpy reference agrees with both to rounding (the tests check 1e-12 on random cells).

Outcome of a cell (:class:`~sdfric_ros.core.contracts.Outcome` codes :data:`REST`, :data:`GROWING`,
:data:`UNDECIDED`):

* ``REST``: stuck with ``|u| <= fC`` at a sampling instant -- nothing changes any more;
* ``GROWING``: a half-cycle amplitude (the distance from the setpoint at a
  velocity-zero instant) exceeds ``growth_factor`` times the first one (``|x0 -
  x_d|`` when ``v0 = 0``), the criterion of :func:`sdfric_ros.core.simulator.classify_outcome`;
* ``UNDECIDED``: still moving at the end of the duration, not growing.

Examples
--------
>>> import numpy as np
>>> res = simulate_batch(7.58e-5, 1e-4, 1.05e-2, sample_period=[2e-3, 1.25e-3], kp=[0.5, 0.75],
...                      x0=0.4, duration=5.0)
>>> [str(o) for o in res.outcomes()], np.round(res.t_rest[:1], 3)
(['rest', 'growing'], array([1.319]))
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np
from numpy.typing import ArrayLike

from sdfric_ros.core.contracts import Outcome
from sdfric_ros.core.errors import ParameterError, RuntimeFailure
from sdfric_ros.core.parameters import check_real

if TYPE_CHECKING:
    from sdfric_ros.core.batch_numpy import _ActiveCells

__all__ = ["REST", "GROWING", "UNDECIDED", "BATCH_OUTCOMES", "MAX_CELL_SAMPLES", "KERNELS", "BatchResult", "coefficients", "slip",
           "time_to_zero_velocity",
           "propagate_batch", "n_samples_for", "simulate_batch"]

#: Outcome codes of :attr:`BatchResult.outcome` (:attr:`Outcome.code`).
REST, GROWING, UNDECIDED = Outcome.REST.code, Outcome.GROWING.code, Outcome.UNDECIDED.code
#: The outcomes a batch cell can have, in code order.
BATCH_OUTCOMES = (Outcome.REST, Outcome.GROWING, Outcome.UNDECIDED)
#: At most this many sampling intervals (cells x samples) per :func:`simulate_batch` call.
MAX_CELL_SAMPLES = 2e10
#: The kernels :func:`simulate_batch` can run: the compiled one (default) and the numpy reference.
KERNELS = ("compiled", "numpy")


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
    amplitudes : ndarray or None
        With ``amplitudes=K``: the first K half-cycle amplitudes ``|x - x_d|`` at zero velocity (the
        initial one first when ``v0 = 0``), shape ``(cells..., K)``, NaN where a cell had fewer.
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
    amplitudes: np.ndarray | None = None

    def fraction(self, code: int) -> float:
        """Fraction of cells with one outcome.

        Parameters
        ----------
        code : int
            The outcome's code (:attr:`Outcome.code`, e.g. ``Outcome.REST.code``).

        Returns
        -------
        float
            In [0, 1].
        """
        return float(np.mean(self.outcome == code))

    def outcomes(self) -> list[Outcome]:
        """The outcome of every cell.

        Returns
        -------
        list of Outcome
            Flattened, C order.
        """
        return [Outcome.from_code(k) for k in self.outcome.ravel().tolist()]


from sdfric_ros.core.batch_kernel import (coefficients, propagate_batch, slip,  # noqa: E402,F401
                                         time_to_zero_velocity)


def n_samples_for(duration: float, sample_period: np.ndarray) -> np.ndarray:
    """Sampling instants in ``[0, duration]`` per cell, counted as :func:`sdfric_ros.core.simulator.n_samples_for` does.

    Parameters
    ----------
    duration : float
        Simulated time [s].
    sample_period : numpy.ndarray
        tau per cell [s].

    Returns
    -------
    numpy.ndarray
        int64, one count per cell.
    """
    return np.floor(duration / sample_period + 1e-9).astype(np.int64) + 1


def simulate_batch(inertia: ArrayLike, viscous_damping: ArrayLike, coulomb_friction: ArrayLike,
                   sample_period: ArrayLike, kp: ArrayLike, x0: ArrayLike, v0: ArrayLike = 0.0, *,
                   duration: float, setpoint: ArrayLike = 0.0, max_effort: ArrayLike = math.inf,
                   static_friction: ArrayLike | None = None, kd: ArrayLike = 0.0, input_delay: ArrayLike = 0.0,
                   position_quantum: ArrayLike = 0.0,
                   growth_factor: float = 1.02, stop_growing: bool = True, record: bool = False,
                   progress: Callable[[float], None] | None = None, kernel: str = "compiled",
                   amplitudes: int = 0, threads: int | None = None) -> BatchResult:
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
        x_d [rad] and the torque clamp [N m] of the law ``u = clamp(-kp (x^ - x_d) - kd (x^ - x^_prev)/tau)``.
    static_friction : array_like, optional
        fS [N m] >= fC (None: fC): the breakaway torque at zero velocity.
    kd, input_delay, position_quantum : array_like
        The derivative gain [N m s/rad], the delay d [s] after which a command acts, the encoder quantum q
        [rad] of the position the controller sees (all 0: the paper's loop) -- as
        :class:`~sdfric_ros.core.parameters.ControlParameters`.
    growth_factor : float
        A half-cycle amplitude this many times the first one means ``GROWING``.
    stop_growing : bool
        Stop integrating a cell once it is known to grow (it saves most of the time
        on a chart; ``x_final`` is then the state at detection).
    record : bool
        Keep the sampled trajectories (memory: cells x longest run; for tests and small batches).
    progress : callable, optional
        Called with the fraction done (0..1), about every 1 % of the work; an exception it raises
        (a cancellation) stops the run.
    amplitudes : int
        Keep each cell's first this many half-cycle amplitudes (:attr:`BatchResult.amplitudes`; compiled
        kernel only).
    threads : int, optional
        Threads of the compiled kernel (default: the cores; 1 where another layer parallelises, as the
        sweep's Dask workers do).  The result is the same for any number.
    kernel : {"compiled", "numpy"}
        ``compiled`` (default): :mod:`sdfric_ros.core.batch_compiled`, each cell by the scalar simulator's
        arithmetic in machine code (bit for bit the scalar trajectories); ``numpy``: the vectorised
        reference of :mod:`sdfric_ros.core.batch_kernel` it is tested against (agrees to rounding).

    Returns
    -------
    BatchResult

    Raises
    ------
    ParameterError
        A parameter out of its range (the message names it and the first bad value).
    """
    duration = check_real("duration", duration, low=0.0)
    growth_factor = check_real("growth_factor", growth_factor, low=1.0)
    columns, shape = _broadcast_inputs(inertia, viscous_damping, coulomb_friction, sample_period, kp, x0, v0,
                                       setpoint, max_effort,
                                       coulomb_friction if static_friction is None else static_friction,
                                       kd, input_delay, position_quantum)
    n_cells = columns["m"].size
    n_total = n_samples_for(duration, columns["tau"]) if n_cells else np.zeros(0, np.int64)
    n_max = int(n_total.max()) if n_cells else 0
    work = float(np.sum(n_total, dtype=float))
    if work > MAX_CELL_SAMPLES:
        raise ParameterError(f"{n_cells} cells of duration = {duration:g} s are {work:.3g} sampling intervals: "
                             f"allowed at most {MAX_CELL_SAMPLES:.0e} per call (fewer cells, a shorter duration "
                             "or a longer sample period)")
    _check_kernel(kernel, amplitudes)
    out = _Results(n_cells, n_max, columns["x"], columns["v"], record)
    if kernel == "compiled":
        amps = np.full((n_cells, int(amplitudes)), np.nan)
        try:
            from sdfric_ros.core.batch_compiled import run_compiled
        except ImportError as exc:
            raise RuntimeFailure(f"the compiled batch kernel needs numba ({exc}): pip install numba, or the rosdep "
                                 "key python3-numba; kernel='numpy' runs without it") from None
        run_compiled(columns, n_total, out, growth_factor, stop_growing, record, progress, amps,
                     _threads(threads, n_cells))
        result = out.result(shape)
        result.amplitudes = amps.reshape(shape + (int(amplitudes),)) if amplitudes else None
        return result
    from sdfric_ros.core.batch_numpy import run_numpy
    run_numpy(columns, n_total, n_max, out, growth_factor, stop_growing, record, progress)
    return out.result(shape)


def _check_kernel(kernel: str, amplitudes: int) -> None:
    if kernel not in KERNELS:
        raise ParameterError(f"kernel = {kernel!r} is not one of {', '.join(KERNELS)}")
    if isinstance(amplitudes, bool) or not isinstance(amplitudes, (int, np.integer)) or not 0 <= amplitudes <= 1000:
        raise ParameterError(f"amplitudes = {amplitudes!r} is out of range: allowed an integer 0..1000")
    if amplitudes and kernel != "compiled":
        raise ParameterError(f"amplitudes = {amplitudes} needs kernel = 'compiled' (the numpy reference keeps none)")


def _threads(threads: int | None, n_cells: int) -> int:
    if threads is None:
        return max(1, min(os.cpu_count() or 1, n_cells // 64 or 1))  # small batches: one thread
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or not 1 <= threads <= 1024:
        raise ParameterError(f"threads = {threads!r} is out of range: allowed an integer 1..1024")
    return int(threads)


_INPUTS = ("m", "b", "fc", "tau", "kp", "x", "v", "xd", "umax", "fs", "kd", "delay", "q")
_CHECKS = (("inertia", "m", lambda a: a > 0), ("viscous_damping", "b", lambda a: a >= 0),
           ("coulomb_friction", "fc", lambda a: a >= 0), ("sample_period", "tau", lambda a: a > 0),
           ("kp", "kp", lambda a: a >= 0), ("max_effort", "umax", lambda a: a > 0),
           ("kd", "kd", lambda a: (a >= 0) & np.isfinite(a)), ("input_delay", "delay", lambda a: (a >= 0) & (a <= 10)),
           ("position_quantum", "q", lambda a: (a >= 0) & (a <= 1)))


def _broadcast_inputs(*values: ArrayLike) -> tuple[dict[str, np.ndarray], tuple[int, ...]]:
    """The inputs broadcast to one shape, flattened, validated (ParameterError names the first bad value)."""
    arrays = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in values])
    columns = {key: np.array(a, dtype=float).ravel() for key, a in zip(_INPUTS, arrays)}
    for name, key, rule in _CHECKS:
        arr = columns[key]
        ok = rule(arr) & ~np.isnan(arr)
        if not np.all(ok):
            raise ParameterError(f"{name} = {arr[~ok][0]:g} is out of range in simulate_batch")
    low = ~(columns["fs"] >= columns["fc"])
    if np.any(low):
        raise ParameterError(f"static_friction = {columns['fs'][low][0]:g} is below coulomb_friction = "
                             f"{columns['fc'][low][0]:g} in simulate_batch: allowed static_friction >= coulomb_friction")
    return columns, arrays[0].shape


class _Results:
    """The per-cell result arrays, filled as cells leave the active set."""

    def __init__(self, n_cells: int, n_max: int, x: np.ndarray, v: np.ndarray, record: bool) -> None:
        self.outcome = np.full(n_cells, UNDECIDED, dtype=np.int8)
        self.t_rest = np.full(n_cells, np.nan)
        self.x_final, self.v_final = x.copy(), v.copy()
        self.n_done = np.zeros(n_cells, dtype=np.int64)
        self.n_rev = np.zeros(n_cells, dtype=np.int64)
        self.max_amp = np.full(n_cells, np.nan)
        self.xs = np.full((n_cells, n_max), np.nan) if record else None
        self.vs = np.full((n_cells, n_max), np.nan) if record else None

    def record(self, cells: "_ActiveCells", j: int) -> None:
        self.xs[cells.index, j] = cells.x
        self.vs[cells.index, j] = cells.v

    def record_rest(self, cells: "_ActiveCells", rest: np.ndarray, j: int) -> None:
        """A cell at rest stays there: repeat its state up to its own last sample."""
        for i, xi, nn in zip(cells.index[rest].tolist(), cells.x[rest].tolist(), cells.col["n"][rest].tolist()):
            self.xs[i, j:nn] = xi
            self.vs[i, j:nn] = 0.0

    def store(self, cells: "_ActiveCells", mask: np.ndarray, n: int) -> None:
        """Copy the final state of the cells in ``mask`` (about to leave the active set)."""
        idx = cells.index[mask]
        self.x_final[idx] = cells.x[mask]
        self.v_final[idx] = cells.v[mask]
        self.n_done[idx] = np.minimum(n, cells.col["n"][mask])
        self.n_rev[idx] = cells.col["rev"][mask]
        self.max_amp[idx] = cells.col["amp"][mask]

    def result(self, shape: tuple[int, ...]) -> BatchResult:
        def shaped(a: np.ndarray | None, extra: tuple[int, ...] = ()) -> np.ndarray | None:
            return None if a is None else a.reshape(shape + extra)
        n_max = () if self.xs is None else (self.xs.shape[1],)
        return BatchResult(shaped(self.outcome), shaped(self.t_rest), shaped(self.x_final), shaped(self.v_final),
                           shaped(self.n_done), shaped(self.n_rev), shaped(self.max_amp),
                           shaped(self.xs, n_max), shaped(self.vs, n_max))
