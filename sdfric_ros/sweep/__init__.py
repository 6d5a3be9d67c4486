"""Studies beyond one machine: robust-stability and basin sweeps on Dask, written to Zarr.

``spec`` (the YAML format, validated), ``blocks`` (the grid cut into tasks; one block computed with the
exact batch simulator), ``store`` (the Zarr/xarray layout, region writes, resume), ``engine`` (Dask:
LocalCluster or an existing scheduler).  ``sdfric sweep`` is the command (cli/sweep.py); the robust chart
reads the store (charts/robust.py).  dask, distributed, xarray and zarr are imported only when used.
"""

from sdfric_ros.core.errors import RuntimeFailure
from sdfric_ros.sweep.blocks import BlockPlan, compute_block, plan_blocks
from sdfric_ros.sweep.spec import SpecError, SweepSpec, load_spec, spec_from_mapping

__all__ = ["SpecError", "SweepSpec", "load_spec", "spec_from_mapping", "BlockPlan", "plan_blocks", "compute_block",
           "require_dependencies"]


def require_dependencies() -> None:
    """dask.distributed, xarray and zarr importable, or one line naming how to install them (a RuntimeFailure):
    they have no rosdep keys, so a ROS 2 install may lack them."""
    missing = []
    for module in ("distributed", "xarray", "zarr"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module)
    if missing:
        raise RuntimeFailure(f"sweeps need {', '.join(missing)} (not installed): pip install "
                             "'dask[distributed]' xarray zarr (make venv installs the pinned versions)")
