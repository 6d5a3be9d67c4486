"""What the ``sdfric`` commands share: the parser class, validated argument types, tables, disk options."""

from __future__ import annotations

import argparse
import json
import re
import sys
from typing import Callable, Sequence

from sdfric_ros.core.config import Config, Point, load_config
from sdfric_ros.core.errors import InputError, UsageError
from sdfric_ros.core.formatting import format_value
from sdfric_ros.core.parameters import LIMITS, check_real, shown

__all__ = ["Parser", "real", "int_in", "add_size_options", "figure_size", "print_json", "table",
           "add_disk_options", "add_loop_options", "config_from_args", "point_from_args", "MIN_PX", "MAX_PX"]

MIN_PX, MAX_PX = 100, 10000


#: What argparse must take for a negative number, not an option: -4, -.5, -4e-1, -1E+3, -inf, -nan.
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are :class:`UsageError` (one line, exit 2), never a usage dump.

    Negative numbers in exponent form (``--x0 -4e-1``) are values, not options.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> None:
        raise UsageError(message)

    def _get_value(self, action: argparse.Action, arg_string: str):
        """argparse turns any ValueError of a type function into "invalid X value": ours name the option and
        what is allowed (``--tau = 0 is out of range: allowed ...``), so they pass as they are."""
        type_func = self._registry_get("type", action.type, action.type)
        try:
            return type_func(arg_string)
        except InputError:
            raise
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentError(action, str(exc)) from None
        except (TypeError, ValueError):
            name = getattr(action.type, "__name__", repr(action.type))
            raise argparse.ArgumentError(action, f"invalid {name} value: {shown(arg_string)}") from None


def real(name: str, limit: str | None = None, **rng) -> Callable[[str], float]:
    """argparse type: a float within the quantity's :data:`~sdfric_ros.core.parameters.LIMITS` (``limit``)
    or the given range; the message names the option and what is allowed."""
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise UsageError(f"--{name} = {shown(text)} is not a number") from None
        if limit is not None:
            return LIMITS[limit].check(value, f"--{name}")
        return check_real(f"--{name}", value, **rng)
    convert.__name__ = name
    return convert


def int_in(name: str, low: int, high: int) -> Callable[[str], int]:
    """argparse type: an integer in [low, high]; the message names the option and the range."""
    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise UsageError(f"--{name} = {shown(text)} is not an integer: allowed {low} <= {name} <= {high}") \
                from None
        if not low <= value <= high:
            raise UsageError(f"--{name} = {value} is out of range: allowed {low} <= {name} <= {high}")
        return value
    convert.__name__ = name
    return convert


def _size(text: str) -> tuple[int, int]:
    """argparse type for ``--size WxH`` in pixels."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise UsageError(f"--size = {shown(text)} is not WIDTHxHEIGHT in pixels (e.g. 1000x700)")
    w, h = int(m.group(1)), int(m.group(2))
    for name, v in (("width", w), ("height", h)):
        if not MIN_PX <= v <= MAX_PX:
            raise UsageError(f"--size {name} = {v} is out of range: allowed {MIN_PX} <= {name} <= {MAX_PX}")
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
    p.add_argument("--m", type=real("m", "inertia"), help="inertia [kg m^2]")
    p.add_argument("--b", type=real("b", "viscous_damping"), help="viscous damping [N m s]")
    p.add_argument("--fc", type=real("fc", "coulomb_friction"), help="Coulomb friction [N m]")
    p.add_argument("--x0", type=real("x0", "initial_position"), help="initial angle [rad]")
    add_loop_options(p)
    if with_run:
        p.add_argument("--v0", type=real("v0", "initial_velocity"), help="initial angular velocity [rad/s]")
        p.add_argument("--setpoint", type=real("setpoint", "setpoint"), help="desired angle x_d [rad]")
        p.add_argument("--duration", type=real("duration", "duration"),
                       help="simulated time [s] (at most 1e7 sampling instants)")


def add_loop_options(p: argparse.ArgumentParser) -> None:
    """The extensions of the paper's loop: ``--fs --kd --delay --quantum`` (defaults: the config's, else the paper's)."""
    p.add_argument("--fs", type=real("fs", "static_friction"),
                   help="static (breakaway) friction fS >= fC [N m] (default fC)")
    p.add_argument("--kd", type=real("kd", "kd"), help="derivative gain of the PD law [N m s/rad] (default 0)")
    p.add_argument("--delay", type=real("delay", "input_delay"),
                   help="input delay d [s]: a command acts from t_j + d (default 0)")
    p.add_argument("--quantum", type=real("quantum", "position_quantum"),
                   help="encoder step q [rad] of the position the controller sees (default 0: exact)")


def config_from_args(args: argparse.Namespace) -> Config:
    """The config file with the command line's overrides."""
    config = load_config(args.config)
    return config.with_overrides(inertia=getattr(args, "m", None), viscous_damping=getattr(args, "b", None),
                                 coulomb_friction=getattr(args, "fc", None),
                                 initial_position=getattr(args, "x0", None),
                                 initial_velocity=getattr(args, "v0", None),
                                 setpoint=getattr(args, "setpoint", None),
                                 duration=getattr(args, "duration", None),
                                 static_friction=getattr(args, "fs", None), kd=getattr(args, "kd", None),
                                 input_delay=getattr(args, "delay", None),
                                 position_quantum=getattr(args, "quantum", None))


def point_from_args(args: argparse.Namespace, config: Config) -> Point:
    """``--point NAME`` of the config, or ``--tau S --kp K``."""
    if getattr(args, "point", None):
        if args.tau is not None or args.kp is not None:
            raise UsageError("give either --point NAME or --tau S --kp K, not both")
        return config.point(args.point)
    if args.tau is None or args.kp is None:
        raise UsageError("--tau S and --kp K are required (or --point NAME)")
    return Point("cli", args.tau, args.kp)


def print_chart(chart, out, csv: str | None, width: int, height: int) -> None:
    """Write a drawn chart's ``--out`` (and ``--csv`` of its curves) and print what was written and its notes."""
    from sdfric_ros.charts.curves import write_curves_csv
    from sdfric_ros.charts.figure import save_figure
    save_figure(chart.figure, out)
    print(f"wrote {out} ({width} x {height} px)")
    if csv:
        write_curves_csv(chart.curves, csv)
        print(f"wrote {csv} (columns: {', '.join(chart.curves)})")
    for note in chart.notes:
        print(note)
