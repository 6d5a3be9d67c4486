"""What the ``sdfric`` commands share: the parser class, validated argument types, tables, disk options."""

from __future__ import annotations

import argparse
import json
import re
import sys
from typing import Callable, Sequence

from sdfric_ros.core.config import Config, Point, load_config
from sdfric_ros.core.errors import ParameterError, UsageError
from sdfric_ros.core.formatting import format_value
from sdfric_ros.core.parameters import check_real

__all__ = ["Parser", "real", "int_in", "add_size_options", "figure_size", "print_json", "table",
           "add_disk_options", "config_from_args", "point_from_args", "MIN_PX", "MAX_PX"]

MIN_PX, MAX_PX = 100, 10000


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are :class:`UsageError` (one line, exit 2), never a usage dump."""

    def error(self, message: str) -> None:
        raise UsageError(message)


def real(name: str, **rng) -> Callable[[str], float]:
    """argparse type: a float validated with the parameter's range (the message names it)."""
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise UsageError(f"--{name} = {text!r} is not a number") from None
        try:
            return check_real(f"--{name}", value, **rng)
        except ParameterError as exc:
            raise UsageError(str(exc)) from None
    convert.__name__ = name
    return convert


def int_in(name: str, low: int, high: int) -> Callable[[str], int]:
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
            raise argparse.ArgumentTypeError(f"--size {name} = {v} is out of range: allowed {MIN_PX} <= {name} <= "
                                             f"{MAX_PX}")
    return w, h


def add_size_options(p: argparse.ArgumentParser, width: int, height: int) -> None:
    """``--width PX --height PX`` or ``--size WxH`` (pixels at 100 dpi; SVG: the same size in pt * 100/72)."""
    p.add_argument("--width", type=int_in("width", MIN_PX, MAX_PX), help=f"figure width [px] (default {width})")
    p.add_argument("--height", type=int_in("height", MIN_PX, MAX_PX), help=f"figure height [px] (default {height})")
    p.add_argument("--size", type=_size, metavar="WxH", help="figure size in pixels, e.g. 1200x800")
    p.set_defaults(default_size=(width, height))


def figure_size(args: argparse.Namespace) -> tuple[int, int]:
    if args.size is not None and (args.width is not None or args.height is not None):
        raise UsageError("give either --size WxH or --width/--height, not both")
    if args.size is not None:
        return args.size
    w, h = args.default_size
    return (args.width or w, args.height or h)


def print_json(obj: object) -> None:
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def table(rows: list[dict], keys: Sequence[str]) -> str:
    """A right-aligned text table of ``rows`` with one column per key."""
    cells = [[k for k in keys]] + [[format_value(r.get(k)) for k in keys] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(keys))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def add_disk_options(p: argparse.ArgumentParser, *, with_run: bool = False) -> None:
    """``--config`` and the disk overrides ``--m --b --fc --x0`` (with ``with_run`` also ``--v0 --setpoint
    --duration``)."""
    p.add_argument("--config", metavar="FILE", help="YAML configuration (default: the package's config/paper.yaml)")
    p.add_argument("--m", type=real("m", low=0.0, low_open=True), help="inertia [kg m^2]")
    p.add_argument("--b", type=real("b", low=0.0), help="viscous damping [N m s]")
    p.add_argument("--fc", type=real("fc", low=0.0), help="Coulomb friction [N m]")
    p.add_argument("--x0", type=real("x0"), help="initial angle [rad]")
    if with_run:
        p.add_argument("--v0", type=real("v0"), help="initial angular velocity [rad/s]")
        p.add_argument("--setpoint", type=real("setpoint"), help="desired angle x_d [rad]")
        p.add_argument("--duration", type=real("duration", low=0.0, low_open=True), help="simulated time [s]")


def config_from_args(args: argparse.Namespace) -> Config:
    """The config file with the command line's overrides."""
    config = load_config(args.config)
    return config.with_overrides(inertia=args.m, viscous_damping=args.b, coulomb_friction=args.fc,
                                 initial_position=args.x0, initial_velocity=getattr(args, "v0", None),
                                 setpoint=getattr(args, "setpoint", None),
                                 duration=getattr(args, "duration", None))


def point_from_args(args: argparse.Namespace, config: Config) -> Point:
    """``--point NAME`` of the config, or ``--tau S --kp K``."""
    if getattr(args, "point", None):
        if args.tau is not None or args.kp is not None:
            raise UsageError("give either --point NAME or --tau S --kp K, not both")
        return config.point(args.point)
    if args.tau is None or args.kp is None:
        raise UsageError("--tau S and --kp K are required (or --point NAME)")
    return Point("cli", args.tau, args.kp)
