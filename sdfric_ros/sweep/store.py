"""The sweep's Zarr store: an ``xarray.Dataset`` chunked like the blocks, written block by block, resumable.

Layout (``xarray.open_zarr(DIR)``): dimensions = the spec's axes (coordinates = their values) plus
``outcome``, ``quantile`` and ``envelope_class``; variables :data:`~sdfric_ros.sweep.blocks.FIELDS` and
``finished`` (1 where a cell's block has been written); attrs ``spec`` (the canonical spec, JSON),
``spec_digest``, ``disk``, ``package``, ``version``, ``chunks``.

:func:`prepare` writes the metadata once (or checks that an existing store holds the same spec);
:func:`write_block` writes one block's region -- whole chunks, so blocks written concurrently by different
workers never share a chunk -- data first, then its ``finished`` flags, so a block interrupted half-way is
simply computed again.  :func:`finished_blocks` is what a rerun skips.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import metadata
from pathlib import Path

import numpy as np

from sdfric_ros.sweep.blocks import ENVELOPES, FIELDS, OUTCOMES, QUANTILES, BlockPlan
from sdfric_ros.sweep.spec import SpecError, SweepSpec

__all__ = ["prepare", "write_block", "finished_blocks", "open_result", "EXTRA_COORDS"]

EXTRA_COORDS = {"outcome": np.array(OUTCOMES, dtype=object), "quantile": np.array(QUANTILES),
                "envelope_class": np.array(ENVELOPES, dtype=object)}  # object: Zarr v3's variable-length strings
_DTYPES = {"p_rest": "float64", "outcome_count": "int32", "t_rest_mean": "float64", "t_rest_quantile": "float64",
           "envelope_count": "int32"}


def _version() -> str:
    try:
        return metadata.version("sdfric_ros")
    except metadata.PackageNotFoundError:
        return "unknown"


def _attrs(spec: SweepSpec, plan: BlockPlan) -> dict:
    d = spec.config.disk
    return {"spec": json.dumps(spec.canonical(), sort_keys=True), "spec_digest": spec.digest(),
            "disk": json.dumps({"inertia": d.inertia, "viscous_damping": d.viscous_damping,
                                "coulomb_friction": d.coulomb_friction, "static_friction": d.static_friction}),
            "config": spec.config.source, "package": "sdfric_ros", "version": _version(),
            "chunks": list(plan.chunks), "dims": list(spec.dims)}


def prepare(path: str | Path, spec: SweepSpec, plan: BlockPlan) -> bool:
    """Create the store's metadata, or check that ``path`` holds this spec's store; True if it existed."""
    import dask.array as da
    import xarray as xr
    import zarr
    path = Path(path)
    if path.exists():
        try:
            group = zarr.open_group(str(path), mode="r")
            digest = group.attrs.get("spec_digest")
        except Exception:  # noqa: BLE001 -- anything unreadable is not our store
            digest = None
        if digest is None:
            raise SpecError(f"--out {str(path)!r} exists and is not a sweep store: give a new directory")
        if digest != spec.digest():
            raise SpecError(f"--out {str(path)!r} holds another sweep (spec {digest}, this one {spec.digest()}): "
                            "give a new directory, or delete it to start over")
        return True
    coords = {a.name: a.array for a in spec.axes} | EXTRA_COORDS
    variables = {}
    for name, extra in FIELDS.items():
        dims = spec.dims + ((extra,) if extra else ())
        shape = spec.shape + ((len(EXTRA_COORDS[extra]),) if extra else ())
        chunks = plan.chunks + ((shape[-1],) if extra else ())
        fill = np.nan if _DTYPES[name].startswith("float") else 0
        variables[name] = (dims, da.full(shape, fill, dtype=_DTYPES[name], chunks=chunks))
    variables["finished"] = (spec.dims, da.zeros(spec.shape, dtype="uint8", chunks=plan.chunks))
    dataset = xr.Dataset(variables, coords=coords, attrs=_attrs(spec, plan))
    try:
        dataset.to_zarr(str(path), mode="w-", compute=False, consolidated=False)
    except OSError as exc:
        raise SpecError(f"--out {str(path)!r} cannot be written: {exc.strerror or exc}") from None
    return False


@lru_cache(maxsize=8)
def _arrays(path: str, plan: BlockPlan) -> dict:
    """The store's arrays opened once per process (a worker writes many blocks; metadata is read once)."""
    import zarr
    group = zarr.open_group(path, mode="r+")
    return {name: group[name] for name in (*FIELDS, "finished")}


def write_block(path: str | Path, plan: BlockPlan, block: int, values: dict[str, np.ndarray]) -> None:
    """Write one block's result variables into their region, then mark the block finished."""
    arrays = _arrays(str(path), plan)  # a store made anew at the same path has another plan or is the same
    region = plan.region(block)
    for name in FIELDS:
        arrays[name][region] = values[name]
    arrays["finished"][region] = np.ones(tuple(r.stop - r.start for r in region), dtype="uint8")


def finished_blocks(path: str | Path, plan: BlockPlan) -> set[int]:
    """The blocks whose every cell is marked finished."""
    import zarr
    done = np.asarray(zarr.open_group(str(path), mode="r")["finished"][...])
    return {b for b in plan.blocks() if done[plan.region(b)].all()}


def open_result(path: str | Path):
    """The sweep store as an ``xarray.Dataset`` (a :class:`SpecError` if ``path`` is not one)."""
    import xarray as xr
    path = Path(path)
    if not path.is_dir():
        raise SpecError(f"--from {str(path)!r} is not a sweep store (no such directory)")
    try:
        dataset = xr.open_zarr(str(path), consolidated=False)
    except Exception as exc:  # noqa: BLE001
        raise SpecError(f"--from {str(path)!r} is not a readable sweep store: {type(exc).__name__}") from None
    if "spec_digest" not in dataset.attrs or "p_rest" not in dataset:
        raise SpecError(f"--from {str(path)!r} is a Zarr store but not a sweep's (no spec_digest, no p_rest)")
    return dataset
