"""``sdfric chart`` and ``sdfric report``: the stability charts and the Markdown + HTML report.

matplotlib is imported only when a figure is drawn.  Errors are
:class:`~sdfric_ros.core.errors.InputError` s (exit 2, one line).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sdfric_ros.charts import KINDS
from sdfric_ros.cli.basin import add_basin_options, run_basin
from sdfric_ros.cli.robust import add_robust_options, run_robust
from sdfric_ros.cli.common import (add_loop_options, add_size_options, config_from_args, figure_size, int_in,
                                   print_chart, real)
from sdfric_ros.core.config import load_config
from sdfric_ros.core.errors import ConfigError
from sdfric_ros.core.progress import Progress

__all__ = ["register", "MAX_GRID"]

MAX_GRID = 2000


def run_chart(args: argparse.Namespace) -> int:
    from sdfric_ros.charts.figure import check_output
    from sdfric_ros.charts.stability import make_chart
    if args.kind == "basin":
        return run_basin(args)
    if args.kind == "robust":
        return run_robust(args)
    width, height = figure_size(args)
    out = check_output(args.out or f"chart_{args.kind}.png")
    if args.csv:
        check_output(args.csv, "--csv", formats=None)
    config = config_from_args(args)
    with Progress(f"chart {args.kind}") as bar:
        chart = make_chart(args.kind, config, sigma_over_x0=args.sigma_over_x0, grid=args.grid,
                           duration=args.duration, tau_max=args.tau_max, kp_max=args.kp_max,
                           width=width, height=height, progress=bar)
    print_chart(chart, out, args.csv, width, height)
    return 0


def run_report(args: argparse.Namespace) -> int:
    from sdfric_ros.charts.report import write_report
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {args.out!r} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {args.out!r} cannot be created: {exc.strerror or exc}") from None
    config = load_config(args.config)
    with Progress("report") as bar:
        md, html = write_report(config, out, grid=args.grid, duration=args.duration,
                                sigma_over_x0=args.sigma_over_x0, progress=bar)
    print(f"wrote {md}")
    print(f"wrote {html}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("chart", help="stability charts (Fig. 1, 3, 4) and the brute-force simulated chart")
    p.add_argument("--kind", choices=KINDS, required=True,
                   help="dimensionless-frictionless (Fig. 1), dimensionless-friction (Fig. 3), "
                        "dimensional (Fig. 4), simulated (exact batch simulation on a grid), delay (the limits "
                        "for input delays 0, 0.25, 0.5, 1 tau), basin (the outcome over (x0, v0) at --tau, --kp), "
                        "robust (P(rest) of a sweep store, --from)")
    p.add_argument("--config", metavar="FILE", help="YAML configuration (default: config/paper.yaml)")
    p.add_argument("--out", metavar="FILE.png|.svg", help="output image (default chart_KIND.png)")
    p.add_argument("--csv", metavar="FILE", help="write the boundary curves, one column per curve (SI units)")
    p.add_argument("--sigma-over-x0", type=real("sigma-over-x0", "sigma_over_x0"), default=1.0,
                   help="sigma/x0 of the Eq. 24 region in the dimensionless-friction chart (default 1)")
    p.add_argument("--grid", type=int_in("grid", 2, MAX_GRID), default=200,
                   help="simulated: N x N cells (default 200)")
    p.add_argument("--duration", type=real("duration", "duration"), default=3.0,
                   help="simulated: physical time per cell [s] (default 3)")
    p.add_argument("--tau-max", type=real("tau-max", "sample_period"),
                   help="dimensional/simulated: largest sampling period [s] (default from the config's points)")
    p.add_argument("--kp-max", type=real("kp-max", low=0.0, low_open=True, high=1e6),
                   help="dimensional/simulated: largest gain [N m/rad] (default from the config's points)")
    add_basin_options(p)
    add_robust_options(p)
    add_loop_options(p)
    add_size_options(p, 1000, 700)
    p.set_defaults(func=run_chart)

    p = sub.add_parser("report", help="Markdown + self-contained HTML report: point table, charts, histories")
    p.add_argument("--out", metavar="DIR", default="report", help="output directory (default ./report)")
    p.add_argument("--config", metavar="FILE", help="YAML configuration (default: config/paper.yaml)")
    p.add_argument("--grid", type=int_in("grid", 2, MAX_GRID), default=200,
                   help="simulated chart: N x N cells (default 200)")
    p.add_argument("--duration", type=real("duration", "duration"), default=3.0,
                   help="simulated chart: physical time per cell [s] (default 3)")
    p.add_argument("--sigma-over-x0", type=real("sigma-over-x0", "sigma_over_x0"), default=1.0,
                   help="sigma/x0 of the dimensionless-friction chart (default 1)")
    p.set_defaults(func=run_report)
