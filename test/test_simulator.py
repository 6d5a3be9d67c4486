"""The exact simulator against solve_ivp with events, Eq. 3, and the stick-slip rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.reference import ode_interval, simulate_ode
from sdfric_ros.core.simulator import REVERSAL, SLIP, STICK, simulate
from sdfric_ros.core.stability import transition_matrix


@pytest.mark.parametrize("name", list("ACDEF"))
def test_exact_simulator_matches_ode_with_events(paper, name):
    control = paper.control(paper.point(name))
    run = simulate(paper.disk, control, paper.initial, paper.duration)
    t, x, v = simulate_ode(paper.disk, control, paper.initial, paper.duration)
    assert np.array_equal(run.t, t)
    assert np.max(np.abs(run.x - x)) <= 1e-12
    assert np.max(np.abs(run.v - v)) <= 1e-9


def test_unstable_point_b_matches_ode_interval_by_interval(paper):
    # B grows (rho > 1 per sample): free runs diverge by the solver's own error times rho^n,
    # so compare the two methods on the same trajectory, each interval from the exact state.
    control = paper.control(paper.point("B"))
    run = simulate(paper.disk, control, paper.initial, 1.5)
    worst = 0.0
    for j in range(run.n_samples - 1):
        x1, _ = ode_interval(run.x[j], run.v[j], run.u[j], control.sample_period, paper.disk)
        worst = max(worst, abs(x1 - run.x[j + 1]) / max(1.0, abs(run.x[j + 1])))
    assert worst <= 1e-12
    assert run.outcome == "growing"


@pytest.mark.parametrize("kp,x0", [(0.5, 0.4), (0.05, 1.0)])
def test_undamped_disk_b0_matches_ode(kp, x0):
    disk = DiskParameters(7.58e-5, 0.0, 1.05e-2)
    control = ControlParameters(1e-3, kp)
    run = simulate(disk, control, InitialState(x0, 0.0), 0.5)
    _, x, v = simulate_ode(disk, control, InitialState(x0, 0.0), 0.5)
    assert np.max(np.abs(run.x - x)) <= 1e-12 * max(1.0, np.max(np.abs(x)))
    assert any(e.kind == REVERSAL for e in run.events)


def test_eq3_matches_simulator_on_reversal_free_intervals(paper):
    disk = paper.disk
    control = paper.control(paper.point("A"))
    run = simulate(disk, control, paper.initial, 0.3)
    beta = disk.beta
    theta = beta * control.sample_period
    p = disk.inertia * control.kp / disk.viscous_damping**2
    sigma = disk.inertia * disk.coulomb_friction / disk.viscous_damping**2
    matrix, vector = transition_matrix(theta, p, sigma)
    event_intervals = {int(math.floor(e.t / control.sample_period + 1e-9)) for e in run.events}
    checked = 0
    for j in range(run.n_samples - 1):
        if j in event_intervals or run.v[j] == 0.0:
            continue  # Eq. 3 holds only without a velocity reversal (and not from rest)
        state = np.array([run.x[j], run.v[j] / beta])  # dimensionless: x' = v / beta
        nxt = matrix @ state - vector * math.copysign(1.0, run.v[j])
        assert nxt[0] == pytest.approx(run.x[j + 1], abs=1e-13)
        assert nxt[1] * beta == pytest.approx(run.v[j + 1], abs=1e-10)
        checked += 1
    assert checked > 100


def test_starting_from_rest_sgn_is_sgn_u(paper):
    # From rest, Eq. 3 applies with sgn(x') = sgn(u): here u = -kp x0 < 0
    control = paper.control(paper.point("A"))
    run = simulate(paper.disk, control, paper.initial, 0.01)
    assert run.events[0].kind == SLIP and run.events[0].t == 0.0 and run.v[1] < 0


def test_stick_is_permanent_inside_band_and_breaks_outside():
    disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2)
    control = ControlParameters(1e-3, 0.5)
    inside = simulate(disk, control, InitialState(0.02, 0.0), 1.0)  # |kp x0| = 0.01 <= fC
    assert inside.outcome == "rest" and inside.t_rest == 0.0 and np.all(inside.x == 0.02)
    outside = simulate(disk, control, InitialState(0.022, 0.0), 1.0)  # 0.011 > fC: breaks away
    assert outside.events[0].kind == SLIP
    assert outside.outcome == "rest" and abs(outside.x_rest) <= disk.coulomb_friction / control.kp
    assert outside.events[-1].kind == STICK and outside.t_rest == outside.events[-1].t


def test_setpoint_and_clamp():
    disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2)
    shifted = simulate(disk, ControlParameters(2e-3, 0.5, setpoint=1.0), InitialState(1.4, 0.0), 2.0)
    base = simulate(disk, ControlParameters(2e-3, 0.5), InitialState(0.4, 0.0), 2.0)
    assert np.allclose(shifted.x - 1.0, base.x, atol=1e-12)
    clamped = simulate(disk, ControlParameters(2e-3, 0.5, max_effort=0.05), InitialState(0.4, 0.0), 0.5)
    assert np.max(np.abs(clamped.u)) == pytest.approx(0.05)


def test_dense_output_passes_through_samples_and_events(paper):
    control = paper.control(paper.point("C"))
    run = simulate(paper.disk, control, paper.initial, 1.0)
    x, v = run.dense(run.t)
    assert np.array_equal(x, run.x) and np.array_equal(v, run.v)
    for e in run.events:
        if e.kind in (REVERSAL, STICK):
            xe, ve = run.dense([e.t])
            assert xe[0] == pytest.approx(e.x, abs=1e-12) and abs(ve[0]) < 1e-9
    fine = np.linspace(0, 1.0, 4001)
    xf, vf = run.dense(fine)
    # position is the integral of velocity: the trapezoid rule errs by at most |a jump| dt^2 / 8
    # where the acceleration jumps (2 fC/m at a reversal, plus the command step at a sample)
    dt = fine[1] - fine[0]
    jump = (2 * paper.disk.coulomb_friction + np.max(np.abs(np.diff(run.u)))) / paper.disk.inertia
    assert np.max(np.abs(np.diff(xf) - 0.5 * (vf[1:] + vf[:-1]) * dt)) <= jump * dt * dt / 4


def test_effective_model_is_linear_and_matches_eigenvalue_decay(paper):
    from sdfric_ros.core.stability import characteristic_si, effective_disk
    disk = effective_disk(paper.disk, 32.4593)
    assert disk.viscous_damping == pytest.approx(1e-4 + 4.1187e-4, rel=1e-4) and disk.coulomb_friction == 0
    control = paper.control(paper.point("A"))
    run = simulate(disk, control, paper.initial, 5.0)
    rho = characteristic_si(disk, control).rho
    n = run.n_samples - 1
    # energy-like norm decays like rho^n
    assert rho < 1 and abs(run.x[-1]) < 0.4 * rho ** (0.5 * n)
