"""The vectorised simulator against the scalar exact simulator (issue 5: equal to 1e-12)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdfric_ros.core.batch import GROWING, REST, UNDECIDED, propagate_batch, simulate_batch
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.simulator import REVERSAL, STICK, classify_outcome, propagate, simulate

M, B, FC = 7.58e-5, 1e-4, 1.05e-2


def _random_cells(rng: np.random.Generator, n: int, *, b_zero_fraction: float = 0.25) -> dict:
    tau = rng.uniform(0.2e-3, 5e-3, n)
    kp = rng.uniform(0.01, 1.2, n)
    b = np.where(rng.random(n) < b_zero_fraction, 0.0, B * rng.uniform(0.5, 2.0, n))
    fc = FC * rng.uniform(0.0, 2.0, n)
    fc[:3] = 0.0  # frictionless cells too
    x0 = rng.uniform(-0.6, 0.6, n)
    v0 = np.where(rng.random(n) < 0.3, rng.uniform(-30, 30, n), 0.0)
    setpoint = np.where(rng.random(n) < 0.3, rng.uniform(-0.2, 0.2, n), 0.0)
    max_effort = np.where(rng.random(n) < 0.3, rng.uniform(0.02, 0.3, n), np.inf)  # torque clamp on some
    return dict(inertia=M * rng.uniform(0.5, 2.0, n), viscous_damping=b, coulomb_friction=fc,
                sample_period=tau, kp=kp, x0=x0, v0=v0, setpoint=setpoint, max_effort=max_effort)


def test_propagate_batch_equals_scalar_on_random_intervals() -> None:
    rng = np.random.default_rng(1)
    n = 4000
    x = rng.uniform(-0.5, 0.5, n)
    v = np.where(rng.random(n) < 0.3, 0.0, rng.uniform(-40, 40, n))
    u = rng.uniform(-0.05, 0.05, n)
    dt = rng.uniform(1e-4, 5e-3, n)
    m = M * rng.uniform(0.5, 2, n)
    b = np.where(rng.random(n) < 0.3, 0.0, B * rng.uniform(0.1, 10, n))
    fc = FC * rng.uniform(0, 2, n)
    xb, vb, ev, tev, xev = propagate_batch(x, v, u, dt, m, b, fc)
    kinds = {None: 0, REVERSAL: 1, STICK: 2}
    seen = set()
    for i in range(n):
        xs, vs, _start, off, kind, x_event = propagate(*(float(a[i]) for a in (x, v, u, dt, m, b, fc)))
        assert xb[i] == pytest.approx(xs, abs=1e-12, rel=1e-12)
        assert vb[i] == pytest.approx(vs, abs=1e-12, rel=1e-12)
        assert ev[i] == kinds[kind]
        seen.add(kind)
        if kind is not None:
            assert tev[i] == pytest.approx(off, rel=1e-12, abs=1e-15)
            assert xev[i] == pytest.approx(x_event, abs=1e-12)
    assert seen == {None, REVERSAL, STICK}  # every branch exercised


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batch_trajectories_equal_scalar_simulator_to_1e12(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cells = _random_cells(rng, 60)
    res = simulate_batch(**cells, duration=0.6, record=True, stop_growing=False)
    outcomes = set()
    for i in range(60):
        disk = DiskParameters(cells["inertia"][i], cells["viscous_damping"][i], cells["coulomb_friction"][i])
        control = ControlParameters(cells["sample_period"][i], cells["kp"][i], cells["setpoint"][i],
                                    cells["max_effort"][i])
        run = simulate(disk, control, InitialState(cells["x0"][i], cells["v0"][i]), 0.6)
        n = run.n_samples
        assert np.all(np.isnan(res.x[i, n:]))
        np.testing.assert_allclose(res.x[i, :n], run.x, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(run.x))))
        np.testing.assert_allclose(res.v[i, :n], run.v, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(run.v))))
        assert (res.outcome[i] == REST) == run.at_rest
        assert res.n_reversals[i] == run.n_reversals
        if run.at_rest:
            assert res.t_rest[i] == pytest.approx(run.t_rest, abs=1e-12)
        outcomes.add(int(res.outcome[i]))
        if res.outcome[i] == GROWING:
            assert classify_outcome(run) == "growing"
    assert REST in outcomes and GROWING in outcomes


def test_stop_growing_keeps_the_verdicts_and_the_table_points() -> None:
    # the paper's Table 2 points: B grows, all the others come to rest (docs/design.md, sdfric points)
    tau = np.array([2e-3, 1.25e-3, 4e-3, 0.33e-3, 1.5e-3, 0.5e-3])
    kp = np.array([0.5, 0.75, 0.285, 0.6, 0.3, 0.1])
    fast = simulate_batch(M, B, FC, tau, kp, 0.4, duration=5.0)
    full = simulate_batch(M, B, FC, tau, kp, 0.4, duration=5.0, stop_growing=False)
    assert fast.outcome.tolist() == [REST, GROWING, REST, REST, REST, REST]
    assert full.outcome.tolist() == fast.outcome.tolist()
    assert fast.n_samples[1] < full.n_samples[1] == 4001
    for i in (0, 2, 3, 4, 5):
        run = simulate(DiskParameters(M, B, FC), ControlParameters(tau[i], kp[i]), InitialState(0.4), 5.0)
        assert fast.t_rest[i] == pytest.approx(run.t_rest, abs=1e-12)


def test_broadcasting_shape_and_undecided() -> None:
    taus, kps = np.meshgrid(np.linspace(1e-3, 3e-3, 4), np.linspace(0.1, 0.6, 3))
    res = simulate_batch(M, B, FC, taus, kps, 0.4, duration=0.01)
    assert res.outcome.shape == (3, 4)
    assert np.all(res.outcome == UNDECIDED)  # 10 ms is too short to decide anything
    assert np.all(np.isnan(res.t_rest))


def test_bad_parameters_raise_naming_them() -> None:
    with pytest.raises(ValueError, match="sample_period"):
        simulate_batch(M, B, FC, [1e-3, 0.0], 0.5, 0.4, duration=1.0)
    with pytest.raises(ValueError, match="duration"):
        simulate_batch(M, B, FC, 1e-3, 0.5, 0.4, duration=-1.0)


def test_undamped_disk_b_zero_matches_scalar() -> None:
    res = simulate_batch(M, 0.0, FC, [1e-3, 2e-3], [0.2, 0.4], 0.3, duration=1.0, record=True,
                         stop_growing=False)
    for i, (tau, kp) in enumerate([(1e-3, 0.2), (2e-3, 0.4)]):
        run = simulate(DiskParameters(M, 0.0, FC), ControlParameters(tau, kp), InitialState(0.3), 1.0)
        np.testing.assert_allclose(res.x[i, :run.n_samples], run.x, rtol=0, atol=1e-12)
    assert math.isfinite(float(res.x_final[0]))
