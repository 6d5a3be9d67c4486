"""``sdfric analyze BAG``: a recorded bag's envelope verdict, theory and agreement, as text, JSON or a plot."""

from __future__ import annotations

import argparse
from pathlib import Path

from sdfric_ros.bags.analysis import THEORY_INPUTS, BagAnalysis, analyze_bag
from sdfric_ros.cli.common import print_json
from sdfric_ros.core.formatting import format_value

__all__ = ["register", "format_report"]


def _f(value: object, unit: str = "") -> str:
    return format_value(value, 5, unit)


def format_report(a: BagAnalysis) -> str:
    """The text report of an analysis."""
    d = a.as_dict()
    s = a.sampling
    lines = [f"bag {a.path}: topic {a.topic}, joint {a.joint}, {a.n_messages} messages"
             + (f", {a.series.skipped} skipped" if a.series is not None and a.series.skipped else "")]
    if a.files > 1:
        lines.append(f"split bag: {a.files} MCAP files read as one")
    if a.messages_lost:
        lines.append(f"WARNING: the recorder lost {a.messages_lost} messages (its cache was full: a slow disk)")
    if a.truncated:
        lines.append(f"TRUNCATED: analysed the readable part ({a.truncation})")
    if s["non_increasing"] * 2 > s["n_samples"]:
        lines.append("WARNING: most header stamps do not increase (a driver that leaves them unset?); the "
                     "estimator skips repeated stamps")
    lines += [
        f"sampling: {s['n_samples']} samples, dt mean {_f(s['dt_mean'], 's')}, min {_f(s['dt_min'], 's')}, "
        f"max {_f(s['dt_max'], 's')}, jitter (std) {_f(s['dt_jitter'], 's')}"
        + (f", {s['non_increasing']} non-increasing stamps" if s["non_increasing"] else ""),
        f"envelope: {d['envelope']}  r = {_f(d['r'])}  c = {_f(d['c'], 'rad')}  q = {_f(d['q'])}  "
        f"({d['n_amplitudes']} half-cycle amplitudes, setpoint {a.setpoint:g} rad)",
        f"limit-cycle amplitude c/(r-1): {_f(d['limit_cycle_amplitude'], 'rad')}",
        f"identified Delta = c/(1+r): {_f(d['delta'], 'rad')}; fC = kp Delta: {_f(d['fc'], 'N m')}"
        + (f" (kp = {a.kp:g} N m/rad)" if a.kp is not None else " (kp unknown: give --config or record diagnostics)"),
        f"rest: t_rest = {_f(d['t_rest'], 's')}, x_rest = {_f(d['x_rest'], 'rad')}",
    ]
    if a.theory is None:
        lines.append(f"theory: not computed (needs {', '.join(THEORY_INPUTS)} from the bag's /diagnostics or "
                     "--config)")
    else:
        th = a.theory
        lines.append(f"theory ({a.parameters_source}): tau = {th['tau']:g} s, kp = {th['kp']:g} N m/rad, "
                     f"theta = {_f(th['theta'])}, p = {_f(th['p'])}, rho = {_f(th['rho'])}, region {th['region']}, "
                     f"frictionless_stable {_f(th['frictionless_stable'])}, df_stable {_f(th['df_stable'])}, "
                     f"coulomb_stable {_f(th['coulomb_stable'])}, x0_cr {_f(th['x0_cr'])}")
        lines.append(f"theory envelope: {th['envelope']}  r = {_f(th['r'])}  c = {_f(th['c'], 'rad')}  "
                     f"Delta = {_f(th['delta'], 'rad')}")
        verdict = {True: "yes", False: "NO", None: "undecided (too few cycles or at rest)"}[a.agrees]
        lines.append(f"agrees with theory: {verdict}")
    return "\n".join(lines)


def _plot(a: BagAnalysis, path: str) -> None:
    from sdfric_ros.charts.figure import PLOT_FORMATS, save_figure
    from sdfric_ros.charts.histories import figure_bag_history
    title = f"{Path(a.path).name}: {a.topic}" + (" (truncated)" if a.truncated else "")
    fig = figure_bag_history(a.series.t, a.series.x, a.estimate, a.setpoint, title=title,
                             label=f"{a.joint} position")
    save_figure(fig, path, "--plot", PLOT_FORMATS)


def run_analyze(args: argparse.Namespace) -> int:
    if args.plot:
        from sdfric_ros.charts.figure import PLOT_FORMATS, check_output
        check_output(args.plot, "--plot", PLOT_FORMATS)
    a = analyze_bag(args.bag, topic=args.topic, joint=args.joint, config=args.config, point=args.point)
    if args.plot:
        _plot(a, args.plot)
    if args.json:
        print_json(a.as_dict())
    else:
        print(format_report(a))
        if args.plot:
            print(f"wrote {args.plot}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("analyze", help="envelope verdict of a recorded bag (rosbag2 MCAP), no ROS needed")
    p.add_argument("bag", metavar="BAG", help="rosbag2 directory or .mcap file")
    p.add_argument("--topic", metavar="T", help="JointState topic (default: the bag's only one, or /joint_states)")
    p.add_argument("--joint", metavar="NAME", help="joint name (default: the recorded joint_name, the only "
                                                   "joint, or disk_joint)")
    p.add_argument("--config", metavar="FILE", help="parameters for the theory (paper.yaml or a ROS params file)")
    p.add_argument("--point", metavar="NAME", help="with a multi-point --config: which point")
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="FILE", help="time history with the fitted envelope (PNG, SVG, PDF)")
    p.set_defaults(func=run_analyze)
