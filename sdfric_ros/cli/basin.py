"""``sdfric chart --kind basin``: the basin of attraction at one (tau, kp) point and its rest boundary.

:func:`add_basin_options` adds ``--tau --kp --x0-max --v0-max`` to the chart parser; :func:`run_basin`
draws :func:`sdfric_ros.charts.basin.chart_basin` and writes the boundary CSV.  Errors are
:class:`~sdfric_ros.core.errors.InputError` s (exit 2, one line).
"""

from __future__ import annotations

import argparse

from sdfric_ros.cli.common import config_from_args, figure_size, print_chart, real
from sdfric_ros.core.errors import UsageError
from sdfric_ros.core.progress import Progress

__all__ = ["add_basin_options", "run_basin"]


def add_basin_options(p: argparse.ArgumentParser) -> None:
    """The options of ``--kind basin`` (the grid, duration, config, out, csv and loop options are the chart's)."""
    p.add_argument("--tau", type=real("tau", "sample_period"), help="basin: sampling period [s] (required)")
    p.add_argument("--kp", type=real("kp", "kp"), help="basin: proportional gain [N m/rad] (required)")
    p.add_argument("--x0-max", type=real("x0-max", low=0.0, low_open=True, high=1e6),
                   help="basin: initial angles x_d +- X [rad] (default 2 x0_cr of Eq. 23)")
    p.add_argument("--v0-max", type=real("v0-max", low=0.0, low_open=True, high=1e6),
                   help="basin: initial velocities +- V [rad/s] (default 2 x0_cr omega_n, Eq. 19)")


def run_basin(args: argparse.Namespace) -> int:
    """``sdfric chart --kind basin --tau S --kp K``: the figure, the notes, with ``--csv`` the boundary."""
    from sdfric_ros.charts.basin import chart_basin
    from sdfric_ros.charts.figure import check_output
    if args.tau is None or args.kp is None:
        raise UsageError("--kind basin needs --tau S and --kp K")
    width, height = figure_size(args)
    out = check_output(args.out or "chart_basin.png")
    if args.csv:
        check_output(args.csv, "--csv", formats=None)
    config = config_from_args(args)
    with Progress("chart basin") as bar:
        chart = chart_basin(config, args.tau, args.kp, grid=args.grid, duration=args.duration,
                            x0_max=args.x0_max, v0_max=args.v0_max, width=width, height=height, progress=bar)
    print_chart(chart, out, args.csv, width, height)
    return 0
