"""``sdfric bench estimator``: accuracy of the envelope estimator and of the identification on drive-like data.

Exact runs at the paper's points A, C, D, E, B (x0 = 0.4 rad) sampled at 1 kHz, with Gaussian position
noise or an encoder (rounding, random zero, optionally 0.3 counts of flicker), twenty seeds per cell.
Against the exact run (its reversal events fitted by the same map): the share of right / undecided /
wrong classes, the largest error of n, the bias and spread of r and of fC, t_rest's largest error, and how
often the 95 % intervals of r and fC cover the truth; the totals over issue 10's range (sigma <= 1e-3 rad,
N >= 2^10 counts/rev, N >= 2^12 with flicker), where one cell's seeds are too few to judge a coverage.  Then
the identification of m, b, fC from torque and velocity (position noise 1e-5 rad, velocity noise 1e-2
rad/s): this package's (m from chunked interval equations, b and fC from the envelope) beside the
velocity-only interval map ``v[j+1] = a v[j] + g u[j] - g fC sgn v[j]`` (least squares, the obvious alternative).
"""

from __future__ import annotations

import math
import time

import numpy as np

from sdfric_ros.bench.common import machine_line
from sdfric_ros.core.config import load_config
from sdfric_ros.core.envelope import estimate_envelope
from sdfric_ros.core.halfcycle_fit import fit_map, point_class
from sdfric_ros.core.identification import identify, with_envelope
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.point_analysis import predicted_envelope
from sdfric_ros.core.progress import Progress
from sdfric_ros.core.simulator import REVERSAL, STICK, simulate

__all__ = ["bench_estimator", "exact_amplitudes", "interval_map", "random_loop", "loop_samples"]

POINTS = ("A", "C", "D", "E", "B")
NOISE = (1e-6, 1e-5, 1e-4, 3e-4, 1e-3, 3e-3)
ENCODERS = ((10, 0.0), (12, 0.0), (12, 0.3), (16, 0.3), (20, 0.0), (8, 0.0))
SEEDS = 20
RANDOM_DISKS = 200
RANDOM_IDENTIFIED = 100
RANDOM_RESTS = 100
RANDOM_SENSORS = (("sigma 1e-5 rad", 1e-5, 0, 0.0), ("sigma 1e-4 rad", 1e-4, 0, 0.0), ("sigma 1e-3 rad", 1e-3, 0, 0.0),
                  ("2^10", 0.0, 10, 0.0), ("2^12 + flicker", 0.0, 12, 0.3), ("2^16 + flicker", 0.0, 16, 0.3),
                  ("2^8", 0.0, 8, 0.0))
RATE = 1000.0
DURATION = 3.0


def exact_amplitudes(run, x0: float) -> np.ndarray:
    """The exact run's signed half-cycle amplitudes about 0 from x0 at rest (its reversal and stick events):
    A_0 > 0, and a last stick short of the setpoint is negative."""
    xs = [x0] + [e.x for e in run.events if e.kind in (REVERSAL, STICK)]
    return math.copysign(1.0, x0) * np.array([(-1.0) ** k * value for k, value in enumerate(xs)])


def _run(point: str):
    paper = load_config()
    p = paper.point(point)
    control = paper.control(p)
    run = simulate(paper.disk, control, paper.initial, DURATION)
    t, x, v, u = loop_samples(control, run, "1kHz", DURATION)
    amplitudes = exact_amplitudes(run, paper.initial.position)
    truth = fit_map(amplitudes)
    expected = predicted_envelope(paper.disk, control, 0.4).envelope
    return paper, p, run, t, x, v, u, truth, amplitudes.size, expected


def _distort(x: np.ndarray, rng: np.random.Generator, sigma: float = 0.0, bits: int = 0,
             flicker: float = 0.0) -> np.ndarray:
    y = x + sigma * rng.standard_normal(x.size) if sigma else x.copy()
    if bits:
        q = 2 * math.pi / 2**bits
        zero = rng.uniform(0.0, q)
        y = q * np.round((y + zero + flicker * q * rng.standard_normal(x.size)) / q) - zero
    return y


def interval_map(t: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[float, float, float] | None:
    """m, b, fC from the velocity-only interval map (equal-torque intervals of one sign, uniform dt)."""
    dt = float(np.median(np.diff(t)))
    use = (u[1:] == u[:-1]) & (np.sign(v[1:]) == np.sign(v[:-1])) & (np.abs(v[:-1]) > 0.1)
    if np.count_nonzero(use) < 10:
        return None
    A = np.column_stack([v[:-1][use], u[:-1][use], -np.sign(v[:-1][use])])
    (a, g, gfc), *_ = np.linalg.lstsq(A, v[1:][use], rcond=None)
    if not 0.0 < a < 1.0 or g <= 0.0:
        return None
    beta = -math.log(a) / dt
    b = (1.0 - a) / g
    return b / beta, b, gfc / g


def _cell(point_data, sigma=0.0, bits=0, flicker=0.0) -> dict:
    paper, p, run, t, x, v, u, truth, n_exact, expected = point_data
    fc = paper.disk.coulomb_friction
    out = {"right": 0, "undecided": 0, "wrong": 0, "dn": 0, "r": [], "fc": [], "t_rest": [], "cover_r": 0,
           "cover_fc": 0, "fits": 0}
    for seed in range(SEEDS):
        rng = np.random.default_rng(1000 * seed + 7)
        e = estimate_envelope(t, _distort(x, rng, sigma, bits, flicker))
        if e.envelope == expected:
            out["right"] += 1
        elif e.envelope in ("undecided", "too_few_cycles"):
            out["undecided"] += 1
        else:
            out["wrong"] += 1
        out["dn"] = max(out["dn"], abs(len(e.amplitudes) - n_exact))
        if e.r is not None and e.delta is not None:
            out["fits"] += 1
            out["r"].append(e.r - truth.r)
            out["fc"].append(e.friction(p.kp) / fc - 1.0)
            if e.r_ci is not None and e.r_ci[0] <= truth.r <= e.r_ci[1]:
                out["cover_r"] += 1
            ci = e.friction_ci(p.kp)
            if ci is not None and ci[0] <= fc <= ci[1]:
                out["cover_fc"] += 1
        if e.t_rest is not None and run.t_rest is not None:
            out["t_rest"].append(e.t_rest - run.t_rest)
    return out


def _row(label: str, c: dict) -> str:
    r, fc = np.asarray(c["r"]), np.asarray(c["fc"])
    rest = np.abs(np.asarray(c["t_rest"])) if c["t_rest"] else None
    fits = max(c["fits"], 1)
    return (f"| {label} | {c['right']} / {c['undecided']} / {c['wrong']} | {c['dn']} | "
            + (f"{r.mean():+.1e} | {r.std():.1e} | {100 * fc.mean():+.2f} | {100 * fc.std():.2f} | "
               if r.size else "- | - | - | - | ")
            + (f"{1e3 * rest.max():.1f} | " if rest is not None and rest.size else "- | ")
            + f"{100 * c['cover_r'] / fits:.0f} | {100 * c['cover_fc'] / fits:.0f} |")


def bench_estimator(repeat: int) -> str:
    """The accuracy tables (``repeat`` is not used: every cell has :data:`SEEDS` seeds)."""
    t0 = time.perf_counter()
    data = {point: _run(point) for point in POINTS}
    cells = [(point, "noise", s) for point in POINTS for s in NOISE] + \
            [(point, "encoder", enc) for point in POINTS for enc in ENCODERS]
    lines = [f"Machine: {machine_line()}. Exact runs at A, C, D, E, B (x0 = 0.4 rad), {DURATION:g} s at "
             f"{RATE:g} Hz; {SEEDS} seeds per row. Class: right / undecided / wrong (wrong must be 0); |dn|: the "
             "largest error of the number of half-cycle amplitudes; r: bias and spread against the exact run's; "
             "fC = kp c / (1 + r): bias and spread [%]; t_rest: largest error [ms] against the exact stop; "
             "coverage: how often the 95 % intervals of r and of fC hold the true value [%].",
             "",
             "| point, data | class r/u/w | \\|dn\\| | r bias | r sd | fC bias [%] | fC sd [%] | t_rest max [ms] | "
             "cover r [%] | cover fC [%] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    total = dict.fromkeys(("right", "undecided", "wrong", "cover_r", "cover_fc", "fits", "cells"), 0)
    outside: list[tuple[str, dict]] = []
    with Progress("estimator accuracy") as bar:
        for k, (point, kind, value) in enumerate(cells):
            if kind == "noise":
                label = f"{point}, sigma {value:g} rad"
                c = _cell(data[point], sigma=value)
                required = value <= 1e-3
            else:
                bits, flicker = value
                label = f"{point}, encoder 2^{bits}" + (f" + {flicker:g} count flicker" if flicker else "")
                c = _cell(data[point], bits=bits, flicker=flicker)
                required = bits >= (12 if flicker else 10)
            lines.append(_row(label, c))
            if required:
                total["cells"] += 1
                for key in total.keys() - {"cells"}:
                    total[key] += c[key]
            else:
                outside.append((label, c))
            bar((k + 1) / len(cells))
    runs, fits = total["right"] + total["undecided"] + total["wrong"], max(total["fits"], 1)
    lines += ["", f"Over issue 10's range ({total['cells']} cells, {runs} runs): class right / undecided / wrong "
                  f"{total['right']} / {total['undecided']} / {total['wrong']}; the 95 % intervals cover r in "
                  f"{100 * total['cover_r'] / fits:.1f} % and fC in {100 * total['cover_fc'] / fits:.1f} % of the "
                  f"{total['fits']} fits."]
    wrong = [f"{label} ({c['wrong']})" for label, c in outside if c["wrong"]]
    lines += ["", f"Beyond it ({len(outside)} cells: the larger noise, the coarser encoder): class right / undecided / "
                  "wrong " + " / ".join(str(sum(c[key] for _, c in outside)) for key in ("right", "undecided", "wrong"))
                  + ("; wrong in " + ", ".join(wrong) if wrong else "") + "."]
    lines += _random_disks_table()
    lines += _random_rest_line()
    lines += _identification_table(data)
    lines += ["", f"Wall time of this suite: {time.perf_counter() - t0:.0f} s."]
    return "\n".join(lines)


def random_loop(rng: np.random.Generator, duration: float = 4.0):
    """A disk, loop and x0 drawn log-uniformly (m 2e-5..3e-4, b 2e-5..1e-3, fC 2e-3..3e-2, kp 0.05..1.5,
    tau 2e-4..5e-3, |x0| 0.1..1 rad with fC/kp <= 0.3 |x0|) and its exact run over ``duration``:
    ``(disk, control, x0, run)``, or None unless it comes to rest after four amplitudes or more."""
    def lu(a: float, b: float) -> float:
        return math.exp(rng.uniform(math.log(a), math.log(b)))
    m, b, fc, kp, tau = lu(2e-5, 3e-4), lu(2e-5, 1e-3), lu(2e-3, 3e-2), lu(0.05, 1.5), lu(2e-4, 5e-3)
    x0 = float(rng.uniform(0.1, 1.0) * rng.choice([-1.0, 1.0]))
    if fc / kp > 0.3 * abs(x0):
        return None
    disk, control = DiskParameters(m, b, fc, fc), ControlParameters(tau, kp)
    run = simulate(disk, control, InitialState(x0, 0.0), duration)
    if run.t_rest is None or exact_amplitudes(run, x0).size < 4:
        return None
    return disk, control, x0, run


def _random_runs(seed: int, n: int, label: str):
    """``n`` :func:`random_loop` draws (the ones that do not come to rest skipped) from ``seed``, each with its
    1 kHz samples, behind a progress bar: yields ``(rng, disk, control, x0, run, t, x)`` (the sensor's noise is
    drawn from the same ``rng`` between draws)."""
    rng = np.random.default_rng(seed)
    disks = 0
    with Progress(label) as bar:
        while disks < n:
            drawn = random_loop(rng)
            if drawn is None:
                continue
            disks += 1
            disk, control, x0, run = drawn
            t, x, _, _ = loop_samples(control, run, "1kHz")
            yield rng, disk, control, x0, run, t, x
            bar(disks / n)


def _random_disks_table() -> list[str]:
    """Right / undecided / wrong classes on random disks (cases no table row names), one draw per sensor."""
    counts = {label: [0, 0, 0, 0] for label, *_ in RANDOM_SENSORS}  # right, undecided, wrong; n off by > 2
    for rng, _, _, x0, run, t, x in _random_runs(2026, RANDOM_DISKS, "random disks"):
        exact = exact_amplitudes(run, x0)
        truth = fit_map(exact)
        expected = point_class(truth.r, truth.c, truth.first_amplitude)[0]
        for label, sigma, bits, flicker in RANDOM_SENSORS:
            e = estimate_envelope(t, _distort(x, rng, sigma, bits, flicker))
            k = 0 if e.envelope == expected else 1 if e.envelope in ("undecided", "too_few_cycles") else 2
            counts[label][k] += 1
            counts[label][3] += abs(len(e.amplitudes) - exact.size) > 2
    return ["", f"Random disks ({RANDOM_DISKS} drawn log-uniformly: m 2e-5..3e-4 kg m^2, b 2e-5..1e-3 N m s, "
                "fC 2e-3..3e-2 N m, kp 0.05..1.5 N m/rad, tau 0.2..5 ms, |x0| 0.1..1 rad; each at rest within 4 s "
                "after four amplitudes or more), 1 kHz, one draw per sensor; class right / undecided / wrong "
                "against the class of the exact run's own amplitudes (and how many counted more than two "
                "half-cycle amplitudes too many or too few): "
                + "; ".join(f"{label} {r} / {u} / {w} ({n})" for label, (r, u, w, n) in counts.items()) + "."]


def _random_rest_line() -> list[str]:
    """t_rest against the exact stop on random disks, for issue 10's sensors (sigma <= 1e-6, N >= 2^20)."""
    sensors = (("sigma 1e-6 rad", 1e-6, 0), ("2^20", 0.0, 20), ("2^22", 0.0, 22))
    errors: dict[str, list[float]] = {label: [] for label, *_ in sensors}
    for rng, _, _, _, run, t, x in _random_runs(2028, RANDOM_RESTS, "random rests"):
        for label, sigma, bits in sensors:
            e = estimate_envelope(t, _distort(x, rng, sigma, bits))
            errors[label].append(math.inf if e.t_rest is None else abs(e.t_rest - run.t_rest) * 1e3)
    parts = [f"{label} {sum(v <= 5.0 for v in errors[label])} within 5 ms, 95th percentile "
             f"{np.percentile(errors[label], 95):.1f} ms, largest {max(errors[label]):.1f} ms" for label, *_ in sensors]
    return ["", f"Random disks ({RANDOM_RESTS} drawn as above), t_rest against the exact run's last stop: "
                + "; ".join(parts) + "."]


def loop_samples(control: ControlParameters, run, convention: str, duration: float = 4.0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """t, x, v and the effort of a run: ``"1kHz"`` reads the torque at each instant of a :data:`RATE` stream (the
    controller at its own tau); ``"interval"`` and ``"held"`` sample at the loop's tau with this package's plant's
    effort (the torque over the interval that ended at the stamp) or ros2_control's (the torque from it on)."""
    tau = control.sample_period
    if convention == "1kHz":
        t = np.arange(0.0, duration, 1.0 / RATE)
        u = run.u[np.minimum((t / tau + 1e-9).astype(np.int64), run.n_samples - 1)]
    else:
        n = min(run.n_samples, int(duration / tau))
        t = np.arange(n) * tau
        u = np.concatenate([[0.0], run.u[:n - 1]]) if convention == "interval" else run.u[:n]
    x, v = run.dense(t)
    return t, x, v, u


def _random_identification_line() -> str:
    """m, b, fC identified on random disks in the three effort conventions: within 1 % and covered."""
    rng = np.random.default_rng(2027)
    loops = []
    while len(loops) < RANDOM_IDENTIFIED:
        drawn = random_loop(rng)
        if drawn is not None:
            loops.append(drawn)
    parts = []
    with Progress("random identification") as bar:
        for k, convention in enumerate(("1kHz", "interval", "held")):
            claimed, within, covered = 0, np.zeros(3, int), np.zeros(3, int)
            for disk, control, _, run in loops:
                t, x, v, u = loop_samples(control, run, convention)
                xs, vs = x + 1e-5 * rng.standard_normal(x.size), v + 1e-2 * rng.standard_normal(v.size)
                e = estimate_envelope(t, xs)
                ident = with_envelope(identify(t, xs, vs, u), e.r, e.r_ci, e.delta, e.delta_ci, control.kp,
                                      control.sample_period)
                values = (ident.inertia, ident.viscous_damping, ident.coulomb_friction)
                if None in values:
                    continue
                truth = (disk.inertia, disk.viscous_damping, disk.coulomb_friction)
                cis = (ident.inertia_ci, ident.viscous_damping_ci, ident.coulomb_friction_ci)
                claimed += 1
                within += [abs(value / true - 1) <= 0.01 for value, true in zip(values, truth)]
                covered += [ci is not None and ci[0] <= true <= ci[1] for ci, true in zip(cis, truth)]
            parts.append(f"{convention} {claimed} identified, within 1 % {'/'.join(map(str, within))}, covered "
                         f"{'/'.join(map(str, covered))}")
            bar((k + 1) / 3)
    return (f"Random disks ({RANDOM_IDENTIFIED} drawn as above; position noise 1e-5 rad, velocity noise 1e-2 rad/s): "
            "m / b / fC within 1 % and inside their 95 % intervals, for the torque read at 1 kHz from a controller "
            "at its own tau (1kHz), and sampled at tau with this package's effort (interval) or ros2_control's "
            "(held): " + "; ".join(parts) + ".")


def _identification_table(data: dict) -> list[str]:
    """m, b, fC identified from noisy torque and velocity at every point, beside the velocity-only interval map."""
    lines = ["",
             "Identification from torque and velocity (position noise 1e-5 rad, velocity noise 1e-2 rad/s, "
             f"{SEEDS} seeds): relative error mean +- spread [%] and coverage of the 95 % intervals; beside the "
             "velocity-only interval map (no intervals).",
             "",
             "| point | m [%] | b [%] | fC [%] | coverage m / b / fC | interval map: m [%] | b [%] | fC [%] |",
             "|---|---|---|---|---|---|---|---|"]
    for point in POINTS:
        paper, p, run, t, x, v, u, _, _, _ = data[point]
        truth = (paper.disk.inertia, paper.disk.viscous_damping, paper.disk.coulomb_friction)
        ours, theirs, cover = [], [], [0, 0, 0]
        for seed in range(SEEDS):
            rng = np.random.default_rng(seed)
            xs = x + 1e-5 * rng.standard_normal(x.size)
            vs = v + 1e-2 * rng.standard_normal(v.size)
            e = estimate_envelope(t, xs)
            ident = with_envelope(identify(t, xs, vs, u), e.r, e.r_ci, e.delta, e.delta_ci, p.kp, p.sample_period)
            values = (ident.inertia, ident.viscous_damping, ident.coulomb_friction)
            cis = (ident.inertia_ci, ident.viscous_damping_ci, ident.coulomb_friction_ci)
            if None not in values:
                ours.append([100 * (val / tr - 1) for val, tr in zip(values, truth)])
                for k, (ci, tr) in enumerate(zip(cis, truth)):
                    cover[k] += ci is not None and ci[0] <= tr <= ci[1]
            alt = interval_map(t, vs, u)
            if alt is not None:
                theirs.append([100 * (val / tr - 1) for val, tr in zip(alt, truth)])

        def fmt(rows: list, k: int) -> str:
            if not rows:
                return "-"
            col = np.asarray(rows)[:, k]
            return f"{col.mean():+.3f} +- {col.std():.3f}"
        lines.append(f"| {point} | {fmt(ours, 0)} | {fmt(ours, 1)} | {fmt(ours, 2)} | "
                     f"{cover[0]}/{cover[1]}/{cover[2]} of {len(ours)} | {fmt(theirs, 0)} | {fmt(theirs, 1)} | "
                     f"{fmt(theirs, 2)} |")
    return lines + ["", _random_identification_line()]
