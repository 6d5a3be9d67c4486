"""Studies beyond one machine: robust-stability and basin sweeps on Dask, written to Zarr.

``spec`` (the YAML format, validated), ``blocks`` (the grid cut into tasks; one block computed with the
exact batch simulator), ``store`` (the Zarr/xarray layout, region writes, resume), ``engine`` (Dask:
LocalCluster or an existing scheduler).  ``sdfric sweep`` is the command (cli/sweep.py); the robust chart
reads the store (charts/robust.py).  dask, distributed, xarray and zarr are imported only when used.
"""

from sdfric_ros.sweep.blocks import BlockPlan, compute_block, plan_blocks
from sdfric_ros.sweep.spec import SpecError, SweepSpec, load_spec, spec_from_mapping

__all__ = ["SpecError", "SweepSpec", "load_spec", "spec_from_mapping", "BlockPlan", "plan_blocks", "compute_block"]
