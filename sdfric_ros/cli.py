"""The ``sdfric`` command line (DESIGN.md section 5). SI units everywhere.

Exit status: 0 success; 2 bad input, with one line ``sdfric: error: ...`` on
stderr naming the parameter and what is allowed; 1 runtime failure.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from typing import Sequence

from sdfric_ros import chart_cli, stability
from sdfric_ros.analysis import ANALYTIC_KEYS, analyse_point, analytic, finite_or_none, format_value, run_point
from sdfric_ros.config import Config, ConfigError, Point, load_config
from sdfric_ros.parameters import ControlParameters, ParameterError, check_real

PROG = "sdfric"


class UsageError(Exception):
    """Bad command-line input: exit 2 with one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, no usage dump
        raise UsageError(message)


def _real(name: str, **rng):
    """argparse type: a float validated with the parameter's range (message names it)."""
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


def _print_json(obj: object) -> None:
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def _table(rows: list[dict], keys: Sequence[str]) -> str:
    cells = [[k for k in keys]] + [[format_value(r.get(k)) for k in keys] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(keys))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


# --- disk / point options shared by several commands -------------------------------------------

def _add_disk_options(p: argparse.ArgumentParser, *, with_run: bool = False) -> None:
    p.add_argument("--config", metavar="FILE", help="YAML configuration (default: the package's config/paper.yaml)")
    p.add_argument("--m", type=_real("m", low=0.0, low_open=True), help="inertia [kg m^2]")
    p.add_argument("--b", type=_real("b", low=0.0), help="viscous damping [N m s]")
    p.add_argument("--fc", type=_real("fc", low=0.0), help="Coulomb friction [N m]")
    p.add_argument("--x0", type=_real("x0"), help="initial angle [rad]")
    if with_run:
        p.add_argument("--v0", type=_real("v0"), help="initial angular velocity [rad/s]")
        p.add_argument("--setpoint", type=_real("setpoint"), help="desired angle x_d [rad]")
        p.add_argument("--duration", type=_real("duration", low=0.0, low_open=True), help="simulated time [s]")


def _config_from_args(args: argparse.Namespace) -> Config:
    config = load_config(args.config)
    return config.with_overrides(inertia=args.m, viscous_damping=args.b, coulomb_friction=args.fc,
                                 initial_position=args.x0, initial_velocity=getattr(args, "v0", None),
                                 setpoint=getattr(args, "setpoint", None),
                                 duration=getattr(args, "duration", None))


def _point_from_args(args: argparse.Namespace, config: Config) -> Point:
    if getattr(args, "point", None):
        if args.tau is not None or args.kp is not None:
            raise UsageError("give either --point NAME or --tau S --kp K, not both")
        return config.point(args.point)
    if args.tau is None or args.kp is None:
        raise UsageError("--tau S and --kp K are required (or --point NAME)")
    return Point("cli", args.tau, args.kp)


# --- commands ------------------------------------------------------------------------------------

def cmd_points(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    if not config.points:
        raise ConfigError(f"{config.source} defines no points")
    rows = [analyse_point(config, p) for p in config.points.values()]
    if args.json:
        _print_json(rows)
    else:
        print(f"# {config.source}: x0 = {config.initial.position:g} rad, v0 = {config.initial.velocity:g} rad/s, "
              f"{config.duration:g} s runs, DF V = {config.velocity_amplitude}")
        print(_table(rows, ("name", "tau", "kp", "theta", "p", "rho", "region", "frictionless_stable",
                            "df_stable", "coulomb_stable", "x0_cr", "kp_cr", "outcome", "t_rest", "envelope",
                            "r", "c")))
    return 0


def cmd_stability(args: argparse.Namespace) -> int:
    config = _config_from_args(args)
    control = ControlParameters(args.tau, args.kp, config.setpoint, config.max_effort)
    out = analytic("cli", config.disk, control, config.initial.position - config.setpoint,
                   config.velocity_amplitude)
    if args.json:
        _print_json(out)
    else:
        print(_table([out], ANALYTIC_KEYS))
    return 0


def cmd_boundary(args: argparse.Namespace) -> int:
    p_max, kind = stability.p_max(args.theta)
    p_cr = stability.p_critical(args.theta, args.sigma_over_x0)
    out = {"theta": args.theta, "p_max": finite_or_none(p_max), "p_max_kind": kind, "p_cr": finite_or_none(p_cr)}
    if args.json:
        _print_json(out)
    else:
        print(_table([out], ("theta", "p_max", "p_max_kind", "p_cr")))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    config = _config_from_args(args)
    point = _point_from_args(args, config)
    control = config.control(point)
    disk = config.disk
    if args.model == "effective":
        v_amp = analytic_velocity_amplitude(config, point)
        disk = stability.effective_disk(disk, v_amp)
    summary = run_point(disk, control, config.initial, config.duration)
    run = summary.run
    if args.csv:
        _write_csv(args.csv, run, args.dense)
    if args.plot:
        from sdfric_ros.plots import figure_history, save_figure
        save_figure(figure_history(config, point), args.plot)
    out = summary.as_dict()
    out.update({"n_reversals": run.n_reversals, "n_samples": run.n_samples})
    if args.json:
        _print_json(out)
    else:
        print(f"point {point.name}: tau = {point.sample_period:g} s, kp = {point.kp:g} N m/rad, "
              f"model {args.model}, {config.duration:g} s")
        print(_table([out], ("outcome", "t_rest", "x_rest", "envelope", "r", "c", "n_reversals", "n_samples")))
        if args.csv:
            print(f"wrote {args.csv}")
        if args.plot:
            print(f"wrote {args.plot}")
    return 0


def analytic_velocity_amplitude(config: Config, point: Point) -> float:
    from sdfric_ros.analysis import velocity_amplitude
    v_amp = velocity_amplitude(config.disk, point.kp, config.initial.position - config.setpoint,
                               config.velocity_amplitude)
    if not v_amp:
        raise ParameterError("velocity_amplitude: no self-consistent V exists for this point "
                             "(the effective model is overdamped); give a number in the config")
    return v_amp


def _write_csv(path: str, run, dense: float | None) -> None:
    if dense is None:
        t, x, v, u = run.t, run.x, run.v, run.u
    else:
        n = int(math.floor(float(run.t[-1]) / dense + 1e-9)) + 1
        import numpy as np
        t = np.arange(n) * dense
        x, v = run.dense(t)
        idx = np.clip(np.floor(t / run.control.sample_period + 1e-9).astype(int), 0, run.n_samples - 1)
        u = run.u[idx]
    try:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(("t", "x", "v", "u"))
            for row in zip(t.tolist(), x.tolist(), v.tolist(), u.tolist()):
                w.writerow([repr(c) for c in row])
    except OSError as exc:
        raise ConfigError(f"--csv {path!r} cannot be written: {exc.strerror}") from None


def cmd_chart(args: argparse.Namespace) -> int:
    from sdfric_ros.chart_cli import run_chart
    return run_chart(args)


def cmd_report(args: argparse.Namespace) -> int:
    from sdfric_ros.chart_cli import run_report
    return run_report(args)


def cmd_analyze(args: argparse.Namespace) -> int:
    from sdfric_ros import analyze
    return analyze.run(args)


def cmd_bench(args: argparse.Namespace) -> int:
    from sdfric_ros import bench
    return bench.run(args)


def cmd_loop(args: argparse.Namespace) -> int:
    from sdfric_ros import harness
    return harness.loop_main(args)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Digital position control with viscous damping and Coulomb "
                                            "friction: stability analysis and exact simulation (SI units).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("points", help="every named point of a config: analytic verdicts and simulation")
    p.add_argument("--config", metavar="FILE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_points)

    p = sub.add_parser("stability", help="analytic verdicts for one (tau, kp)")
    p.add_argument("--tau", type=_real("tau", low=0.0, low_open=True), required=True, help="sampling period [s]")
    p.add_argument("--kp", type=_real("kp", low=0.0), required=True, help="gain [N m/rad]")
    _add_disk_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_stability)

    p = sub.add_parser("boundary", help="dimensionless stability limits at one theta")
    p.add_argument("--theta", type=_real("theta", low=0.0, low_open=True), required=True)
    p.add_argument("--sigma-over-x0", type=_real("sigma-over-x0", low=0.0, low_open=True), default=1.0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_boundary)

    p = sub.add_parser("simulate", help="exact simulation of one point")
    p.add_argument("--point", metavar="NAME")
    p.add_argument("--tau", type=_real("tau", low=0.0, low_open=True), help="sampling period [s]")
    p.add_argument("--kp", type=_real("kp", low=0.0), help="gain [N m/rad]")
    _add_disk_options(p, with_run=True)
    p.add_argument("--model", choices=("nonlinear", "effective"), default="nonlinear")
    p.add_argument("--csv", metavar="FILE", help="write t,x,v,u at every sampling instant")
    p.add_argument("--dense", type=_real("dense", low=0.0, low_open=True), metavar="DT",
                   help="with --csv: rows at multiples of DT [s] instead")
    p.add_argument("--plot", metavar="FILE.png|.svg",
                   help="draw the Fig. 5/6-style history: nonlinear and effective model, stick band, envelope")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_simulate)

    chart_cli.add_chart_parser(sub, _real, cmd_chart)
    chart_cli.add_report_parser(sub, _real, cmd_report)

    p = sub.add_parser("analyze", help="envelope verdict of a recorded bag (rosbag2 MCAP), no ROS needed")
    from sdfric_ros.analyze import add_arguments as add_analyze_arguments
    add_analyze_arguments(p)
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("loop", help="plant, controller, monitor as ROS 2 processes (sim mode): monitor vs theory")
    p.add_argument("--point", metavar="NAME", help="Table 2 point: config/point_NAME.yaml (default: sdfric.yaml)")
    p.add_argument("--params-file", metavar="FILE", help="a ROS 2 params file instead")
    p.add_argument("--duration", type=_real("duration", low=0.0, low_open=True), default=2.0,
                   help="simulated time [s]")
    p.add_argument("--timeout", type=_real("timeout", low=0.0, low_open=True), default=120.0, help="wall [s]")
    p.add_argument("--log-dir", metavar="DIR", help="keep the nodes' logs here")
    p.add_argument("--record", metavar="BAG_DIR", help="the monitor records the run into a new bag under BAG_DIR")
    p.set_defaults(func=cmd_loop)

    p = sub.add_parser("bench", help="benchmarks; write their tables into BENCHMARKS.md")
    p.add_argument("what", choices=("sim", "chart", "bag", "ros"),
                   help="sim: exact simulator vs solve_ivp with events; chart: the 200 x 200 simulated chart, "
                   "batch vs scalar simulator; bag: bag record/analyze throughput vs rosbags; "
                   "ros: the node loop vs raw rclpy")
    p.add_argument("--markdown", metavar="FILE", help="replace this benchmark's section in FILE")
    p.add_argument("--repeat", type=int, default=3)
    p.set_defaults(func=cmd_bench)
    return parser


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except (UsageError, ParameterError) as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: error: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:  # a runtime failure: one line, no traceback
        print(f"{PROG}: error: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
