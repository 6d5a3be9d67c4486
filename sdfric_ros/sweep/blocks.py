"""A sweep cut into blocks (the Dask tasks and the Zarr chunks), and one block computed.

A block is a rectangular region of the grid holding about ``block_intervals`` sampling intervals (cells x
draws x samples), so that Dask's per-task overhead (0.2-1 ms) is below 2 % of a block's work; the last axes
are kept whole where they fit.  :func:`compute_block` draws the block's random variables from
``numpy.random.default_rng([seed, block])`` -- the same numbers whichever worker runs it, however often --
runs the exact batch simulator on every (cell, draw) and reduces over the draws.

Per cell (:data:`FIELDS`): ``p_rest``; ``outcome_count`` per outcome (:data:`OUTCOMES`); ``t_rest_mean`` and
``t_rest_quantile`` (:data:`QUANTILES`) over the draws at rest; ``envelope_count`` per class
(:data:`ENVELOPES`), each draw classified from its first :data:`KEPT_AMPLITUDES` half-cycle amplitudes by
the least-squares map ``A_{k+1} = r A_k - c`` and :func:`~sdfric_ros.core.halfcycle_fit.point_class`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdfric_ros.core.batch import GROWING, REST, UNDECIDED, simulate_batch
from sdfric_ros.core.halfcycle_fit import LINEAR_BAND
from sdfric_ros.sweep.spec import SweepSpec

__all__ = ["OUTCOMES", "QUANTILES", "ENVELOPES", "KEPT_AMPLITUDES", "FIELDS", "BlockPlan", "plan_blocks",
           "cell_parameters", "compute_block", "envelope_classes"]

OUTCOMES = ("rest", "growing", "undecided")
QUANTILES = (0.05, 0.5, 0.95)
ENVELOPES = ("concave", "linear", "convex", "growing", "too_few_cycles", "undecided")
KEPT_AMPLITUDES = 8
#: The per-cell result variables and their extra dimension (None: one value per cell).
FIELDS = {"p_rest": None, "outcome_count": "outcome", "t_rest_mean": None, "t_rest_quantile": "quantile",
          "envelope_count": "envelope_class"}


@dataclass(frozen=True)
class BlockPlan:
    """The grid's ``shape`` cut into ``chunks`` (block shape): blocks in C order over the block grid."""

    shape: tuple[int, ...]
    chunks: tuple[int, ...]

    @property
    def grid(self) -> tuple[int, ...]:
        return tuple(-(-n // c) for n, c in zip(self.shape, self.chunks))

    @property
    def n_blocks(self) -> int:
        return math.prod(self.grid)

    def region(self, block: int) -> tuple[slice, ...]:
        """The grid slices of block number ``block``."""
        index = np.unravel_index(block, self.grid)
        return tuple(slice(i * c, min((i + 1) * c, n)) for i, c, n in zip(index, self.chunks, self.shape))

    def blocks(self) -> range:
        return range(self.n_blocks)


def plan_blocks(spec: SweepSpec) -> BlockPlan:
    """Blocks of about ``spec.block_intervals`` sampling intervals each (the shortest sample period's count)."""
    taus = [min(a.values) for a in spec.axes if a.name == "sample_period"]
    taus += [r.a if r.distribution != "normal" else max(r.a - 3 * r.b, 1e-7) for r in spec.random
             if r.name == "sample_period"]
    tau = min(taus) if taus else spec.nominal["sample_period"]
    per_cell = spec.draws * (math.floor(spec.duration / tau + 1e-9) + 1)
    budget = max(1, int(spec.block_intervals // per_cell))
    chunks: list[int] = []
    for n in reversed(spec.shape):  # the last axes whole while they fit
        take = max(1, min(n, budget))
        chunks.insert(0, take)
        budget = max(1, budget // take)
    return BlockPlan(spec.shape, tuple(chunks))


def cell_parameters(spec: SweepSpec, plan: BlockPlan, block: int) -> dict[str, np.ndarray]:
    """Every parameter of the block's (cell, draw) pairs: arrays broadcastable to ``(cells, draws)``."""
    region = plan.region(block)
    values = [np.asarray(a.values)[r] for a, r in zip(spec.axes, region)]
    mesh = np.meshgrid(*values, indexing="ij")
    cells = mesh[0].size
    params: dict[str, np.ndarray] = {k: np.asarray(v, dtype=float) for k, v in spec.nominal.items()}
    for axis, grid in zip(spec.axes, mesh):
        params[axis.name] = grid.reshape(cells, 1)
    rng = np.random.default_rng([spec.seed, block])
    for variable in spec.random:
        params[variable.name] = variable.draw(rng, (cells, spec.draws))
    if "delay_ratio" in params:
        params["input_delay"] = params.pop("delay_ratio") * params["sample_period"]
    ratio = params.pop("stiction_ratio")
    if "static_friction" not in params:
        params["static_friction"] = params["coulomb_friction"] * ratio
    return params


def compute_block(spec: SweepSpec, plan: BlockPlan, block: int) -> dict[str, np.ndarray]:
    """The result variables (:data:`FIELDS`) of one block, shaped like its region (plus the extra dimension)."""
    region = plan.region(block)
    shape = tuple(r.stop - r.start for r in region)
    p = cell_parameters(spec, plan, block)
    cells = math.prod(shape)
    full = (cells, spec.draws)
    res = simulate_batch(p["inertia"], p["viscous_damping"], p["coulomb_friction"], p["sample_period"], p["kp"],
                         p["initial_position"], p["initial_velocity"], duration=spec.duration,
                         setpoint=p["setpoint"], max_effort=p["max_effort"], static_friction=p["static_friction"],
                         kd=p["kd"], input_delay=p["input_delay"], position_quantum=p["position_quantum"],
                         amplitudes=KEPT_AMPLITUDES, threads=1)  # Dask runs the blocks in parallel
    outcome = np.broadcast_to(res.outcome, full)
    count = np.stack([(outcome == code).sum(axis=1) for code in (REST, GROWING, UNDECIDED)], axis=1)
    t_rest = np.broadcast_to(res.t_rest, full)
    rested = count[:, 0] > 0
    mean = np.full(cells, np.nan)
    quantiles = np.full((cells, len(QUANTILES)), np.nan)
    if rested.any():
        mean[rested] = np.nanmean(t_rest[rested], axis=1)
        quantiles[rested] = np.nanquantile(t_rest[rested], QUANTILES, axis=1).T
    classes = envelope_classes(np.broadcast_to(res.amplitudes, full + (KEPT_AMPLITUDES,)), outcome)
    envelope = np.stack([(classes == k).sum(axis=1) for k in range(len(ENVELOPES))], axis=1)
    return {"p_rest": (count[:, 0] / spec.draws).reshape(shape),
            "outcome_count": count.astype(np.int32).reshape(shape + (len(OUTCOMES),)),
            "t_rest_mean": mean.reshape(shape),
            "t_rest_quantile": quantiles.reshape(shape + (len(QUANTILES),)),
            "envelope_count": envelope.astype(np.int32).reshape(shape + (len(ENVELOPES),))}


def envelope_classes(amplitudes: np.ndarray, outcome: np.ndarray) -> np.ndarray:
    """Index into :data:`ENVELOPES` per run, from its first half-cycle amplitudes (NaN-padded, last axis).

    The least-squares ``A_{k+1} = r A_k - c`` over consecutive pairs, then the class of ``q = (1 - r) A_0 / c``
    as :func:`~sdfric_ros.core.halfcycle_fit.point_class` draws it; fewer than three amplitudes is
    ``too_few_cycles``, a growing outcome ``growing``.

    >>> a = np.array([[0.4, 0.36, 0.32, 0.28], [0.4, 0.2, 0.1, np.nan], [0.4, np.nan, np.nan, np.nan]])
    >>> [ENVELOPES[k] for k in envelope_classes(a, np.array([0, 0, 0]))]
    ['linear', 'convex', 'too_few_cycles']
    """
    a = np.asarray(amplitudes, dtype=float)
    x, y = a[..., :-1], a[..., 1:]
    pair = ~np.isnan(x) & ~np.isnan(y)
    n = pair.sum(axis=-1)
    x0, y0 = np.where(pair, x, 0.0), np.where(pair, y, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        mx, my = x0.sum(axis=-1) / n, y0.sum(axis=-1) / n
        dx, dy = np.where(pair, x - mx[..., None], 0.0), np.where(pair, y - my[..., None], 0.0)
        r = (dx * dy).sum(axis=-1) / (dx * dx).sum(axis=-1)
        c = r * mx - my
        q = (1.0 - r) * a[..., 0] / c
    out = np.full(n.shape, ENVELOPES.index("undecided"), dtype=np.int8)
    fit = (n >= 2) & np.isfinite(r)
    positive = fit & (c > 0.0) & np.isfinite(q)
    out[fit & ~(c > 0.0)] = np.where(r[fit & ~(c > 0.0)] >= 1.0, ENVELOPES.index("growing"),
                                     ENVELOPES.index("convex"))
    for name, chosen in (("growing", q < -1.0), ("concave", (q >= -1.0) & (q < -LINEAR_BAND)),
                         ("linear", (q >= -LINEAR_BAND) & (q <= LINEAR_BAND)), ("convex", q > LINEAR_BAND)):
        out[positive & chosen] = ENVELOPES.index(name)
    out[n < 2] = ENVELOPES.index("too_few_cycles")
    out[np.asarray(outcome) == GROWING] = ENVELOPES.index("growing")
    return out
