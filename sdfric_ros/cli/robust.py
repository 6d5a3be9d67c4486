"""``sdfric chart --kind robust --from DIR.zarr``: P(rest) of a finished sweep over two of its axes."""

from __future__ import annotations

import argparse
import json

import numpy as np

from sdfric_ros.cli.common import figure_size, print_chart
from sdfric_ros.core.errors import UsageError

__all__ = ["add_robust_options", "run_robust"]


def add_robust_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--from", dest="store", metavar="DIR.zarr", help="robust: the sweep store (sdfric sweep --out)")


def run_robust(args: argparse.Namespace) -> int:
    from sdfric_ros.charts.figure import check_output
    from sdfric_ros.charts.robust import chart_robust, nominal_from_spec
    from sdfric_ros.sweep.store import open_result
    from sdfric_ros.sweep import require_dependencies
    if not args.store:
        raise UsageError("--kind robust needs --from DIR.zarr (a store written by sdfric sweep)")
    require_dependencies()
    width, height = figure_size(args)
    out = check_output(args.out or "chart_robust.png")
    if args.csv:
        check_output(args.csv, "--csv", formats=None)
    data = open_result(args.store)
    dims = list(data.attrs["dims"])
    wide = [d for d in dims if data.sizes[d] > 1]
    if len(wide) != 2:
        raise UsageError(f"--from {args.store!r} has {len(wide)} axes with more than one value ({', '.join(wide)}): "
                         "the robust chart draws exactly two")
    finished = np.asarray(data["finished"].values)
    if not finished.all():
        raise UsageError(f"--from {args.store!r} is unfinished ({int(finished.sum())} of {finished.size} cells "
                         "written): rerun the same sdfric sweep command to complete it")
    p_rest = data["p_rest"].squeeze([d for d in dims if d not in wide]).transpose(*wide).values
    canonical = json.loads(data.attrs["spec"])
    x, y = (np.asarray(data[d].values) for d in wide)
    chart = chart_robust(wide[0], x, wide[1], y, p_rest, nominal_from_spec(canonical), draws=canonical["draws"],
                         width=width, height=height)
    if args.csv and not chart.curves:
        raise UsageError("--csv: the robust chart has limit curves only over (sample_period, kp)")
    print_chart(chart, out, args.csv, width, height)
    share = float(np.mean(p_rest >= 0.99))
    print(f"P(rest) >= 99 % in {share:.1%} of the {p_rest.size} cells; >= 50 % in {float(np.mean(p_rest >= 0.5)):.1%}")
    return 0
