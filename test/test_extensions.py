"""The four extensions of the paper's loop (input delay, PD, static friction, encoder quantum) in the exact
simulators: against solve_ivp with events, scalar against batch, and the paper's loop bit for bit."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sdfric_ros.core.batch import REST, simulate_batch
from sdfric_ros.core.config import load_config
from sdfric_ros.core.errors import ParameterError
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState, delay_split
from sdfric_ros.core.reference import simulate_ode
from sdfric_ros.core.simulator import CommandPipeline, Encoder, STICK, simulate

GOLDEN = json.loads((Path(__file__).parent / "data" / "paper_loop_golden.json").read_text())


def _random_case(rng: np.random.Generator, extensions: tuple[str, ...]) -> tuple[DiskParameters, ControlParameters]:
    """A random disk and a gain well inside the frictionless limit of its delayed/PD loop."""
    m = 10 ** rng.uniform(-5, -3.5)
    b = 10 ** rng.uniform(-5, -3)
    fc = 10 ** rng.uniform(-3, -1.5)
    fs = fc * rng.uniform(1.1, 2.0) if "fs" in extensions else None
    tau = 10 ** rng.uniform(-3.5, -2.5)
    kd = b * rng.uniform(0.2, 2.0) if "kd" in extensions else 0.0
    delay = tau * rng.choice([0.3, 0.5, 1.0, 1.7]) if "delay" in extensions else 0.0
    quantum = 2 * math.pi / 2 ** int(rng.integers(10, 16)) if "q" in extensions else 0.0
    kp_limit = 2 * (b + kd) / ((1 + 2 * delay / tau) * tau)
    kp = kp_limit * rng.uniform(0.3, 3.0)  # both sides of the frictionless limit: friction decides
    kp = max(kp, 3 * fc / 0.4)  # a band well inside x0 = 0.4 rad: the disk moves
    return DiskParameters(m, b, fc, fs), ControlParameters(tau, kp, kd=kd, input_delay=delay,
                                                           position_quantum=quantum)


CASES = [("delay",), ("kd",), ("fs",), ("q",), ("delay", "kd", "fs", "q")]


@pytest.mark.parametrize("extensions", CASES, ids=["+".join(c) for c in CASES])
@pytest.mark.parametrize("seed", range(3))
def test_exact_simulator_matches_solve_ivp(extensions, seed):
    disk, control = _random_case(np.random.default_rng([seed, sum(map(ord, "".join(extensions)))]),
                                 extensions)
    # at least two natural half-periods pi sqrt(m/kp): it reverses or sticks
    duration = min(3000 * control.sample_period, max(300 * control.sample_period,
                                                      3 * math.pi * math.sqrt(disk.inertia / control.kp)))
    run = simulate(disk, control, InitialState(0.4, 0.0), duration)
    _, x_ode, v_ode = simulate_ode(disk, control, InitialState(0.4, 0.0), duration)
    scale = max(1.0, float(np.max(np.abs(run.x))))
    assert np.max(np.abs(run.x - x_ode)) <= 1e-9 * scale, (disk, control)
    assert np.max(np.abs(run.v - v_ode)) <= 1e-6 * max(1.0, float(np.max(np.abs(run.v))))
    assert run.n_reversals + sum(e.kind == STICK for e in run.events) >= 1  # it did move and stop at least once


@pytest.mark.parametrize("extensions", CASES, ids=["+".join(c) for c in CASES])
def test_batch_matches_scalar_with_extensions(extensions):
    rng = np.random.default_rng(len(extensions) * 7 + 1)
    cases = [_random_case(rng, extensions) for _ in range(12)]
    cols = {k: np.array([getattr(d, a) if hasattr(d, a) else getattr(c, a) for d, c in cases])
            for k, a in [("inertia", "inertia"), ("viscous_damping", "viscous_damping"),
                         ("coulomb_friction", "coulomb_friction"), ("static_friction", "static_friction"),
                         ("sample_period", "sample_period"), ("kp", "kp"), ("kd", "kd"),
                         ("input_delay", "input_delay"), ("position_quantum", "position_quantum")]}
    duration = 0.4
    res = simulate_batch(x0=0.4, duration=duration, record=True, stop_growing=False, **cols)
    for i, (disk, control) in enumerate(cases):
        run = simulate(disk, control, InitialState(0.4), duration)
        n = run.n_samples
        scale = max(1.0, float(np.max(np.abs(run.x))))
        assert np.nanmax(np.abs(res.x[i, :n] - run.x)) <= 1e-12 * scale
        assert str(res.outcomes()[i]) == str(run.outcome) or run.outcome == "limit_cycle"
        if run.at_rest:
            assert res.outcome[i] == REST and res.t_rest[i] == pytest.approx(run.t_rest, abs=1e-12)


def _digest(run) -> str:
    return hashlib.sha256(run.x.tobytes() + run.v.tobytes() + run.u.tobytes()).hexdigest()


def test_defaults_reproduce_the_paper_loop_bit_for_bit():
    """The trajectories at A-F and a 40 x 40 batch grid, hashed before the extensions existed."""
    cfg = load_config()
    for name, point in cfg.points.items():
        run = simulate(cfg.disk, cfg.control(point), cfg.initial, cfg.duration)
        assert _digest(run) == GOLDEN[name]["sha256_x_v_u"], name
        assert run.t_rest == GOLDEN[name]["t_rest"] and len(run.events) == GOLDEN[name]["n_events"]
        explicit = ControlParameters(point.sample_period, point.kp, kd=0.0, input_delay=0.0, position_quantum=0.0)
        same_disk = DiskParameters(cfg.disk.inertia, cfg.disk.viscous_damping, cfg.disk.coulomb_friction,
                                   cfg.disk.coulomb_friction)
        assert _digest(simulate(same_disk, explicit, cfg.initial, cfg.duration)) == GOLDEN[name]["sha256_x_v_u"]
    taus = np.geomspace(2e-4, 5e-3, 40)[:, None]
    kps = np.geomspace(0.02, 2, 40)[None, :]
    d = cfg.disk
    b = simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, taus, kps, 0.4, duration=2.0,
                       kernel="numpy")  # the vectorised reference, unchanged since the hashes were taken
    digest = hashlib.sha256(b.outcome.tobytes() + b.t_rest.tobytes() + b.x_final.tobytes() + b.v_final.tobytes()
                            + b.n_samples.tobytes()).hexdigest()
    assert digest == GOLDEN["batch_40x40"]
    # the compiled kernel (the default) is the scalar simulator bit for bit on the same grid
    c = simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, taus, kps, 0.4, duration=2.0)
    assert np.array_equal(c.outcome, b.outcome) and np.array_equal(c.n_samples, b.n_samples)
    for i, k in [(0, 0), (7, 31), (20, 20), (39, 5), (33, 12), (39, 39)]:
        run = simulate(d, ControlParameters(float(taus[i, 0]), float(kps[0, k])), InitialState(0.4), 2.0)
        last = int(c.n_samples[i, k]) - 1
        assert (c.x_final[i, k], c.v_final[i, k]) == (run.x[last], run.v[last])
        assert run.t_rest is None or c.t_rest[i, k] == run.t_rest


def test_static_friction_holds_until_breakaway_then_slips_with_coulomb():
    disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2, 2.0e-2)
    # |u| = kp x0 = 0.018 N m: above fC, below fS -> never moves
    run = simulate(disk, ControlParameters(2e-3, 0.045), InitialState(0.4), 1.0)
    assert run.at_rest and run.t_rest == 0.0 and np.all(run.x == 0.4)
    # the paper's disk (fS = fC) moves at the same point
    assert simulate(DiskParameters(7.58e-5, 1e-4, 1.05e-2), ControlParameters(2e-3, 0.045),
                    InitialState(0.4), 1.0).x[-1] < 0.4
    # the rest band is +-fS/kp: it stops farther from the setpoint than with fS = fC
    kp = 0.5
    stuck = simulate(disk, ControlParameters(2e-3, kp), InitialState(0.4), 5.0)
    assert stuck.at_rest and abs(stuck.x_rest) <= disk.static_friction / kp


def test_delay_torque_is_zero_until_the_first_command_acts():
    disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2)
    control = ControlParameters(1e-3, 0.5, input_delay=2.5e-3)
    run = simulate(disk, control, InitialState(0.4), 0.02)
    assert np.all(run.x[:3] == 0.4)  # t_0..t_2: no command acts before 2.5 ms
    assert run.x[3] < 0.4  # from 2.5 ms the first command moves it
    first_slip = min(e.t for e in run.events)
    assert first_slip == pytest.approx(2.5e-3, abs=1e-15)


def test_quantized_sampling_is_what_the_controller_sees():
    q = 2 * math.pi / 4096
    control = ControlParameters(2e-3, 0.5, position_quantum=q)
    run = simulate(DiskParameters(7.58e-5, 1e-4, 1.05e-2), control, InitialState(0.4), 1.0)
    expected = q * np.floor(run.x / q + 0.5)
    assert np.array_equal(run.measured, expected)
    assert np.allclose(run.u, -0.5 * run.measured, rtol=0, atol=1e-15)
    assert Encoder(q).read(0.4) == control.measure(0.4)


def test_noise_sequence_is_the_encoders():
    enc = Encoder(0.0, 1e-6, seed=7)
    run = simulate(DiskParameters(7.58e-5, 1e-4, 1.05e-2), ControlParameters(2e-3, 0.5), InitialState(0.4), 0.1,
                   position_noise=1e-6, noise_seed=7)
    assert np.array_equal(run.measured[:10], [enc.read(x) for x in run.x[:10]])


def test_pd_first_sample_has_no_derivative_term():
    control = ControlParameters(2e-3, 0.5, kd=1e-3)
    run = simulate(DiskParameters(7.58e-5, 1e-4, 1.05e-2), control, InitialState(0.4), 0.01)
    assert run.u[0] == -0.5 * 0.4
    assert run.u[1] == pytest.approx(-0.5 * run.x[1] - 1e-3 * (run.x[1] - run.x[0]) / 2e-3, rel=1e-15)


def test_pipeline_and_delay_split():
    assert delay_split(0.0, 1e-3) == (0, 0.0)
    assert delay_split(3e-3, 1e-3) == (3, 0.0)
    n, off = delay_split(3.3e-3, 1e-3)
    assert n == 3 and off == pytest.approx(3e-4)
    line = CommandPipeline(2, 1e-4)
    got = [line.push(float(k)) for k in range(1, 6)]
    assert got == [(0.0, 0.0), (0.0, 0.0), (0.0, 1.0), (1.0, 2.0), (2.0, 3.0)]


@pytest.mark.parametrize("kwargs, name", [({"static_friction": 0.01}, "static_friction"),
                                          ({"static_friction": math.nan}, "static_friction")])
def test_bad_static_friction(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        DiskParameters(7.58e-5, 1e-4, 1.05e-2, **kwargs)


@pytest.mark.parametrize("name, value", [("kd", -1.0), ("input_delay", -1e-3), ("input_delay", math.inf),
                                         ("position_quantum", -1e-6), ("kd", math.nan)])
def test_bad_control_extension(name, value):
    with pytest.raises(ParameterError, match=name):
        ControlParameters(2e-3, 0.5, **{name: value})
    with pytest.raises(ParameterError, match=name):
        simulate_batch(7.58e-5, 1e-4, 1.05e-2, 2e-3, 0.5, 0.4, duration=0.1, **{name: value})


# --- the CLI: flags, JSON keys, config keys ---------------------------------------------------------

def _json(capsys, argv):
    from sdfric_ros.cli.main import main
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_stability_delay_and_kd_limits(capsys):
    b, tau = 1e-4, 1e-3
    out = _json(capsys, ["stability", "--tau", "1e-3", "--kp", "0.1", "--delay", "5e-4", "--json"])
    assert out["kp_max"] == pytest.approx(0.100, rel=0.01) and out["kp_cr_method"] == "simulated"
    assert out["x0_cr"] is None and out["kp_cr"] > out["kp_max"]
    out = _json(capsys, ["stability", "--tau", "1e-3", "--kp", "0.1", "--kd", "1e-4", "--json"])
    assert out["kp_max"] == pytest.approx(2 * (b + 1e-4) / tau, rel=0.01)
    plain = _json(capsys, ["stability", "--tau", "1e-3", "--kp", "0.1", "--json"])
    assert plain["kp_cr_method"] == "eq24" and plain["kp_max"] == pytest.approx(2 * b / tau, rel=0.01)
    q = _json(capsys, ["stability", "--tau", "1e-3", "--kp", "0.1", "--quantum", "1e-3", "--json"])
    assert q["kp_cr_method"] == "eq24" and q["kp_passivity"] == pytest.approx(min(2 * b / tau, 2 * 1.05e-2 / 1e-3))
    assert q["rest_band"] == pytest.approx(1.05e-2 / 0.1 + 5e-4)
    fs = _json(capsys, ["stability", "--tau", "2e-3", "--kp", "0.5", "--fs", "1.5e-2", "--json"])
    assert fs["kp_cr_method"] == "simulated" and fs["rest_band"] == pytest.approx(1.5e-2 / 0.5)


def test_simulated_kp_cr_agrees_with_eq24_on_the_paper_loop():
    """The simulated route reproduces Eq. 24 where both apply (a lower bound within its tolerance)."""
    from sdfric_ros.core import loop_limits, stability
    disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2)
    for tau in (1.25e-3, 2e-3, 4e-3):
        eq24 = stability.kp_critical(disk, tau, 0.4)
        sim = loop_limits.simulated_kp_critical(disk, ControlParameters(tau, 1.0), 0.4)
        assert sim == pytest.approx(eq24, rel=3e-3) and sim <= eq24 * (1 + loop_limits.KP_CR_RTOL)


@pytest.mark.parametrize("argv, needle", [
    (["stability", "--tau", "2e-3", "--kp", "0.5", "--fs", "1e-3"], "static_friction = 0.001 is below"),
    (["stability", "--tau", "2e-3", "--kp", "0.5", "--delay", "-1e-3"], "--delay = -0.001 is out of range"),
    (["simulate", "--point", "A", "--kd", "nan"], "--kd = nan is not finite"),
    (["simulate", "--point", "A", "--quantum", "2"], "--quantum = 2 is out of range"),
    (["chart", "--kind", "delay", "--delay", "inf"], "--delay = inf is not finite"),
])
def test_bad_extension_flags_one_line_exit_2(argv, needle, capsys):
    from sdfric_ros.cli.main import main
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_simulate_and_points_take_the_extensions(capsys, tmp_path):
    out = _json(capsys, ["simulate", "--point", "A", "--delay", "1e-3", "--json"])
    assert out["outcome"] == "growing"  # A sits close to its limit: half a sample of delay destabilises it
    cfg = tmp_path / "ext.yaml"
    cfg.write_text("disk: {inertia: 7.58e-5, viscous_damping: 1.0e-4, coulomb_friction: 1.05e-2, "
                   "static_friction: 1.2e-2}\ninitial: {position: 0.4}\n"
                   "control: {kd: 5.0e-5, input_delay: 2.0e-4, position_quantum: 1.5e-3}\n"
                   "points: {P: {sample_period: 1.0e-3, kp: 0.2}}\n")
    rows = _json(capsys, ["points", "--config", str(cfg), "--json"])
    assert rows[0]["kp_cr_method"] == "simulated" and rows[0]["outcome"] in ("rest", "growing", "undecided")
    disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2, 1.2e-2)
    control = ControlParameters(1e-3, 0.2, kd=5e-5, input_delay=2e-4, position_quantum=1.5e-3)
    run = simulate(disk, control, InitialState(0.4), 5.0)
    assert rows[0]["outcome"] == run.outcome and rows[0]["t_rest"] == run.t_rest
    bad = tmp_path / "bad.yaml"
    bad.write_text(cfg.read_text().replace("static_friction: 1.2e-2", "static_friction: 1.0e-2"))
    from sdfric_ros.cli.main import main
    assert main(["points", "--config", str(bad)]) == 2
    assert "static_friction = 0.01 is below coulomb_friction" in capsys.readouterr().err


def test_a_simulated_limit_stops_soon_after_its_cancel_event():
    """The monitor's worker sets the event when the node stops: the computation must not run on."""
    import threading
    from sdfric_ros.core import loop_limits
    event = threading.Event()
    disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2)
    control = ControlParameters(3.3e-4, 1.0, input_delay=1e-4)
    seen: list[float] = []
    original = loop_limits._check_cancel

    def watch(fraction: float) -> None:  # cancel once the first batch run is a tenth done
        seen.append(fraction)
        if fraction >= 0.1:
            event.set()
        original(fraction)
    loop_limits._check_cancel = watch
    try:
        with pytest.raises(loop_limits.Cancelled), loop_limits.cancellable(event):
            loop_limits.simulated_kp_critical(disk, control, 0.4, sample_periods=np.array([3.3e-4, 5e-4]))
    finally:
        loop_limits._check_cancel = original
    assert 0.1 <= seen[-1] < 0.2  # checked every 1 % of a run: stopped at the next check
    assert loop_limits.simulated_kp_critical(disk, ControlParameters(2e-3, 1.0, kd=1e-4), 0.4) is not None
