"""``sdfric chart`` and ``sdfric report``: argument parsers and command bodies.

Kept apart from :mod:`sdfric_ros.cli` so that the CLI only needs one small
function and one registration line per command (and matplotlib is imported
only when a figure is drawn).  Errors are :class:`~sdfric_ros.parameters.ParameterError`
(exit 2, one line) or argparse errors (exit 2, one line).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Callable

KINDS = ("dimensionless-frictionless", "dimensionless-friction", "dimensional", "simulated")
MIN_PX, MAX_PX = 100, 10000
MAX_GRID = 2000


def _int_in(name: str, low: int, high: int) -> Callable[[str], int]:
    """argparse type: an integer in [low, high]; the message names the option and the range."""
    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--{name} = {text!r} is not an integer: allowed "
                                             f"{low} <= {name} <= {high}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"--{name} = {value} is out of range: allowed {low} <= {name} <= {high}")
        return value
    convert.__name__ = name
    return convert


def _size(text: str) -> tuple[int, int]:
    """argparse type for ``--size WxH`` in pixels."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"--size = {text!r} is not WIDTHxHEIGHT in pixels (e.g. 1000x700)")
    w, h = int(m.group(1)), int(m.group(2))
    for name, v in (("width", w), ("height", h)):
        if not MIN_PX <= v <= MAX_PX:
            raise argparse.ArgumentTypeError(f"--size {name} = {v} is out of range: allowed {MIN_PX} <= {name} <= {MAX_PX}")
    return w, h


def add_size_options(p: argparse.ArgumentParser, width: int, height: int) -> None:
    """``--width PX --height PX`` or ``--size WxH`` (pixels at 100 dpi; SVG: the same size in pt * 100/72)."""
    p.add_argument("--width", type=_int_in("width", MIN_PX, MAX_PX), help=f"figure width [px] (default {width})")
    p.add_argument("--height", type=_int_in("height", MIN_PX, MAX_PX), help=f"figure height [px] (default {height})")
    p.add_argument("--size", type=_size, metavar="WxH", help="figure size in pixels, e.g. 1200x800")
    p.set_defaults(default_size=(width, height))


def figure_size(args: argparse.Namespace) -> tuple[int, int]:
    from sdfric_ros.parameters import ParameterError
    if args.size is not None and (args.width is not None or args.height is not None):
        raise ParameterError("give either --size WxH or --width/--height, not both")
    if args.size is not None:
        return args.size
    w, h = args.default_size
    return (args.width or w, args.height or h)


def add_chart_parser(sub: argparse._SubParsersAction, real: Callable[..., Callable[[str], float]],
                     func: Callable[[argparse.Namespace], int]) -> None:
    """Register ``sdfric chart``; ``real`` is the CLI's validated-float argparse type factory."""
    p = sub.add_parser("chart", help="stability charts (Fig. 1, 3, 4) and the brute-force simulated chart")
    p.add_argument("--kind", choices=KINDS, required=True,
                   help="dimensionless-frictionless (Fig. 1), dimensionless-friction (Fig. 3), "
                        "dimensional (Fig. 4), simulated (exact batch simulation on a grid)")
    p.add_argument("--config", metavar="FILE", help="YAML configuration (default: config/paper.yaml)")
    p.add_argument("--out", metavar="FILE.png|.svg", help="output image (default chart_KIND.png)")
    p.add_argument("--csv", metavar="FILE", help="write the boundary curves, one column per curve (SI units)")
    p.add_argument("--sigma-over-x0", type=real("sigma-over-x0", low=0.0, low_open=True), default=1.0,
                   help="sigma/x0 of the Eq. 24 region in the dimensionless-friction chart (default 1)")
    p.add_argument("--grid", type=_int_in("grid", 2, MAX_GRID), default=200,
                   help="simulated: N x N cells (default 200)")
    p.add_argument("--duration", type=real("duration", low=0.0, low_open=True), default=3.0,
                   help="simulated: physical time per cell [s] (default 3)")
    p.add_argument("--tau-max", type=real("tau-max", low=0.0, low_open=True),
                   help="dimensional/simulated: largest sampling period [s] (default from the config's points)")
    p.add_argument("--kp-max", type=real("kp-max", low=0.0, low_open=True),
                   help="dimensional/simulated: largest gain [N m/rad] (default from the config's points)")
    add_size_options(p, 1000, 700)
    p.set_defaults(func=func)


def _check_out(path: str, option: str = "--out") -> Path:
    """Fail fast (before any computing) on a bad extension or a missing directory."""
    from sdfric_ros.config import ConfigError
    from sdfric_ros.parameters import ParameterError
    out = Path(path)
    if out.suffix.lower() not in (".png", ".svg"):
        raise ParameterError(f"{option} {path!r}: the extension must be .png or .svg")
    if out.is_dir():
        raise ConfigError(f"{option} {path!r} is a directory, not a file")
    if not out.parent.is_dir():
        raise ConfigError(f"{option} {path!r} cannot be written: the directory {str(out.parent)!r} does not exist")
    return out


def run_chart(args: argparse.Namespace) -> int:
    """Body of ``sdfric chart``."""
    from sdfric_ros.config import load_config
    width, height = figure_size(args)
    out = _check_out(args.out or f"chart_{args.kind}.png")
    if args.csv:
        _check_writable(args.csv, "--csv")
    config = load_config(args.config)
    from sdfric_ros import plots
    from sdfric_ros.progress import Progress
    with Progress(f"chart {args.kind}") as bar:
        chart = plots.make_chart(args.kind, config, sigma_over_x0=args.sigma_over_x0, grid=args.grid,
                                 duration=args.duration, tau_max=args.tau_max, kp_max=args.kp_max,
                                 width=width, height=height, progress=bar)
        plots.save_figure(chart.figure, out)
    print(f"wrote {out} ({width} x {height} px)")
    if args.csv:
        plots.write_curves_csv(chart.curves, args.csv)
        print(f"wrote {args.csv} (columns: {', '.join(chart.curves)})")
    for note in chart.notes:
        print(note)
    return 0


def _check_writable(path: str, option: str) -> None:
    from sdfric_ros.config import ConfigError
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{option} {path!r} is a directory, not a file")
    if not p.parent.is_dir():
        raise ConfigError(f"{option} {path!r} cannot be written: the directory {str(p.parent)!r} does not exist")


def add_report_parser(sub: argparse._SubParsersAction, real: Callable[..., Callable[[str], float]],
                      func: Callable[[argparse.Namespace], int]) -> None:
    """Register ``sdfric report``."""
    p = sub.add_parser("report", help="Markdown + self-contained HTML report: point table, charts, histories")
    p.add_argument("--out", metavar="DIR", default="report", help="output directory (default ./report)")
    p.add_argument("--config", metavar="FILE", help="YAML configuration (default: config/paper.yaml)")
    p.add_argument("--grid", type=_int_in("grid", 2, MAX_GRID), default=200,
                   help="simulated chart: N x N cells (default 200)")
    p.add_argument("--duration", type=real("duration", low=0.0, low_open=True), default=3.0,
                   help="simulated chart: physical time per cell [s] (default 3)")
    p.add_argument("--sigma-over-x0", type=real("sigma-over-x0", low=0.0, low_open=True), default=1.0,
                   help="sigma/x0 of the dimensionless-friction chart (default 1)")
    p.set_defaults(func=func)


def run_report(args: argparse.Namespace) -> int:
    """Body of ``sdfric report``."""
    from sdfric_ros.config import ConfigError, load_config
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {args.out!r} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {args.out!r} cannot be created: {exc.strerror or exc}") from None
    config = load_config(args.config)
    from sdfric_ros.progress import Progress
    from sdfric_ros.report import write_report
    with Progress("report") as bar:
        md, html = write_report(config, out, grid=args.grid, duration=args.duration,
                                sigma_over_x0=args.sigma_over_x0, progress=bar)
    print(f"wrote {md}")
    print(f"wrote {html}")
    return 0
