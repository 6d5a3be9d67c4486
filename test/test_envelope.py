"""The envelope estimator on synthetic trajectories of each class, with noise and uneven sampling."""

from __future__ import annotations

import numpy as np
import pytest

from sdfric_ros.core.envelope import EnvelopeEstimator, classify, estimate_envelope
from sdfric_ros.core.point_analysis import predicted_envelope


def trajectory(amplitudes, half_period=0.05, samples_per_half=40, rng=None, jitter=0.0, noise=0.0,
               setpoint=0.0):
    """A piecewise cosine through the given signed half-cycle amplitudes, then standstill."""
    t_list, x_list = [], []
    sign = 1.0
    for k, a in enumerate(amplitudes[:-1]):
        b = amplitudes[k + 1]
        start, end = sign * a, -sign * b  # extremum k to extremum k+1
        n = samples_per_half
        tk = k * half_period + np.arange(n) * half_period / n
        if rng is not None and jitter:
            tk = tk + rng.uniform(-jitter, jitter, n) * half_period / n
            tk[0] = k * half_period if k == 0 else tk[0]
        phase = (tk - k * half_period) / half_period * np.pi
        mid, amp = 0.5 * (start + end), 0.5 * (start - end)
        x_list.append(mid + amp * np.cos(phase))
        t_list.append(tk)
        sign = -sign
    t_end = (len(amplitudes) - 1) * half_period
    tail_t = t_end + np.arange(0, 0.2, half_period / samples_per_half)
    t_list.append(tail_t)
    x_list.append(np.full(tail_t.size, sign * amplitudes[-1]))
    t, x = np.concatenate(t_list), np.concatenate(x_list) + setpoint
    if noise:
        x = x + rng.normal(0, noise, x.size)
    return t, x


def map_sequence(a0, r, c, n):
    out = [a0]
    for _ in range(n - 1):
        nxt = r * out[-1] - c
        if nxt <= 0:
            break
        out.append(nxt)
    return out


CASES = {  # r, c, A0: q = (1 - r) A0 / c = -0.75, 0, 0.8 * 0.4 / 0.04 = 8, -20
    "concave": (1.1, 0.04, 0.3),
    "linear": (1.0, 0.035, 0.4),
    "convex": (0.8, 0.01, 0.4),
    "growing": (1.05, 0.001, 0.4),
}


@pytest.mark.parametrize("name", CASES)
def test_each_class_noise_free(name):
    r, c, a0 = CASES[name]
    amps = map_sequence(a0, r, c, 12)
    t, x = trajectory(amps)
    est = estimate_envelope(t, x)
    assert est.envelope == name
    assert est.r == pytest.approx(r, abs=2e-3) and est.c == pytest.approx(c, abs=2e-4)
    assert np.allclose(est.amplitudes[: len(amps)], amps, atol=1e-4)


@pytest.mark.parametrize("name", CASES)
def test_each_class_with_noise_and_uneven_sampling(name):
    rng = np.random.default_rng(7)
    r, c, a0 = CASES[name]
    amps = map_sequence(a0, r, c, 12)
    sigma = 2e-4
    t, x = trajectory(amps, rng=rng, jitter=0.4, noise=sigma)
    est = estimate_envelope(t, x, hysteresis=8 * sigma)
    assert est.envelope == name
    assert est.r == pytest.approx(r, abs=0.02)


def test_setpoint_offset_and_limit_cycle_and_delta():
    r, c = 1.1, 0.04
    amps = map_sequence(0.35, r, c, 10)
    t, x = trajectory(amps, setpoint=2.0)
    est = estimate_envelope(t, x, setpoint=2.0)
    assert est.envelope == "concave"
    assert est.limit_cycle_amplitude == pytest.approx(c / (r - 1), rel=1e-2)
    assert est.delta == pytest.approx(c / (1 + r), rel=1e-2)
    assert est.friction(0.5) == pytest.approx(0.5 * c / (1 + r), rel=1e-2)


def test_rest_and_too_few_cycles():
    t = np.arange(0, 1, 1e-3)
    assert estimate_envelope(t, np.full(t.size, 0.01)).envelope == "rest"
    tt, x = trajectory([0.4, 0.2])
    assert estimate_envelope(tt, x).envelope == "too_few_cycles"


def test_incremental_equals_batch_and_is_readable_midway():
    rng = np.random.default_rng(3)
    amps = map_sequence(0.3, 1.1, 0.04, 12)
    t, x = trajectory(amps, rng=rng, noise=1e-4)
    est = EnvelopeEstimator()
    checkpoints = {150, 333, 401, 777, t.size - 1}
    for k, (ti, xi) in enumerate(zip(t, x)):
        est.update(float(ti), float(xi))
        if k in checkpoints:  # any time: the same as the batch form on the samples so far
            assert est.estimate() == estimate_envelope(t[:k + 1], x[:k + 1])
    final = est.estimate()
    assert len(final.amplitudes) == len(amps) and final.envelope == "concave"
    # out-of-order and NaN samples are ignored
    n = est.n
    est.update(0.0, 1.0)
    est.update(1e9, float("nan"))
    assert est.n == n and est.rejected == 2 and est.estimate() == final


def test_final_standstill_counts_as_the_last_extremum():
    amps = [0.4, 0.36, 0.32]
    t, x = trajectory(amps)
    est = estimate_envelope(t, x)
    assert est.amplitudes == pytest.approx(amps, abs=1e-4)
    assert est.t_rest == pytest.approx(0.1, abs=2e-3) and est.x_rest == pytest.approx(0.32, abs=1e-9)


def test_classify_edges():
    assert classify(1.0, 0.02 * (1.0 + 1.0), 0.4) == ("linear", 0.0)
    assert classify(1.0, -1e-9, 0.4)[0] == "growing"
    assert classify(0.9, 0.0, 0.4)[0] == "convex"
    assert classify(1.0 + 0.05 * 0.04 / 0.4 * 0.999, 0.04, 0.4)[0] == "linear"
    assert classify(1.0 + 0.05 * 0.04 / 0.4 * 1.001, 0.04, 0.4)[0] == "concave"


def test_estimator_on_exact_simulation_matches_theory(paper):
    from sdfric_ros.core.simulator import simulate
    from sdfric_ros.core.stability import characteristic_si, half_cycle_ratio
    for name in "ACDE":
        control = paper.control(paper.point(name))
        run = simulate(paper.disk, control, paper.initial, paper.duration)
        est = estimate_envelope(run.t, run.x)
        r_theory = half_cycle_ratio(characteristic_si(paper.disk, control))
        delta = paper.disk.coulomb_friction / control.kp
        assert est.r == pytest.approx(r_theory, abs=2e-3)
        assert est.delta == pytest.approx(delta, rel=1e-2)  # friction identified from the data
        th = predicted_envelope(paper.disk, control, 0.4)
        assert th.r == r_theory and th.c == pytest.approx(delta * (1.0 + r_theory), rel=1e-15)
        assert est.envelope == th.envelope


def test_a_late_smallest_step_is_checked_against_the_remembered_steps():
    """Steps of 7, 6, ... counts, then the first 1-count step: q-hat is known at once, not 50 steps later."""
    from sdfric_ros.core.noise import LATTICE_MIN_STEPS, LatticeEstimator
    q = 2 * np.pi / 2**16
    lattice = LatticeEstimator()
    x = 0.0
    for k in range(2 * LATTICE_MIN_STEPS):
        x += q * (7 + k % 5)
        lattice.update(x)
    assert lattice.quantum() == 0.0  # no step of one count yet: 7 counts is no lattice of these steps
    lattice.update(x + q)
    assert lattice.quantum() == pytest.approx(q, rel=1e-9)
    rng = np.random.default_rng(3)
    noisy = LatticeEstimator()
    for v in np.cumsum(rng.normal(0.0, 1e-4, 2000)):
        noisy.update(float(v))
    assert noisy.quantum() == 0.0  # off-lattice positions never give a q-hat


def test_refined_extrema_weigh_more_than_raw_samples_in_the_fit():
    """The first amplitude (the raw first sample) and the rest position on a lattice have one sample's error; a
    refined reversal less (its least-squares vertex): the fit weighs them by it."""
    from sdfric_ros.core.config import load_config
    from sdfric_ros.core.simulator import simulate
    paper = load_config()
    run = simulate(paper.disk, paper.control(paper.point("D")), paper.initial, 3.0)
    t = np.arange(0.0, 3.0, 1e-3)
    x, _ = run.dense(t)
    q = 2 * np.pi / 2**12
    est = EnvelopeEstimator()
    est.update_many(t, q * np.round(x / q))
    r = est._run
    assert r.errors[0] == 1.0 and r.at_rest and r.final_error == 1.0
    assert all(0.25 <= e <= 1.0 for e in r.errors), r.errors
    assert sum(e < 0.7 for e in r.errors[1:]) >= len(r.errors) // 2, r.errors  # a plateau's middle stays 1


def test_a_reversal_short_of_the_setpoint_is_the_last_amplitude():
    """A half-cycle that ends short of the setpoint sticks for good: nothing may follow its (negative) amplitude.

    At E with sigma = 3e-4 the last 1 mrad creep was sometimes confirmed as a reversal just before the rest
    was found, and the rest position was then added as one more half-cycle of the opposite sign (an
    outlier of 70 mrad against the map: undecided; seed 4007 of the estimator benchmark)."""
    from sdfric_ros.bench.estimator import _distort, _run
    *_, t, x, _, _, truth, n_exact, _ = _run("E")
    for seed in (4007, *range(20_000, 20_030)):
        e = estimate_envelope(t, _distort(x, np.random.default_rng(seed), sigma=3e-4))
        a = np.asarray(e.amplitudes)
        assert np.all(a[:-1] > 0.0), (seed, a)  # only the last may fall short of the setpoint
        assert abs(a.size - n_exact) <= 1 and e.envelope == "concave", (seed, a.size, e.q_ci)


def test_a_reversal_into_a_creep_and_a_stick_is_not_extrapolated():
    """E's last reversal (35.5 mrad) creeps 1 mrad and sticks: one side of it is no parabola, and a fit through
    both sides put its vertex 5 mrad above every sample (2 of 20 noisy runs, then weighed as precise).  A vertex
    beyond the noise and the sampling miss of the extreme sample falls back to the sample."""
    from sdfric_ros.bench.estimator import _distort, _run
    *_, t, x, _, _, truth, n_exact, _ = _run("E")
    worst = 0.0
    for seed in range(20):
        e = estimate_envelope(t, _distort(x, np.random.default_rng(1000 * seed + 7), sigma=1e-4))
        assert len(e.amplitudes) == n_exact, seed
        worst = max(worst, float(np.max(np.abs(np.asarray(e.amplitudes) - truth.amplitudes))))
        assert e.envelope == "concave", (seed, e.q_ci)
    assert worst < 1e-3, worst


def test_the_map_fit_never_ends_far_worse_than_the_true_map():
    """Gauss-Newton from the pairs' line overshot on 0.2 % of noisy sequences (r = 2.26 fitted for a true 1.09):
    a step is halved until the weighted residuals do not grow, so no fit ends far from the data."""
    from sdfric_ros.core.halfcycle_fit import fit_map, sequence
    rng = np.random.default_rng(2026)
    checked = 0
    for _ in range(1500):
        n, r, c = int(rng.integers(6, 40)), float(rng.uniform(0.85, 1.3)), float(rng.uniform(0.0, 0.05))
        exact = sequence(0.4, r, c, n)
        if not np.all(np.abs(exact) < 50.0):
            continue
        sigma = float(rng.choice([1e-4, 1e-3, 3e-3, 1e-2]))
        y = exact + rng.normal(0.0, sigma, n)
        fit = fit_map(y, amplitude_std=sigma)
        fitted = sequence(fit.first_amplitude, fit.r, fit.c, n)
        assert np.all(np.isfinite(fitted)) and np.sum((y - fitted) ** 2) <= 4.0 * np.sum((y - exact) ** 2), \
            (n, r, c, sigma, fit.r)
        checked += 1
    assert checked > 1100


def test_fit_map_refuses_fewer_than_three_amplitudes_in_the_package_error_family():
    from sdfric_ros.core.errors import InputError
    from sdfric_ros.core.halfcycle_fit import fit_map
    with pytest.raises(InputError, match="at least three amplitudes, got 2"):
        fit_map(np.array([0.4, 0.3]))


def test_the_refinements_three_column_solve_is_numpys():
    """The vertex fits solve their 3 x 3 normal equations by Cramer's rule: numpy's solution, None if singular."""
    from sdfric_ros.core.halfcycles import _least_squares3, _solve3
    rng = np.random.default_rng(11)
    for _ in range(200):
        u = np.sort(rng.uniform(-1.0, 1.0, rng.integers(3, 40)))
        X = np.column_stack([u * u, u, np.ones_like(u)])
        y = rng.normal(size=u.size)
        coef, G = _least_squares3(X, y)
        assert coef == pytest.approx(np.linalg.lstsq(X, y, rcond=None)[0], rel=1e-9, abs=1e-9)
        g = rng.normal(size=3).tolist()
        assert _solve3(G, g) == pytest.approx(np.linalg.solve(np.array(G), g), rel=1e-9, abs=1e-9)
    assert _solve3([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]], [1.0, 2.0, 3.0]) is None


@pytest.mark.parametrize("noise", [0.0, 3e-5])
def test_data_that_begin_mid_swing_start_at_the_next_reversal(paper, noise):
    """A monitor started late, a recording cut: data beginning anywhere in the transient.  Their first sample
    is no extremum unless the disk is at rest there; the first amplitude is then a true one (never where the
    data begin), and no class but the whole run's is ever named."""
    from sdfric_ros.core.simulator import simulate
    rng = np.random.default_rng(5)
    for name in "ACDE":
        run = simulate(paper.disk, paper.control(paper.point(name)), paper.initial, 3.0)
        x = run.x + (rng.normal(0.0, noise, run.x.size) if noise else 0.0)
        full = estimate_envelope(run.t, run.x, noise=0.0)
        true_amplitudes, true_times = np.abs(np.array(full.amplitudes)), np.array(full.amplitude_times)
        moving = int(np.nonzero(np.diff(run.x))[0][-1])
        for k in range(1, moving, 6):
            e = estimate_envelope(run.t[k:] - run.t[k], x[k:], noise=0.0 if noise == 0.0 else None)
            assert e.envelope in (full.envelope, "undecided", "too_few_cycles", "rest"), (name, k, e.amplitudes)
            if e.amplitudes:
                after = int(np.searchsorted(true_times, run.t[k]))  # the first reversal the data can see
                expected = true_amplitudes[max(after - 1, 0):after + 1]  # (or one just passed, within the error)
                error = float(np.min(np.abs(expected - abs(e.amplitudes[0]))))
                assert error <= 2e-3 + 6.0 * noise, (name, k, x[k], e.amplitudes[:3])


SLOW_DISKS = {  # (inertia, viscous damping, Coulomb friction, kp, tau, x0): half-cycles of 50-80 ms
    "convex": (1.51e-4, 8.35e-5, 3.03e-3, 0.354, 2.64e-4, -0.697),
    "concave": (1.12e-4, 5.46e-5, 2.58e-3, 0.347, 3.96e-4, -0.808),
    "linear": (2.91e-4, 1.46e-4, 4.11e-3, 0.433, 6.56e-4, 0.618),
    "concave, slow": (1.51e-4, 4.0e-5, 3.89e-3, 0.316, 1.28e-3, 0.446),
}


@pytest.mark.parametrize("name", SLOW_DISKS)
def test_a_slow_reversal_on_a_coarse_encoder_is_no_rest(name):
    """On a 2^10 encoder a slow disk's late reversals hold one count for tens of ms, longer than rest_time:
    taken for a rest, the next swing 'moved' the disk into a new run whose verdict was `rest` (BENCHMARKS.md,
    random disks: 8 confident wrong classes in 200 at 2^10).  A rest must outlast the run's own half-cycles:
    one run, every half-cycle counted, and no class but the exact run's."""
    from drive_bags import exact_amplitudes
    from sdfric_ros.core.halfcycle_fit import fit_map, point_class
    from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
    from sdfric_ros.core.simulator import simulate
    m, b, fc, kp, tau, x0 = SLOW_DISKS[name]
    run = simulate(DiskParameters(m, b, fc, fc), ControlParameters(tau, kp), InitialState(x0, 0.0), 4.0)
    exact = exact_amplitudes(run, x0)  # signed: a last stick short of the setpoint is a negative one
    truth = fit_map(exact)
    expected = point_class(truth.r, truth.c, truth.first_amplitude)[0]
    t = np.arange(0.0, 4.0, 1e-3)
    x = run.dense(t)[0]
    quantum = 2 * np.pi / 2**10
    rng = np.random.default_rng(7)
    for seed in range(8):
        zero = rng.uniform(0.0, quantum)  # the encoder's zero anywhere within a count
        est = EnvelopeEstimator()
        est.update_many(t.tolist(), (quantum * np.round((x + zero) / quantum) - zero).tolist())
        runs = est.runs()
        assert len(runs) == 1, (name, seed, [(str(r.envelope), len(r.amplitudes), r.end) for r in runs])
        e = runs[0]
        assert e.envelope in (expected, "undecided"), (name, seed, e.envelope, expected)
        assert abs(len(e.amplitudes) - len(exact)) <= 2, (name, seed, len(e.amplitudes), len(exact))


def test_a_fit_of_few_amplitudes_is_never_surer_than_their_known_error():
    """Four amplitudes of a 2^10 encoder (a linear envelope, q = 0.009) leave one residual, here 0.05 of the
    known error by chance: its t interval named `concave`.  Below ROBUST_MIN_PAIRS pairs the scale is at least
    the known measurement error."""
    from sdfric_ros.core.halfcycle_fit import ROBUST_MIN_PAIRS, confident_class, fit_map
    amplitude_std = 2 * np.pi / 2**10 / np.sqrt(12.0)
    measured = np.array([0.1683, 0.1197, 0.0688, 0.0157])  # exact: 0.1709, 0.1195, 0.0682, 0.0171
    fit = fit_map(measured, amplitude_std=amplitude_std, relative_std=np.array([1.0, 0.38, 0.29, 1.0]))
    assert fit.residual_std >= amplitude_std
    assert str(confident_class(fit)) == "undecided"
    rng = np.random.default_rng(3)
    for n in range(4, ROBUST_MIN_PAIRS + 1):
        y = 0.4 - 0.05 * np.arange(n) + rng.normal(0.0, 1e-6, n)
        assert fit_map(y, amplitude_std=1e-3).residual_std >= 1e-3
    y = 0.4 - 0.03 * np.arange(ROBUST_MIN_PAIRS + 2) + rng.normal(0.0, 1e-6, ROBUST_MIN_PAIRS + 2)
    assert fit_map(y, amplitude_std=1e-3).residual_std < 1e-4  # enough residuals: their own scale


def test_a_vertex_through_few_counts_carries_their_error():
    """On a lattice, a parabola through 2 or 3 distinct counts has about one quantization error, not one per
    sample: the relative errors of refined vertices whose window spans few counts must describe their errors
    (the least-squares values alone made them 1.5-1.8 times too small)."""
    from sdfric_ros.core.extrema import refine_extreme
    quantum = 2 * np.pi / 2**8
    rng = np.random.default_rng(4)
    z = []
    for _ in range(600):
        curvature, t0, zero = float(rng.uniform(5.0, 60.0)), float(rng.uniform(-5e-4, 5e-4)), float(rng.uniform())
        ts = np.arange(-150, 151) * 1e-3
        x = quantum * (np.round((0.3 - curvature * (ts - t0) ** 2) / quantum + zero) - zero)
        buf = [(float(s), float(v), k) for k, (s, v) in enumerate(zip(ts, x))]
        k = int(np.argmax(x))
        _, peak, error = refine_extreme(buf, *buf[k], kind=1, h=3 * quantum, quantum=quantum,
                                        swing=16 * quantum)  # the window: 2 counts below the vertex
        if error < 1.0:
            z.append((peak - 0.3) / (error * quantum / np.sqrt(12.0)))
    z = np.array(z)
    assert z.size > 300 and np.sqrt(np.mean(z * z)) < 1.25, (z.size, np.sqrt(np.mean(z * z)))


def test_the_stop_is_the_vertex_of_the_approach_and_needs_it_above_the_noise():
    from sdfric_ros.core.extrema import refine_stop
    t = np.arange(400) * 1e-3
    rng = np.random.default_rng(3)
    # a damped approach (deceleration falling with the speed: a cubic term), stopping at 0.2345 s
    s = np.maximum(0.2345 - t, 0.0)
    x = 0.05 + 2e-4 * s ** 2 + 1e-3 * s ** 3
    noisy = x + 1e-8 * rng.standard_normal(t.size)
    band_entry = float(t[np.argmax(np.abs(noisy - 0.05) <= 4e-8)])
    assert band_entry < 0.225  # the band is entered 10 ms before the stop
    assert refine_stop(t, noisy, band_entry, 0.05, 1e-8, 3e-5) == pytest.approx(0.2345, abs=1e-3)
    assert refine_stop(t, x, band_entry, 0.05, 0.0, 3e-5) is None  # exact data: the band's entry is the stop
    assert refine_stop(t, x + 1e-5 * rng.standard_normal(t.size), band_entry, 0.05, 1e-5, 3e-5) is None
    kinked = np.where(t < 0.2345, x, 0.05 + 3e-6 * (t - 0.2345))  # no rest after it: no parabola, no stop
    assert refine_stop(t, kinked + 1e-8 * rng.standard_normal(t.size), band_entry, 0.05, 1e-8, 3e-5) is None


def test_a_reversal_into_a_stick_keeps_its_vertex_among_its_samples():
    """Recorded from the estimator's ring (a random disk of ``bench estimator`` at sigma 1e-3 rad): the disk
    sticks at its reversal, so one side of the peak is flat; the parabola through it put the vertex at
    t = 0.020 s, 0.12 s before the stop, and the reversal then counted as a half-cycle ended before the rest
    (one amplitude too many; with the rest window widened by the noise's range, a confident wrong class).  The
    vertex must lie among the samples near the peak."""
    from pathlib import Path

    from sdfric_ros.core.extrema import refine_extreme
    ring = np.loadtxt(Path(__file__).parent / "data" / "stick_reversal.csv", delimiter=",")
    buffer = [(float(t), float(x), k) for k, (t, x) in enumerate(ring)]
    h, k = 0.004656825742166977, 138
    near = [t for t, x, _ in buffer if abs(x - buffer[k][1]) <= h]
    t_peak, x_peak, _ = refine_extreme(buffer, buffer[k][0], buffer[k][1], k, 1, h, 0.0, 0.2456734755190779)
    assert min(near) <= t_peak <= max(near), (t_peak, min(near), max(near))
    assert abs(x_peak - buffer[k][1]) <= h


def test_a_long_noisy_standstill_is_a_rest_not_noise_reversals():
    """A slow disk (half-cycles of 0.165 s) read at 5 kHz with sigma = 1e-4 rad: the standstill the rest must
    last (two half-cycles, 1650 samples) spans about 7 sigma of noise, more than the hysteresis (8 sigma-hat,
    ~6.3 sigma); noise was confirmed as reversals, which lengthened the standstill asked for, and 7-8 noise
    half-cycles were counted in 2 of 10 seeds.  The noise's own range over the window now bounds a rest."""
    from sdfric_ros.bench.estimator import exact_amplitudes
    from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
    from sdfric_ros.core.simulator import simulate
    disk = DiskParameters(2.8192e-04, 7.0725e-05, 2.4227e-03, 2.4227e-03)
    run = simulate(disk, ControlParameters(2.52e-04, 0.1019655), InitialState(-0.65645, 0.0), 4.0)
    t = np.arange(0.0, 4.0, 2e-4)
    x, _ = run.dense(t)
    n_exact = exact_amplitudes(run, -0.65645).size
    for seed in range(10):
        e = estimate_envelope(t, x + 1e-4 * np.random.default_rng(seed).standard_normal(t.size))
        assert len(e.amplitudes) == n_exact and e.t_rest is not None, (seed, len(e.amplitudes), n_exact)
        assert e.envelope == "convex", (seed, e.envelope)
