"""Real drive data (issue 10): bags written by rosbags from exact runs at A, C, D, E, B, distorted like a drive's
/joint_states, analysed by ``sdfric analyze`` -- the class, n, r, fC, t_rest, intervals, runs, setpoint, the
identification of m, b, fC and the monitor's agreement with analyze, as measured numbers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sdfric_ros.bags.analysis import analyze_bag
from sdfric_ros.bags.joint_reader import joint_series
from sdfric_ros.bags.reader import read_bag
from sdfric_ros.core.envelope import EnvelopeEstimator, estimate_envelope
from sdfric_ros.core.halfcycle_fit import fit_map
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.point_analysis import predicted_envelope
from sdfric_ros.core.simulator import simulate
from sdfric_ros.ros.monitor_logic import MonitorLogic

from drive_bags import EXPECTED, PAPER, drive, exact_amplitudes, loop_parameters, write_bag

FC = PAPER.disk.coulomb_friction
POINTS = ("A", "C", "D", "E", "B")


def _analyze(tmp_path, d, name, **kw):
    params = kw.pop("parameters", loop_parameters(d.point))
    bag = write_bag(tmp_path / name, d, parameters=params, **{k: kw.pop(k) for k in list(kw)
                                                                if k in ("stamps_ns", "velocity", "effort",
                                                                         "joints", "order")})
    return analyze_bag(bag, **kw)


def _truth(point):
    run = drive(point).run
    a = exact_amplitudes(run)
    return fit_map(a), a.size, run


@pytest.mark.parametrize("sigma", [1e-6, 1e-4, 1e-3])
@pytest.mark.parametrize("point", POINTS)
def test_gaussian_noise_gives_the_class_n_r_and_fc(tmp_path, point, sigma):
    truth, n_exact, _ = _truth(point)
    a = _analyze(tmp_path, drive(point, sigma=sigma, seed=11), "bag")
    e = a.estimate
    assert e.envelope == EXPECTED[point], (e.envelope, e.q_ci)
    assert abs(len(e.amplitudes) - n_exact) <= 2
    assert abs(e.friction(a.kp) / FC - 1) <= 0.03
    assert abs(e.r - truth.r) <= (0.004 if sigma <= 1e-4 else 0.01)
    assert e.noise_std == pytest.approx(sigma, rel=0.5) or point == "B"  # B never rests: an overestimate


@pytest.mark.parametrize("bits, flicker, fc_tol", [(12, 0.0, 0.03), (12, 0.3, 0.03), (16, 0.3, 0.03), (20, 0.0, 0.03),
                                                    (10, 0.0, 0.05)])
@pytest.mark.parametrize("point", POINTS)
def test_encoder_counts_give_the_class_and_fc(tmp_path, point, bits, flicker, fc_tol):
    a = _analyze(tmp_path, drive(point, counts=2**bits, flicker=flicker, seed=5), "bag")
    e = a.estimate
    assert e.envelope == EXPECTED[point], (e.envelope, e.q_ci, e.quantum)
    assert e.quantum == pytest.approx(2 * np.pi / 2**bits, rel=1e-6) or bits >= 20  # 2^20: too few 1-count steps
    assert abs(e.friction(a.kp) / FC - 1) <= fc_tol


def test_a_fine_flickering_encoder_is_recognised_at_its_first_one_count_step(tmp_path):
    """E at 2^16 counts/rev with 0.3 counts of flicker: the one-count steps first appear at the last half-cycle;
    q-hat is known from there (the remembered steps), so the rest band is the lattice's and a flicker is never
    counted as a last half-cycle (it was, in 9 of 20 seeds: undecided)."""
    truth, n_exact, _ = _truth("E")
    for seed in range(6):
        e = _analyze(tmp_path, drive("E", counts=2**16, flicker=0.3, seed=20 + seed), f"bag{seed}").estimate
        assert e.envelope == "concave", (seed, e.envelope, e.q_ci)
        assert len(e.amplitudes) == n_exact, seed


def test_linear_d_at_2_10_counts_is_linear(tmp_path):
    """D at 2^10 counts/rev (about 6 counts of amplitude lost per half-cycle): the reversals refitted from the
    whole run (core/oscillation_fit.py) name it linear in 20 of 20 seeds; each reversal's own samples named it
    in 7 of 20, the rest undecided.  Never another class."""
    classes = [_analyze(tmp_path, drive("D", counts=2**10, seed=seed), f"bag{seed}").estimate.envelope
               for seed in range(10)]
    assert set(classes) <= {"linear", "undecided"}, classes
    assert classes.count("linear") >= 9, classes


def test_a_rest_longer_than_the_ring_keeps_the_refitted_reversals():
    """The reversals are refitted from the run's samples; a run at rest keeps them, so 10 s more of rest (the
    motion long gone from the 4096-sample ring) change nothing."""
    for seed in range(3):
        short, long = (drive("D", counts=2**10, seed=seed, duration=duration) for duration in (3.0, 13.0))
        a, b = estimate_envelope(short.t, short.x), estimate_envelope(long.t, long.x)
        assert (b.amplitudes, b.r, b.c, b.envelope) == (a.amplitudes, a.r, a.c, a.envelope)


@pytest.mark.parametrize("point, sensor", [("D", dict(counts=2**10)), ("B", dict(counts=2**10)),
                                           ("D", dict(sigma=1e-4)), ("A", dict(sigma=1e-3))])
def test_the_online_estimate_read_along_the_way_is_the_batch_one(point, sensor):
    """The monitor reads the estimate at every status: the whole-run refit it caches (on a lattice, under noise),
    moving or at rest, is at every point the batch estimate of the samples so far."""
    d = drive(point, seed=4, **sensor)
    est = EnvelopeEstimator()
    checkpoints = set(range(150, d.t.size, 250)) | {d.t.size - 1}
    for k, (ti, xi) in enumerate(zip(d.t.tolist(), d.x.tolist())):
        est.update(ti, xi)
        if k in checkpoints or k % 37 == 0:
            online = est.estimate()
            if k in checkpoints:
                assert online == estimate_envelope(d.t[:k + 1], d.x[:k + 1]), k


@pytest.mark.parametrize("point", POINTS)
def test_no_confident_wrong_verdict_on_bad_sensors(tmp_path, point):
    """Coarse encoders and heavy noise: the class is right or undecided, never another one."""
    for k, kw in enumerate([dict(counts=2**8), dict(counts=2**9, flicker=0.5), dict(sigma=3e-3), dict(sigma=1e-2)]):
        e = _analyze(tmp_path, drive(point, seed=k, **kw), f"bag{k}").estimate
        assert e.envelope in (EXPECTED[point], "undecided", "too_few_cycles"), (kw, e.envelope, e.q_ci)


def test_intervals_cover_the_true_values(tmp_path):
    """95 % intervals of r and fC cover the exact run's in >= 90 % of noisy cases (A, C, D, E; 10 seeds each)."""
    hits = total = 0
    for point in ("A", "C", "D", "E"):
        truth, _, _ = _truth(point)
        for seed in range(10):
            d = drive(point, sigma=1e-4, seed=100 + seed)
            e = analyze_bag(write_bag(tmp_path / f"{point}{seed}", d, parameters=loop_parameters(point))).estimate
            fc_ci = e.friction_ci(d.kp)
            hits += (e.r_ci[0] <= truth.r <= e.r_ci[1]) + (fc_ci[0] <= FC <= fc_ci[1])
            total += 2
    assert hits >= 0.9 * total, (hits, total)


def test_t_rest_is_the_exact_stop_in_every_noise_draw():
    """20 draws of sigma = 1e-6 at A, C, D, E: t_rest within 5 ms of the exact stop in each (a lone noise sample
    beyond the rest band once ended the walk back to the stop early: 14-46 ms late in 4 of 80)."""
    for point in ("A", "C", "D", "E"):
        stop = drive(point).run.t_rest
        for seed in range(20):
            d = drive(point, sigma=1e-6, seed=1000 * seed + 7)
            e = estimate_envelope(d.t, d.x)
            assert e.t_rest == pytest.approx(stop, abs=5e-3), (point, seed)


def test_t_rest_is_the_exact_stop_after_a_slow_approach():
    """A disk that creeps to its stop (deceleration 0.017 rad/s^2: the last 3 urad take 19 ms) enters the rest
    band long before it stops; the stop is where the fitted approach ends (the band's entry was 9-24 ms early
    in each of these 18 draws)."""
    disk, control = DiskParameters(2.14e-4, 6.21e-4, 2.1e-3, 2.1e-3), ControlParameters(8e-4, 0.104)
    run = simulate(disk, control, InitialState(-0.68, 0.0), 4.0)
    t = np.arange(0.0, 4.0, 1e-3)
    x, _ = run.dense(t)
    for seed in range(6):
        rng = np.random.default_rng(seed)
        zero = rng.uniform(0.0, 1.0)
        for sensor in ("noise", 2**20, 2**22):
            if sensor == "noise":
                y = x + 1e-6 * rng.standard_normal(t.size)
            else:
                q = 2 * np.pi / sensor
                y = q * np.round(x / q + zero) - zero * q
            e = estimate_envelope(t, y)
            assert e.t_rest == pytest.approx(run.t_rest, abs=5e-3), (seed, sensor)


@pytest.mark.parametrize("point", ("A", "C", "D", "E"))
def test_t_rest_is_the_exact_stop(tmp_path, point):
    run = drive(point).run
    for k, kw in enumerate([dict(sigma=1e-6), dict(counts=2**20), dict(counts=2**22)]):
        a = _analyze(tmp_path, drive(point, seed=k, **kw), f"bag{k}")
        assert a.estimate.t_rest == pytest.approx(run.t_rest, abs=5e-3), kw
        d = a.as_dict()
        assert d["t_rest"] == a.estimate.t_rest < 10.0  # relative to the run's start, not an epoch
        assert d["t_rest_stamp"] == pytest.approx(1_700_000_000 * 10**9 + run.t_rest * 1e9, abs=5e6)


def test_a_long_noisy_rest_tail_changes_nothing(tmp_path):
    short = _analyze(tmp_path, drive("A", sigma=1e-4, duration=3.0, seed=3), "short").estimate
    long = _analyze(tmp_path, drive("A", sigma=1e-4, duration=13.0, seed=3), "long").estimate
    assert len(long.amplitudes) == len(short.amplitudes)
    assert abs(long.friction(0.5) / short.friction(0.5) - 1) < 0.005
    assert long.envelope == short.envelope == "concave"


def test_two_runs_give_two_verdicts(tmp_path):
    first, second = drive("A", sigma=1e-5, seed=1), drive("D", sigma=1e-5, seed=2)
    join = drive("A", sigma=1e-5, seed=1)
    join.t = np.concatenate([first.t, first.t[-1] + 1e-3 + second.t])
    join.x = np.concatenate([first.x, second.x])  # a reset mid-bag: the disk jumps back to x0
    join.v = np.concatenate([first.v, second.v])
    join.u = np.concatenate([first.u, second.u])
    a = _analyze(tmp_path, join, "two")
    assert [str(r.envelope) for r in a.runs] == ["concave", "linear"]
    d = a.as_dict()
    assert len(d["runs"]) == 2 and d["envelope"] == "concave"  # the top level is the first run
    assert d["runs"][1]["t_start"] == pytest.approx(3.001, abs=2e-3)
    assert d["runs"][1]["t_rest"] == pytest.approx(second.run.t_rest, abs=5e-3)


def test_a_setpoint_outside_a_short_motion_is_a_warning_and_no_class():
    """Two reversals and a stick about -1.49 rad, analysed about 0: too few reversals give the data's centre,
    but the 'amplitudes' about 0 alternate in sign -- no class, and a warning naming the setpoint and the
    motion (this was a confident 'convex' with no warning: the class about the true setpoint is concave)."""
    disk, setpoint = DiskParameters(2.943e-4, 3.6e-5, 2.402e-2, 2.402e-2), -1.4948
    run = simulate(disk, ControlParameters(5.561e-4, 0.9438, setpoint), InitialState(setpoint + 0.1706, 0.0), 4.0)
    t = np.arange(0.0, 4.0, 1e-3)
    x, _ = run.dense(t)
    for seed in range(4):
        y = x + 1e-5 * np.random.default_rng(seed).standard_normal(t.size)
        off, right = estimate_envelope(t, y), estimate_envelope(t, y, setpoint=setpoint)
        assert off.envelope == "undecided" and off.setpoint_estimated is None
        assert "setpoint 0 rad is not the centre of the motion (-1.6" in off.warnings[0]
        assert right.envelope == "concave" and not right.warnings


def test_a_wrong_setpoint_is_a_warning_naming_both(tmp_path):
    a = _analyze(tmp_path, drive("A", sigma=1e-5), "bag", parameters=loop_parameters("A", setpoint=1.0))
    (warning,) = a.estimate.warnings
    assert "setpoint 1 rad" in warning and "centre" in warning
    assert a.estimate.envelope == "concave"  # measured about the data's centre, and said so


@pytest.mark.parametrize("point", POINTS)
def test_identification_with_torque_and_velocity(tmp_path, point):
    hits = total = 0
    truth = {"inertia": PAPER.disk.inertia, "viscous_damping": PAPER.disk.viscous_damping,
             "coulomb_friction": FC}
    for seed in range(4):
        d = drive(point, sigma=1e-5, v_noise=1e-2, seed=seed)
        ident = _analyze(tmp_path, d, f"bag{seed}", identify=True).identification
        for name, value in truth.items():
            got, ci = getattr(ident, name), getattr(ident, name + "_ci")
            assert abs(got / value - 1) <= 0.01, (name, got, ident.notes)
            hits += ci[0] <= value <= ci[1]
            total += 1
    assert hits >= 0.9 * total


def test_a_position_only_bag_never_claims_m_and_b(tmp_path):
    a = _analyze(tmp_path, drive("A", sigma=1e-5), "bag", velocity=False, effort=False, identify=True)
    ident = a.as_dict()["identified"]
    assert ident["inertia"] is None and ident["viscous_damping"] is None
    assert "torque" in " ".join(ident["notes"])
    assert a.as_dict()["fc_identified"] == pytest.approx(FC, rel=0.01)  # fC from the envelope (kp known)


def _faulty(d, kind, rng):
    """Stamps and write order of ``d`` with one timing fault."""
    ns = np.round(d.t * 1e9).astype(np.int64)
    order = np.arange(ns.size)
    if kind == "jitter":
        ns = ns + rng.integers(-200_000, 200_000, ns.size)
        ns = np.maximum.accumulate(ns)
    elif kind == "drops":
        keep = rng.random(ns.size) > 0.08
        keep[0] = True
        order = order[keep]
    elif kind == "duplicates":
        order = np.sort(np.concatenate([order, rng.choice(order, ns.size // 20)]))
    elif kind == "out_of_order":
        order = order.copy()
        swaps = rng.choice(ns.size - 1, ns.size // 50, replace=False)
        order[swaps], order[swaps + 1] = order[swaps + 1], order[swaps].copy()
    return ns, order


@pytest.mark.parametrize("kind", ["jitter", "drops", "duplicates", "out_of_order", "rate", "no_velocity",
                                  "extra_joints"])
@pytest.mark.parametrize("point", ("A", "D"))
def test_timing_faults_keep_the_clean_verdict(tmp_path, point, kind):
    rng = np.random.default_rng(9)
    clean = _analyze(tmp_path, drive(point, sigma=1e-5, seed=4), "clean").estimate
    kw: dict = {}
    d = drive(point, sigma=1e-5, seed=4, rate=700.0 if kind == "rate" else 1000.0)
    if kind in ("jitter", "drops", "duplicates", "out_of_order"):
        kw["stamps_ns"], kw["order"] = _faulty(d, kind, rng)
    elif kind == "no_velocity":
        kw["velocity"] = False
    elif kind == "extra_joints":
        kw["joints"] = ("wheel_left", "disk_joint", "wheel_right")
    e = _analyze(tmp_path, d, "faulty", **kw).estimate
    assert e.envelope == clean.envelope == EXPECTED[point]
    assert abs(e.friction(PAPER.point(point).kp) / clean.friction(PAPER.point(point).kp) - 1) <= 0.02


def test_monitor_and_analyze_of_one_bag_agree_exactly(tmp_path):
    for point, kw in (("A", dict(sigma=1e-4)), ("D", dict(counts=2**14, flicker=0.3)), ("E", dict(sigma=1e-6))):
        d = drive(point, seed=8, **kw)
        bag = write_bag(tmp_path / point, d, parameters=loop_parameters(point))
        a = analyze_bag(bag)
        p = PAPER.point(point)
        mon = MonitorLogic(PAPER.disk, PAPER.control(p), 0.4, 32.4593)
        s = joint_series(read_bag(bag).messages["/joint_states"], "disk_joint")
        for k in range(s.t.size):
            mon.update(int(s.stamps[k]), float(s.x[k]), float(s.v[k]), float(s.effort[k]))
        report, _ = mon.report()
        e = a.estimate
        assert report["envelope"] == e.envelope and report["n_amplitudes"] == len(e.amplitudes)
        assert report["r"] == pytest.approx(e.r, rel=1e-9) and report["c"] == pytest.approx(e.c, rel=1e-9)
        assert report["noise_std"] == e.noise_std and report["hysteresis"] == e.hysteresis


def test_analyze_json_has_every_key(tmp_path, capsys):
    from sdfric_ros.cli.main import main
    bag = write_bag(tmp_path / "bag", drive("A", sigma=1e-5, v_noise=1e-2), parameters=loop_parameters("A"))
    assert main(["analyze", str(bag), "--json", "--identify"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("noise_std", "quantum", "hysteresis", "setpoint_estimated", "warnings", "runs", "r_ci", "c_ci", "q",
                "q_ci", "fc_identified", "fc_ci", "t_rest", "t_rest_stamp", "identified", "margins"):
        assert key in d, key
    for key in ("inertia", "viscous_damping", "coulomb_friction", "inertia_ci", "viscous_damping_ci",
                "coulomb_friction_ci", "n_intervals"):
        assert key in d["identified"], key
    for key in ("kp_over_kp_max", "kp_over_kp_cr", "kp_safe", "tau_safe", "df_stable"):
        assert key in d["margins"], key
    assert d["margins"]["disk"] == "identified"
    assert d["margins"]["kp_over_kp_cr"] == pytest.approx(0.5 / 0.5098, rel=0.01)
    th = predicted_envelope(PAPER.disk, PAPER.control(PAPER.point("A")), 0.4)
    assert d["runs"][0]["theory_envelope"] == th.envelope == d["envelope"]


def test_analyze_chart_draws_the_identified_disk(tmp_path, capsys):
    from sdfric_ros.cli.main import main
    bag = write_bag(tmp_path / "bag", drive("C", sigma=1e-5, v_noise=1e-2), parameters=loop_parameters("C"))
    png = tmp_path / "c.png"
    assert main(["analyze", str(bag), "--identify", "--chart", str(png)]) == 0
    out = capsys.readouterr().out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "identified disk" in out and "margins" in out


def _errors_and_cover(point, sigma, seeds):
    """r errors against the exact run's, and how often the 95 % intervals of r and fC held the true values."""
    truth, _, _ = _truth(point)
    errors, hits = [], 0
    for seed in seeds:
        d = drive(point, sigma=sigma, seed=seed)
        e = estimate_envelope(d.t, d.x)
        errors.append(e.r - truth.r)
        fc_ci = e.friction_ci(d.kp)
        hits += (e.r_ci[0] <= truth.r <= e.r_ci[1]) + (fc_ci[0] <= FC <= fc_ci[1])
    return np.asarray(errors), hits / (2 * len(seeds))


def test_under_heavy_noise_the_reversals_refitted_from_the_whole_run_give_r_and_its_interval():
    """sigma = 1e-3 rad: each reversal's own parabola (a vertex from ~10 noisy samples) left r off by 6e-4 rms at
    A and 2.7e-3 at E, its intervals covering in 80 % of 20 seeds; refitted from the whole run
    (core/oscillation_fit.py), 1.6e-4 and 1.3e-3, covering in 93-100 % of 60."""
    cover = []
    for point, rms_r in (("A", 3e-4), ("E", 1.8e-3)):
        errors, hits = _errors_and_cover(point, 1e-3, range(300, 324))
        assert math.sqrt(float(np.mean(errors ** 2))) <= rms_r, (point, errors)
        cover.append(hits)
    assert np.mean(cover) >= 0.88, cover


def test_the_whole_run_refit_is_refused_where_the_continuous_model_misses_the_sampled_loop(monkeypatch):
    """B at sigma = 1e-5 rad: the continuous model departs from the sampled loop by more than the noise (residuals
    ~2 sigma-hat); used anyway, its amplitudes are precise and wrong -- the fC interval then misses the true fC
    (it did in 27 of 40 seeds) -- so NOISE_MISFIT refuses it and the parabolas' amplitudes stand."""
    from sdfric_ros.core import oscillation_fit
    _, kept = _errors_and_cover("B", 1e-5, range(400, 410))
    monkeypatch.setattr(oscillation_fit, "NOISE_MISFIT", math.inf)
    _, forced = _errors_and_cover("B", 1e-5, range(400, 410))
    assert kept >= 0.85 > forced, (kept, forced)
