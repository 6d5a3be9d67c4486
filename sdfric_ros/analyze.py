"""``sdfric analyze BAG``: the envelope verdict of a recorded JointState trajectory, without ROS.

Reads a rosbag2 MCAP bag (directory or bare ``.mcap``; ours, ``ros2 bag record
-s mcap``, ``rosbags``...), decodes sensor_msgs/JointState with a hand-written
CDR decoder, and runs the monitor's estimator
(:func:`sdfric_ros.envelope.estimate_envelope`) on the header stamps and
positions of one joint.  With the loop parameters -- recorded in the bag's own
/diagnostics (DiagnosticArray key/values ``kp, sample_period, inertia,
viscous_damping, coulomb_friction, setpoint, initial_position, joint_name``, and
the estimator's ``hysteresis, rest_time`` if the monitor changed them)
or from ``--config`` -- it also prints the theory (:func:`analysis.analytic`)
and whether the measured envelope agrees with it.

A bag cut short (a SIGKILLed recorder) is analysed up to its last complete
chunk and reported as truncated.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from sdfric_ros import stability
from sdfric_ros.analysis import analytic, finite_or_none, format_value
from sdfric_ros.bag import DIAGNOSTIC_ARRAY, JOINT_STATE, BagContents, BagError, decode_diagnostic_array, read_bag
from sdfric_ros.envelope import EnvelopeEstimate, TheoryEnvelope, estimate_envelope
from sdfric_ros.parameters import ControlParameters, DiskParameters, ParameterError

DEFAULT_JOINT = "disk_joint"
#: Diagnostic keys read as loop parameters (the monitor publishes them in its status values).
PARAMETER_KEYS = ("kp", "sample_period", "inertia", "viscous_damping", "coulomb_friction", "setpoint",
                  "initial_position", "velocity_amplitude", "hysteresis", "rest_time")
_U32 = struct.Struct("<I")
_U32_BE = struct.Struct(">I")


@dataclass
class JointSeries:
    """One joint's samples from a JointState topic, in file order."""

    t: np.ndarray  # header stamps [s]
    x: np.ndarray  # positions [rad]
    v: np.ndarray  # velocities [rad/s] (nan where the message has none)
    skipped: int = 0  # messages without this joint or malformed


def joint_series(messages: Sequence[tuple[int, bytes]], joint: str) -> JointSeries:
    """Header stamps, positions and velocities of ``joint`` from CDR JointState messages.

    The names block is parsed once and re-used while its bytes repeat, so a bag of a
    fixed joint set costs a few struct lookups per message.
    """
    n = len(messages)
    ts = np.empty(n)
    xs = np.empty(n)
    vs = np.empty(n)
    k = 0
    skipped = 0
    cached: bytes | None = None
    cached_idx = -1
    cached_len = 0
    target = joint.encode()
    for _, d in messages:
        try:
            le = d[1] == 1
            e = "<" if le else ">"
            u32 = _U32 if le else _U32_BE
            sec, nsec = struct.unpack_from(e + "iI", d, 4)
            o = 16 + u32.unpack_from(d, 12)[0]
            o += (-(o - 4)) & 3
            if cached is not None and d[o:o + cached_len] == cached:
                idx = cached_idx
                o += cached_len
            else:
                start = o
                count = u32.unpack_from(d, o)[0]
                o += 4
                idx = -1
                for i in range(count):
                    o += (-(o - 4)) & 3
                    ln = u32.unpack_from(d, o)[0]
                    if idx < 0 and d[o + 4:o + 3 + ln] == target:
                        idx = i
                    o += 4 + ln
                cached, cached_idx, cached_len = d[start:o], idx, o - start
            if idx < 0:
                skipped += 1
                continue
            o += (-(o - 4)) & 3
            npos = u32.unpack_from(d, o)[0]
            o += 4
            if npos <= idx:
                skipped += 1
                continue
            o += (-(o - 4)) & 7
            x = struct.unpack_from(e + "d", d, o + 8 * idx)[0]
            o += 8 * npos
            o += (-(o - 4)) & 3
            nvel = u32.unpack_from(d, o)[0]
            if nvel > idx:
                o += 4
                o += (-(o - 4)) & 7
                v = struct.unpack_from(e + "d", d, o + 8 * idx)[0]
            else:
                v = math.nan
        except (struct.error, IndexError):
            skipped += 1
            cached = None
            continue
        ts[k] = sec + nsec * 1e-9
        xs[k] = x
        vs[k] = v
        k += 1
    return JointSeries(ts[:k], xs[:k], vs[:k], skipped)


def joint_names(messages: Sequence[tuple[int, bytes]], limit: int = 50) -> list[str]:
    """The joint names seen in the first ``limit`` messages (for error messages and defaults)."""
    from sdfric_ros.bag import decode_joint_state
    names: list[str] = []
    for _, d in messages[:limit]:
        try:
            for nm in decode_joint_state(d).name:
                if nm not in names:
                    names.append(nm)
        except ValueError:
            continue
    return names


def sampling_statistics(t: np.ndarray) -> dict:
    """Sampling-period statistics of the stamps [s]: mean, min, max, jitter (standard deviation)."""
    out = {"n_samples": int(t.size), "dt_mean": None, "dt_min": None, "dt_max": None, "dt_jitter": None,
           "non_increasing": 0}
    if t.size >= 2:
        dt = np.diff(t)
        out.update(dt_mean=float(np.mean(dt)), dt_min=float(np.min(dt)), dt_max=float(np.max(dt)),
                   dt_jitter=float(np.std(dt)), non_increasing=int(np.sum(dt <= 0.0)))
    return out


_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")


def _number(text: str) -> float | None:
    """A finite float from a diagnostic value: ``0.5``, ``5e-4``, ``0.5 N m/rad`` (leading number); else None."""
    m = _NUMBER.match(text)
    if m is None:
        return None
    f = float(m.group(1))
    return f if math.isfinite(f) else None


def diagnostics_parameters(bag: BagContents) -> dict[str, object]:
    """Loop parameters from the recorded DiagnosticArray messages (the latest value of each key wins).

    Tolerant: statuses of any name, keys matched on their last ``.``/``/`` component,
    a value's leading number is used (units after it are fine), values without one are
    ignored (``joint_name`` is kept as text).
    """
    found: dict[str, object] = {}
    for topic, info in bag.topics.items():
        if info.msgtype != DIAGNOSTIC_ARRAY:
            continue
        for _, d in bag.messages.get(topic, []):
            try:
                statuses = decode_diagnostic_array(d)
            except ValueError:
                continue
            for st in statuses:
                for key, value in st["values"].items():
                    k = key.replace("/", ".").rsplit(".", 1)[-1].strip()
                    if k == "joint_name" and value:
                        found[k] = value
                    elif k in PARAMETER_KEYS:
                        f = _number(value)
                        if f is not None:
                            found[k] = f
    return found


@dataclass
class BagAnalysis:
    """Everything ``sdfric analyze`` reports (``as_dict`` is its ``--json``)."""

    path: str
    topic: str
    joint: str
    n_messages: int
    truncated: bool
    truncation: str
    estimate: EnvelopeEstimate
    sampling: dict
    setpoint: float
    parameters: dict = field(default_factory=dict)
    parameters_source: str | None = None
    theory: dict | None = None
    agrees: bool | None = None
    series: JointSeries | None = None

    @property
    def kp(self) -> float | None:
        kp = self.parameters.get("kp")
        return float(kp) if isinstance(kp, float) else None

    def as_dict(self) -> dict:
        e = self.estimate
        kp = self.kp
        out = {"path": self.path, "topic": self.topic, "joint": self.joint, "n_messages": self.n_messages,
               "truncated": self.truncated, "truncation": self.truncation or None,
               "envelope": e.envelope, "r": finite_or_none(e.r), "c": finite_or_none(e.c),
               "q": finite_or_none(e.q), "limit_cycle_amplitude": finite_or_none(e.limit_cycle_amplitude),
               "delta": finite_or_none(e.delta), "kp": kp,
               "fc": finite_or_none(e.friction(kp)) if kp is not None else None,
               "t_rest": finite_or_none(e.t_rest), "x_rest": finite_or_none(e.x_rest),
               "n_amplitudes": len(e.amplitudes), "setpoint": self.setpoint, "sampling": self.sampling,
               "parameters_source": self.parameters_source, "parameters": self.parameters,
               "theory": self.theory, "agrees": self.agrees}
        return out


def _pick_topic(bag: BagContents, topic: str | None) -> str:
    js = [t for t, i in bag.topics.items() if i.msgtype == JOINT_STATE]
    if topic is not None:
        if topic not in bag.topics:
            raise BagError(f"--topic {topic!r} is not in the bag: topics {', '.join(bag.topics) or 'none'}")
        if bag.topics[topic].msgtype != JOINT_STATE:
            raise BagError(f"--topic {topic!r} has type {bag.topics[topic].msgtype}: a {JOINT_STATE} is needed")
        return topic
    if not js:
        raise BagError(f"bag {str(bag.path)!r} has no {JOINT_STATE} topic: topics "
                       f"{', '.join(f'{t} ({i.msgtype})' for t, i in bag.topics.items()) or 'none'}")
    if len(js) > 1:
        if "/joint_states" in js:
            return "/joint_states"
        raise BagError(f"bag has several JointState topics ({', '.join(js)}): choose one with --topic")
    return js[0]


def _theory(params: dict, estimate: EnvelopeEstimate, x_first: float, setpoint: float,
            measured_dt: float | None) -> tuple[dict | None, bool | None]:
    need = ("kp", "sample_period", "inertia", "viscous_damping", "coulomb_friction")
    if not all(isinstance(params.get(k), float) for k in need):
        return None, None
    disk = DiskParameters(params["inertia"], params["viscous_damping"], params["coulomb_friction"])
    control = ControlParameters(params["sample_period"], params["kp"], setpoint)
    x0 = float(params["initial_position"]) - setpoint if isinstance(params.get("initial_position"), float) \
        else x_first - setpoint
    v_setting = params.get("velocity_amplitude", 32.4593)
    theory = analytic("bag", disk, control, x0, v_setting)
    ch = stability.characteristic_si(disk, control)
    r_th = stability.half_cycle_ratio(ch)
    delta_th = disk.coulomb_friction / control.kp if control.kp > 0 else math.inf
    first = estimate.amplitudes[0] if estimate.amplitudes else abs(x0)
    agrees = None
    if math.isfinite(r_th) and math.isfinite(delta_th):
        th = TheoryEnvelope(r_th, delta_th, first)
        theory.update({"envelope": th.envelope, "r": finite_or_none(th.r), "c": finite_or_none(th.c),
                       "q": finite_or_none(th.q)})
        if estimate.envelope in ("concave", "linear", "convex", "growing"):
            agrees = th.envelope == estimate.envelope
    else:
        theory.update({"envelope": None, "r": None, "c": None, "q": None})
    theory["delta"] = finite_or_none(delta_th)
    if measured_dt is not None:
        theory["sample_period_measured"] = measured_dt
    return theory, agrees


def analyze_bag(path: str | Path, *, topic: str | None = None, joint: str | None = None,
                config: str | None = None, point: str | None = None) -> BagAnalysis:
    """Read a bag and estimate the envelope of one joint; BagError / ParameterError on bad input."""
    bag = read_bag(path, types=(JOINT_STATE, DIAGNOSTIC_ARRAY))
    name = _pick_topic(bag, topic)
    messages = bag.messages.get(name, [])
    if not messages:
        why = f" (truncated: {bag.truncation})" if bag.truncated else ""
        raise BagError(f"topic {name!r} of bag {str(bag.path)!r} holds no complete message{why}")
    params: dict[str, object] = diagnostics_parameters(bag)
    source = "diagnostics" if any(k in params for k in PARAMETER_KEYS) else None
    if config is not None:
        params.update(_config_parameters(config, point))
        source = f"config {config}"
    if joint is None:
        seen = joint_names(messages)
        diag_joint = params.get("joint_name")
        if isinstance(diag_joint, str) and diag_joint in seen:
            joint = diag_joint
        elif len(seen) == 1:
            joint = seen[0]
        elif DEFAULT_JOINT in seen:
            joint = DEFAULT_JOINT
        else:
            raise BagError(f"topic {name!r} has joints {', '.join(seen) or 'none'}: choose one with --joint")
    series = joint_series(messages, joint)
    if series.t.size == 0:
        seen = joint_names(messages)
        raise BagError(f"--joint {joint!r} is not in topic {name!r}: joints {', '.join(seen) or 'none'}")
    setpoint = float(params["setpoint"]) if isinstance(params.get("setpoint"), float) else 0.0
    # the monitor's estimator settings, when it recorded them, so that both give the same verdict
    settings = {k: float(params[k]) for k in ("hysteresis", "rest_time")
                if isinstance(params.get(k), float) and params[k] > 0.0}
    estimate = estimate_envelope(series.t, series.x, setpoint=setpoint, **settings)
    sampling = sampling_statistics(series.t)
    theory, agrees = _theory(params, estimate, float(series.x[0]), setpoint, sampling["dt_mean"])
    return BagAnalysis(str(bag.path), name, joint, len(messages), bag.truncated, bag.truncation, estimate,
                       sampling, setpoint, {k: v for k, v in params.items()}, source, theory, agrees, series)


def _config_parameters(path: str, point: str | None) -> dict[str, object]:
    from sdfric_ros.config import load_config
    cfg = load_config(path)
    out: dict[str, object] = {"inertia": cfg.disk.inertia, "viscous_damping": cfg.disk.viscous_damping,
                              "coulomb_friction": cfg.disk.coulomb_friction, "setpoint": cfg.setpoint,
                              "initial_position": cfg.initial.position}
    if isinstance(cfg.velocity_amplitude, float):
        out["velocity_amplitude"] = cfg.velocity_amplitude
    if point is not None:
        p = cfg.point(point)
    elif len(cfg.points) == 1:
        p = next(iter(cfg.points.values()))
    elif cfg.points:
        raise ParameterError(f"--config {path!r} has points {', '.join(cfg.points)}: choose one with --point")
    else:
        p = None
    if p is not None:
        out.update(kp=p.kp, sample_period=p.sample_period)
    return out


def plot_analysis(analysis: BagAnalysis, path: str) -> None:
    """Time history of the joint angle with the half-cycle amplitudes and the fitted envelope (PNG/SVG/PDF)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    s, e, sp = analysis.series, analysis.estimate, analysis.setpoint
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(s.t, s.x, lw=0.8, color="C0", label=f"{analysis.joint} position")
    if e.amplitudes:
        ta = np.asarray(e.amplitude_times)
        a = np.asarray(e.amplitudes)
        sign0 = 1.0 if np.interp(ta[0], s.t, s.x) >= sp else -1.0  # the sign of the first extreme
        alternate = sign0 * np.where(np.arange(a.size) % 2 == 0, 1.0, -1.0)
        ax.plot(ta, sp + alternate * a, "o", ms=3, color="C1", label="half-cycle amplitudes A_k")
        if e.r is not None and e.c is not None:
            fit = [a[0]]
            for _ in range(a.size - 1):
                fit.append(e.r * fit[-1] - e.c)
            fit = np.asarray(fit)
            label = f"fit A_(k+1) = {e.r:.4g} A_k - {e.c:.3g} ({e.envelope})"
            ax.plot(ta, sp + fit, "--", color="C3", lw=1, label=label)
            ax.plot(ta, sp - fit, "--", color="C3", lw=1)
    ax.axhline(sp, color="0.6", lw=0.5)
    ax.set_xlabel("header stamp [s]")
    ax.set_ylabel("angle [rad]")
    title = f"{Path(analysis.path).name}: {analysis.topic}"
    ax.set_title(title + (" (truncated)" if analysis.truncated else ""))
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    try:
        fig.savefig(path)
    except (OSError, ValueError) as exc:
        raise ParameterError(f"--plot {path!r} cannot be written: {getattr(exc, 'strerror', None) or exc}") from None
    finally:
        plt.close(fig)


def _f(value: object, unit: str = "") -> str:
    return format_value(value, 5, unit)


def format_report(a: BagAnalysis) -> str:
    d = a.as_dict()
    s = a.sampling
    lines = [f"bag {a.path}: topic {a.topic}, joint {a.joint}, {a.n_messages} messages"
             + (f", {a.series.skipped} skipped" if a.series is not None and a.series.skipped else "")]
    if a.truncated:
        lines.append(f"TRUNCATED: analysed the readable part ({a.truncation})")
    if a.sampling["non_increasing"] * 2 > a.sampling["n_samples"]:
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
        lines.append("theory: not computed (needs kp, sample_period, inertia, viscous_damping, coulomb_friction "
                     "from the bag's /diagnostics or --config)")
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


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``sdfric analyze`` options (registered by :func:`sdfric_ros.cli.build_parser`)."""
    p.add_argument("bag", metavar="BAG", help="rosbag2 directory or .mcap file")
    p.add_argument("--topic", metavar="T", help="JointState topic (default: the bag's only one, or /joint_states)")
    p.add_argument("--joint", metavar="NAME", help="joint name (default: the recorded joint_name, the only "
                                                   "joint, or disk_joint)")
    p.add_argument("--config", metavar="FILE", help="parameters for the theory (paper.yaml or a ROS params file)")
    p.add_argument("--point", metavar="NAME", help="with a multi-point --config: which point")
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="FILE", help="time history with the fitted envelope (PNG, SVG, PDF)")


def run(args: argparse.Namespace) -> int:
    from sdfric_ros.cli import UsageError
    try:
        a = analyze_bag(args.bag, topic=args.topic, joint=args.joint, config=args.config, point=args.point)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    if args.plot:
        plot_analysis(a, args.plot)
    if args.json:
        json.dump(a.as_dict(), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(format_report(a))
        if args.plot:
            print(f"wrote {args.plot}")
    return 0
