"""``sdfric points``, ``sdfric stability``, ``sdfric boundary``: the analytic verdicts (and the simulation of points)."""

from __future__ import annotations

import argparse

from sdfric_ros.cli.common import add_disk_options, config_from_args, print_json, real, table
from sdfric_ros.core import stability
from sdfric_ros.core.config import Point, load_config
from sdfric_ros.core.errors import ConfigError
from sdfric_ros.core.point_analysis import ANALYTIC_KEYS, analyse_point, analytic, finite_or_none

__all__ = ["register"]

POINT_COLUMNS = ("name", "tau", "kp", "theta", "p", "rho", "region", "frictionless_stable", "df_stable",
                 "coulomb_stable", "x0_cr", "kp_cr", "kp_max", "outcome", "t_rest", "envelope", "r", "c")


def run_points(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    if not config.points:
        raise ConfigError(f"{config.source} defines no points")
    rows = [analyse_point(config, p) for p in config.points.values()]
    if args.json:
        print_json(rows)
    else:
        print(f"# {config.source}: x0 = {config.initial.position:g} rad, v0 = {config.initial.velocity:g} rad/s, "
              f"{config.duration:g} s runs, DF V = {config.velocity_amplitude}")
        print(table(rows, POINT_COLUMNS))
    return 0


def run_stability(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    control = config.control(Point("cli", args.tau, args.kp))
    out = analytic("cli", config.disk, control, config.initial.position - config.setpoint,
                   config.velocity_amplitude)
    if args.json:
        print_json(out)
    else:
        print(table([out], ANALYTIC_KEYS))
    return 0


def run_boundary(args: argparse.Namespace) -> int:
    p_max, kind = stability.p_max(args.theta)
    p_cr = stability.p_critical(args.theta, args.sigma_over_x0)
    out = {"theta": args.theta, "p_max": finite_or_none(p_max), "p_max_kind": kind, "p_cr": finite_or_none(p_cr)}
    if args.json:
        print_json(out)
    else:
        print(table([out], ("theta", "p_max", "p_max_kind", "p_cr")))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("points", help="every named point of a config: analytic verdicts and simulation")
    p.add_argument("--config", metavar="FILE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_points)

    p = sub.add_parser("stability", help="analytic verdicts for one (tau, kp)")
    p.add_argument("--tau", type=real("tau", "sample_period"), required=True, help="sampling period [s]")
    p.add_argument("--kp", type=real("kp", "kp"), required=True, help="gain [N m/rad]")
    add_disk_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_stability)

    p = sub.add_parser("boundary", help="dimensionless stability limits at one theta")
    p.add_argument("--theta", type=real("theta", "theta"), required=True)
    p.add_argument("--sigma-over-x0", type=real("sigma-over-x0", "sigma_over_x0"), default=1.0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_boundary)
