"""The interval solution (one ZOH interval) against its closed form and against the ODE."""

from __future__ import annotations

import math

import mpmath
import pytest
from scipy.integrate import solve_ivp

from sdfric_ros.core.parameters import DiskParameters
from sdfric_ros.core.reference import ode_interval
from sdfric_ros.core.simulator import REVERSAL, SLIP, STICK, propagate

M, B, FC = 7.58e-5, 1e-4, 1.05e-2


def closed_form(x0, v0, force, t, m, b):
    """v(t) = w + (v0 - w) e^{-beta t}, x(t) = x0 + w t + (v0 - w)(1 - e^{-beta t})/beta in 50-digit arithmetic."""
    with mpmath.workdps(50):
        beta = mpmath.mpf(b) / m
        w = mpmath.mpf(force) / b
        e = mpmath.exp(-beta * t)
        return float(x0 + w * t + (v0 - w) * (1 - e) / beta), float(w + (v0 - w) * e)


@pytest.mark.parametrize("v0,u", [(5.0, -0.2), (-3.0, 0.3), (10.0, 0.5), (-0.5, -0.05)])
def test_slip_phase_matches_closed_form_and_ode(v0, u):
    dt = 1e-3
    x, v, start, offset, kind, _ = propagate(0.1, v0, u, dt, M, B, FC)
    if kind is None:  # no reversal inside: a single slip phase in direction sgn(v0)
        s = math.copysign(1.0, v0)
        xc, vc = closed_form(0.1, v0, u - FC * s, dt, M, B)
        assert x == pytest.approx(xc, rel=1e-15, abs=1e-16) and v == pytest.approx(vc, rel=1e-14, abs=1e-14)
    xo, vo = ode_interval(0.1, v0, u, dt, DiskParameters(M, B, FC))
    assert abs(x - xo) <= 1e-13 and abs(v - vo) <= 1e-9


def test_reversal_time_is_closed_form_and_matches_ode_event():
    v0, u = 2.0, -0.3  # net force -0.3105 opposes the motion
    x, v, start, offset, kind, x_zero = propagate(0.0, v0, u, 0.05, M, B, FC)
    assert kind == REVERSAL and start is None
    beta, w = B / M, (u - FC) / B
    assert offset == pytest.approx(math.log((v0 - w) / (-w)) / beta, rel=1e-13)
    sol = solve_ivp(lambda t, y: (y[1], (u - FC - B * y[1]) / M), (0, 0.05), (0.0, v0), rtol=1e-13,
                    atol=1e-15, method="DOP853", events=lambda t, y: y[1])
    assert sol.t_events[0][0] == pytest.approx(offset, rel=1e-10)
    assert sol.y_events[0][0][0] == pytest.approx(x_zero, abs=1e-14)


def test_restart_direction_after_reversal_is_sign_of_u():
    x, v, *_ = propagate(0.0, 2.0, -0.3, 0.05, M, B, FC)
    assert v < 0.0


def test_stick_when_command_inside_friction_band():
    x, v, start, offset, kind, x_zero = propagate(0.2, 1.0, 0.005, 0.05, M, B, FC)
    assert kind == STICK and v == 0.0 and x == x_zero
    # at rest with |u| <= fC nothing moves; with |u| > fC it slips in sgn(u)
    assert propagate(0.2, 0.0, 0.0105, 0.01, M, B, FC)[:2] == (0.2, 0.0)
    x, v, start, *_ = propagate(0.2, 0.0, -0.02, 0.01, M, B, FC)
    assert start == SLIP and v < 0 and x < 0.2


def test_undamped_disk_is_exact_parabola():
    # b = 0: x = x0 + v0 t + a t^2/2 with a = (u - fC s)/m
    u, v0, dt = 0.5, 1.0, 2e-3
    x, v, *_ = propagate(0.0, v0, u, dt, M, 0.0, FC)
    a = (u - FC) / M
    assert x == pytest.approx(v0 * dt + 0.5 * a * dt * dt, rel=1e-15)
    assert v == pytest.approx(v0 + a * dt, rel=1e-15)
    x, v, start, offset, kind, x_zero = propagate(0.0, v0, -0.5, dt, M, 0.0, FC)
    a = (-0.5 - FC) / M
    assert kind == REVERSAL and offset == pytest.approx(-v0 / a, rel=1e-15)
    assert x_zero == pytest.approx(-v0 * v0 / (2 * a), rel=1e-14)
    xo, vo = ode_interval(0.0, v0, -0.5, dt, DiskParameters(M, 0.0, FC))
    assert abs(x - xo) < 1e-14 and abs(v - vo) < 1e-10


def test_small_beta_dt_loses_no_precision():
    # expm1 keeps 1 - e^{-beta dt} exact where beta dt ~ 1e-12
    b = 1e-16
    x, v, *_ = propagate(0.0, 1.0, 0.0, 1e-3, M, b, 0.0)
    assert x == pytest.approx(1e-3, rel=1e-12) and v == pytest.approx(1.0, rel=1e-12)
