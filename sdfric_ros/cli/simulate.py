"""``sdfric simulate``: the exact simulation of one point (or the effective-viscous-damping model)."""

from __future__ import annotations

import argparse
import csv
import math

import numpy as np

from sdfric_ros.cli.common import add_disk_options, config_from_args, point_from_args, print_json, real, table
from sdfric_ros.core import stability
from sdfric_ros.core.config import Config, Point
from sdfric_ros.core.errors import ConfigError, ParameterError, UsageError
from sdfric_ros.core.point_analysis import run_point, velocity_amplitude
from sdfric_ros.core.simulator import MAX_SAMPLES, SimulationResult, n_samples_for

__all__ = ["register"]

COLUMNS = ("outcome", "t_rest", "x_rest", "envelope", "r", "c", "n_reversals", "n_samples")


def _velocity_amplitude(config: Config, point: Point) -> float:
    v_amp = velocity_amplitude(config.disk, point.kp, config.initial.position - config.setpoint,
                               config.velocity_amplitude)
    if not v_amp:
        raise ParameterError("velocity_amplitude: no self-consistent V exists for this point "
                             "(the effective model is overdamped); give a number in the config")
    return v_amp


def write_csv(path: str, run: SimulationResult, dense: float | None) -> None:
    """``t,x,v,u`` at every sampling instant, or at multiples of ``dense`` seconds (exact, not interpolated)."""
    if dense is None:
        t, x, v, u = run.t, run.x, run.v, run.u
    else:
        n = int(math.floor(float(run.t[-1]) / dense + 1e-9)) + 1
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


def run_simulate(args: argparse.Namespace) -> int:
    if args.dense is not None and not args.csv:
        raise UsageError("--dense DT sets the rows of --csv FILE: give --csv too")
    if args.plot:
        from sdfric_ros.charts.figure import check_output
        check_output(args.plot, "--plot")  # before any computing
    config = config_from_args(args)
    point = point_from_args(args, config)
    control = config.control(point)
    if args.dense is not None:
        rows = n_samples_for(config.duration, args.dense)
        if rows > MAX_SAMPLES:
            raise UsageError(f"--dense {args.dense:g} over {config.duration:g} s is {rows:.3g} rows: allowed at most "
                             f"{MAX_SAMPLES:.0e} (a larger DT or a shorter --duration)")
    disk = config.disk
    if args.model == "effective":
        disk = stability.effective_disk(disk, _velocity_amplitude(config, point))
    summary = run_point(disk, control, config.initial, config.duration)
    run = summary.run
    if args.csv:
        write_csv(args.csv, run, args.dense)
    if args.plot:
        from sdfric_ros.charts.figure import save_figure
        from sdfric_ros.charts.histories import figure_history
        save_figure(figure_history(config, point), args.plot, "--plot")
    out = {**summary.as_dict(), "n_reversals": run.n_reversals, "n_samples": run.n_samples}
    if args.json:
        print_json(out)
    else:
        print(f"point {point.name}: tau = {point.sample_period:g} s, kp = {point.kp:g} N m/rad, "
              f"model {args.model}, {config.duration:g} s")
        print(table([out], COLUMNS))
        if args.csv:
            print(f"wrote {args.csv}")
        if args.plot:
            print(f"wrote {args.plot}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="exact simulation of one point")
    p.add_argument("--point", metavar="NAME")
    p.add_argument("--tau", type=real("tau", "sample_period"), help="sampling period [s]")
    p.add_argument("--kp", type=real("kp", "kp"), help="gain [N m/rad]")
    add_disk_options(p, with_run=True)
    p.add_argument("--model", choices=("nonlinear", "effective"), default="nonlinear")
    p.add_argument("--csv", metavar="FILE", help="write t,x,v,u at every sampling instant")
    p.add_argument("--dense", type=real("dense", "sample_period"), metavar="DT",
                   help="with --csv: rows at multiples of DT [s] instead (at most 1e7 rows)")
    p.add_argument("--plot", metavar="FILE.png|.svg",
                   help="draw the Fig. 5/6-style history: nonlinear and effective model, stick band, envelope")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_simulate)
