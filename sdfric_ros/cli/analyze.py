"""``sdfric analyze BAG``: a recorded bag's envelope verdict, theory and agreement, as text, JSON or a plot."""

from __future__ import annotations

import argparse
from pathlib import Path

from sdfric_ros.bags.analysis import THEORY_INPUTS, BagAnalysis, analyze_bag
from sdfric_ros.cli.common import print_json, real
from sdfric_ros.core.contracts import TABLE1_VELOCITY_AMPLITUDE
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
        f"envelope: {d['envelope']}  r = {_f(d['r'])} {_ci(d['r_ci'])}  c = {_f(d['c'], 'rad')} {_ci(d['c_ci'])}  "
        f"q = {_f(d['q'])} {_ci(d['q_ci'])}  ({d['n_amplitudes']} half-cycle amplitudes, setpoint {a.setpoint:g} rad)",
        f"measurement: noise sigma {_f(d['noise_std'], 'rad')}, encoder step {_f(d['quantum'] or None, 'rad')}, "
        f"hysteresis {_f(d['hysteresis'], 'rad')}; data centre {_f(d['setpoint_estimated'], 'rad')}",
        f"limit-cycle amplitude c/(r-1): {_f(d['limit_cycle_amplitude'], 'rad')}",
        f"identified Delta = c/(1+r): {_f(d['delta'], 'rad')}; fC = kp Delta: {_f(d['fc'], 'N m')} {_ci(d['fc_ci'])}"
        + (f" (kp = {a.kp:g} N m/rad)" if a.kp is not None else " (kp unknown: give --config or record diagnostics)"),
        f"rest: t_rest = {_f(d['t_rest'], 's')} after the run's start, x_rest = {_f(d['x_rest'], 'rad')}",
    ]
    lines += [f"WARNING: {w}" for w in d["warnings"]]
    if len(a.runs) > 1:
        lines.append(f"runs: {len(a.runs)} (a reset or a new motion after a rest starts one); the lines above are "
                     "run 0")
        for run in d["runs"]:
            lines.append(f"  run {run['run']}: from t = {_f(run['t_start'], 's')}, {run['n_run_samples']} samples, "
                         f"envelope {run['envelope']}, r = {_f(run['r'])}, fC = {_f(run['fc_identified'], 'N m')}, "
                         f"t_rest = {_f(run['t_rest'], 's')}, theory {run['theory_envelope']}, agrees "
                         f"{ {True: 'yes', False: 'NO', None: 'undecided'}[run['agrees']] }, ended by {run['end']}")
    lines += _theory_lines(a) + _model_lines(d)
    return "\n".join(lines)


def _theory_lines(a: BagAnalysis) -> list[str]:
    """The theory of the run's disk and whether the data agree with it."""
    lines: list[str] = []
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
        verdict = {True: "yes", False: "NO", None: "undecided (too few cycles, at rest, or q's 95 % interval spans a "
                                                   "class limit)"}[a.agrees]
        lines.append(f"agrees with theory: {verdict}")
    return lines


def _model_lines(d: dict) -> list[str]:
    """The identified disk and the margins."""
    lines: list[str] = []
    ident = d["identified"]
    if ident is not None:
        if ident["inertia"] is None:
            lines.append("identification: " + "; ".join(ident["notes"]))
        else:
            lines.append(f"identified disk ({ident['n_intervals']} slip chunks): m = {_f(ident['inertia'], 'kg m^2')} "
                         f"{_ci(ident['inertia_ci'])}, b = {_f(ident['viscous_damping'], 'N m s')} "
                         f"{_ci(ident['viscous_damping_ci'])}, fC = {_f(ident['coulomb_friction'], 'N m')} "
                         f"{_ci(ident['coulomb_friction_ci'])}")
            lines += [f"  {note}" for note in ident["notes"]]
    m = d["margins"]
    if m is not None:
        lines.append(f"margins ({m['disk']} disk): kp/kp_max = {_f(m['kp_over_kp_max'])}, kp/kp_cr = "
                     f"{_f(m['kp_over_kp_cr'])}, describing function stable {_f(m['df_stable'])}, largest safe kp "
                     f"{_f(m['kp_safe'], 'N m/rad')}, largest safe tau {_f(m['tau_safe'], 's')}, predicted envelope "
                     f"{m['envelope']}")
    return lines


def _ci(iv: list[float] | None) -> str:
    return "" if iv is None else f"[95 %: {_f(iv[0])} .. {_f(iv[1])}]"


def _chart(a: BagAnalysis, path: str) -> None:
    """Fig. 4 of the identified (or configured) disk with this run's operating point and the disk's intervals."""
    from sdfric_ros.charts.figure import save_figure
    from sdfric_ros.charts.stability import chart_operating_point
    from sdfric_ros.core.config import Config, Point
    from sdfric_ros.core.errors import UsageError
    from sdfric_ros.core.parameters import DiskParameters, InitialState
    p = a.parameters
    kp, tau = a.kp, p.get("sample_period")
    if kp is None or not isinstance(tau, float):
        raise UsageError("--chart needs kp and sample_period (the bag's /diagnostics or --config)")
    first = a.estimate.amplitudes[0] if a.estimate.amplitudes else float(a.series.x[0]) - a.setpoint
    ident = a.identification
    alternatives: list = []
    if a.margins_disk == "identified" and ident is not None:
        disk = DiskParameters(ident.inertia, ident.viscous_damping, ident.coulomb_friction)
        for b in (ident.viscous_damping_ci or (ident.viscous_damping,) * 2):
            for fc in (ident.coulomb_friction_ci or (ident.coulomb_friction,) * 2):
                alternatives.append(DiskParameters(ident.inertia, max(b, 0.0), max(fc, 0.0)))
        which = "identified"
    elif all(isinstance(p.get(k), float) for k in ("inertia", "viscous_damping", "coulomb_friction")):
        disk = DiskParameters(p["inertia"], p["viscous_damping"], p["coulomb_friction"])
        which = "configured"
    else:
        raise UsageError("--chart needs the disk: --identify with torque and velocity in the bag, or inertia, "
                         "viscous_damping, coulomb_friction from the bag's /diagnostics or --config")
    v_amp = p.get("velocity_amplitude")
    v_amp = v_amp if isinstance(v_amp, float) else TABLE1_VELOCITY_AMPLITUDE

    def config(d: DiskParameters) -> Config:
        return Config(d, InitialState(a.setpoint + abs(first), 0.0), {"run": Point("run", float(tau), float(kp))},
                      a.setpoint, velocity_amplitude=v_amp, source=a.path)
    chart = chart_operating_point(config(disk), [config(d) for d in alternatives],
                                  title=f"{Path(a.path).name}: the {which} disk and this run's operating point")
    from sdfric_ros.charts.figure import PLOT_FORMATS
    save_figure(chart.figure, path, "--chart", PLOT_FORMATS)


def _plot(a: BagAnalysis, path: str) -> None:
    from sdfric_ros.charts.figure import PLOT_FORMATS, save_figure
    from sdfric_ros.charts.histories import figure_bag_history
    title = f"{Path(a.path).name}: {a.topic}" + (" (truncated)" if a.truncated else "")
    fig = figure_bag_history(a.series.relative_times(), a.series.x, a.estimate, a.setpoint, title=title,
                             label=f"{a.joint} position")
    save_figure(fig, path, "--plot", PLOT_FORMATS)


def run_analyze(args: argparse.Namespace) -> int:
    if args.plot:
        from sdfric_ros.charts.figure import PLOT_FORMATS, check_output
        check_output(args.plot, "--plot", PLOT_FORMATS)
    if args.chart:
        from sdfric_ros.charts.figure import PLOT_FORMATS, check_output
        check_output(args.chart, "--chart", PLOT_FORMATS)
    a = analyze_bag(args.bag, topic=args.topic, joint=args.joint, config=args.config, point=args.point,
                    identify=args.identify, hysteresis=args.hysteresis, noise=args.noise)
    if args.plot:
        _plot(a, args.plot)
    if args.chart:
        _chart(a, args.chart)
    if args.json:
        print_json(a.as_dict())
    else:
        print(format_report(a))
        for path in (args.plot, args.chart):
            if path:
                print(f"wrote {path}")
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
    p.add_argument("--identify", action="store_true",
                   help="identify m, b, fC from the recorded torque (effort) and velocity, with 95 %% intervals")
    p.add_argument("--chart", metavar="FILE", help="Fig. 4 of the identified (or configured) disk with this run's "
                                                   "operating point (PNG, SVG, PDF)")
    p.add_argument("--hysteresis", type=real("hysteresis", low=0.0, high=1e3), metavar="RAD",
                   help="reversal hysteresis [rad] (default: the recorded one, or automatic: 8 sigma-hat or 3 "
                        "encoder counts; 0: automatic)")
    p.add_argument("--noise", type=real("noise", low=-1.0, high=1e3), metavar="RAD",
                   help="position noise sigma [rad] (default: the recorded one, or estimated; -1: estimated; 0: "
                        "noise-free data)")
    p.set_defaults(func=run_analyze)
