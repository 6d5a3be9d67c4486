"""``sdfric loop``: plant, controller and monitor as three ROS 2 processes (sim mode); monitor vs theory."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from sdfric_ros.cli.common import real
from sdfric_ros.core.config import load_config, package_config_dir
from sdfric_ros.core.errors import ConfigError, RuntimeFailure, UsageError
from sdfric_ros.core.formatting import format_value
from sdfric_ros.core.simulator import simulate
from sdfric_ros.ros import harness
from sdfric_ros.ros.params import check_params_file

__all__ = ["register", "params_file_for", "loop_report"]


def params_file_for(point: str | None, params_file: str | None = None) -> Path:
    """``--params-file``, or ``config/point_<P>.yaml`` for a point, or ``config/sdfric.yaml`` -- checked the
    way the nodes will read it, before any of them starts."""
    if params_file and point:
        raise UsageError(f"give either --point {point} or --params-file {params_file}, not both")
    if params_file:
        check_params_file(params_file)
        return Path(params_file)
    path = package_config_dir() / (f"point_{point}.yaml" if point else "sdfric.yaml")
    if not path.is_file():
        raise ConfigError(f"point = {point!r} has no params file {str(path)!r}: allowed A, B, C, D, E, F")
    return path


def _g(value: object) -> str:
    return format_value(value, 6)


def loop_report(run: harness.LoopRun, params_file: Path, duration: float, composed: bool = False) -> str:
    """The monitor's final verdict next to the theory (and the lockstep vs the offline simulation)."""
    config = load_config(params_file)
    point = next(iter(config.points.values()))
    sim = simulate(config.disk, config.control(point), config.initial, duration)
    x = np.asarray(run.samples.x)
    n = min(x.size, sim.n_samples)
    dx = float(np.max(np.abs(x[:n] - sim.x[:n]))) if n else float("nan")
    m = run.monitor
    rate = x.size / run.wall_seconds if run.wall_seconds > 0 else float("nan")
    rows = [("envelope", m.get("envelope"), m.get("theory_envelope")),
            ("r (half-cycle ratio)", m.get("r"), m.get("theory_r")),
            ("c (decrement) [rad]", m.get("c"), m.get("theory_c")),
            ("Delta = fC/kp [rad]", m.get("delta"), m.get("theory_delta")),
            ("fC ~ kp Delta [N m]", m.get("fc_identified"), config.disk.coulomb_friction),
            ("limit cycle / x0_cr [rad]", m.get("limit_cycle_amplitude"), m.get("theory_x0_cr")),
            ("time to rest [s] (theory: offline sim)", m.get("t_rest"), sim.t_rest)]
    lines = [f"sdfric loop: {params_file} (tau = {point.sample_period:g} s, kp = {point.kp:g} N m/rad), "
             f"{duration:g} s simulated: {x.size} samples in {run.wall_seconds:.3g} s wall ({rate:.0f} samples/s), "
             "plant + controller + monitor " + ("composed in one process" if composed else "as separate processes"),
             f"lockstep vs offline simulate(): {n} samples compared, max |dx| = {dx:.3g} rad",
             "", f"{'':40s}{'monitor (observed)':>20s}{'theory':>14s}"]
    lines += [f"{name:40s}{_g(obs):>20s}{_g(th):>14s}" for name, obs, th in rows]
    lines += ["", "theory verdicts: frictionless " + ("stable" if m.get("theory_frictionless_stable") else "unstable")
              + ", describing function " + ("stable" if m.get("theory_df_stable") else "unstable")
              + ", Eq. 24 " + ("stable" if m.get("theory_coulomb_stable") else "unstable")
              + f" (rho = {_g(m.get('theory_rho'))})",
              f"monitor: {m.get('message', 'no status received')}; agree = {_g(m.get('agree'))}"]
    return "\n".join(lines)


def run_loop(args: argparse.Namespace) -> int:
    """``sdfric loop``: the three nodes in sim mode; print the monitor's final verdict next to the theory."""
    params_file = params_file_for(args.point, args.params_file)
    record = getattr(args, "record", None)
    overrides = {"record": True, "bag_dir": str(Path(record).resolve())} if record else None
    with tempfile.TemporaryDirectory(prefix="sdfric_loop_") as tmp:
        run = harness.run_loop([params_file], args.duration, overrides=overrides, log_dir=args.log_dir or tmp,
                               timeout=args.timeout, composed=args.composed)
        for name, code in run.early_exits.items():
            last = (run.outputs[name].strip().splitlines() or ["(no output)"])[-1]
            raise RuntimeFailure(f"{name} exited with status {code} before the run completed: {last}")
        if not run.completed:
            tail = " | ".join(line for out in run.outputs.values() for line in out.splitlines()[-2:])
            raise RuntimeFailure(f"the loop did not complete within {args.timeout:g} s "
                                 f"({len(run.samples.x)} samples): {tail}")
    print(loop_report(run, params_file, args.duration, args.composed))
    if record:
        bag = run.monitor.get("bag")
        if not bag or run.monitor.get("bag_error"):
            raise RuntimeFailure(f"the monitor did not record: {run.monitor.get('bag_error') or 'no bag reported'}")
        print(f"recorded: {bag}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("loop", help="plant, controller, monitor as ROS 2 processes (sim mode): monitor vs theory")
    p.add_argument("--point", metavar="NAME", help="Table 2 point: config/point_NAME.yaml (default: sdfric.yaml)")
    p.add_argument("--params-file", metavar="FILE", help="a ROS 2 params file instead")
    p.add_argument("--duration", type=real("duration", "duration"), default=2.0,
                   help="simulated time [s]")
    p.add_argument("--timeout", type=real("timeout", low=0.0, low_open=True, high=1e5), default=120.0, help="wall [s]")
    p.add_argument("--log-dir", metavar="DIR", help="keep the nodes' logs here")
    p.add_argument("--record", metavar="BAG_DIR", help="the monitor records the run into a new bag under BAG_DIR")
    p.add_argument("--composed", action="store_true",
                   help="the three nodes in one process on one executor (the composed executable)")
    p.set_defaults(func=run_loop)
