"""The joint fit of a run's reversals (core/oscillation_fit.py): against an independent ODE solution, on an
encoder lattice, at a final stop, and its refusals."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sdfric_ros.core.halfcycle_fit import fit_map
from sdfric_ros.core.oscillation_fit import fit_extrema, refine_amplitudes

# a disk under continuous P control: m x'' + b x' + kp x = -fC sgn(v), from rest at X0
M, B, KP, FC, X0 = 7.58e-5, 1e-4, 0.6, 0.0105, 0.4
DELTA = FC / KP
SIGMA = B / (2 * M)
OMEGA = math.sqrt(KP / M - SIGMA ** 2)


def _ode_run(duration: float, rate: float = 1000.0):
    """solve_ivp with events at v = 0: the samples and the reversals (t_k, x_k, kind), independent of the
    closed form the fit uses; the disk sticks where |x| <= Delta at a reversal."""
    t_all, x_all, extrema = [], [], [(0.0, X0, 1)]
    t0, state, sign = 0.0, [X0, 0.0], -1.0  # moving down first
    grid = np.arange(0.0, duration, 1.0 / rate)
    while t0 < duration:
        def rhs(_, y, s=sign):
            return [y[1], (-KP * y[0] - B * y[1] - FC * s) / M]

        def stop(_, y, s=sign):
            return y[1]
        stop.terminal, stop.direction = True, -sign
        ts = grid[(grid >= t0)]
        sol = solve_ivp(rhs, (t0, duration), state, events=stop, rtol=1e-12, atol=1e-14, dense_output=True)
        t_end = sol.t_events[0][0] if sol.t_events[0].size else duration
        inside = ts[ts < t_end]
        t_all.append(inside)
        x_all.append(sol.sol(inside)[0])
        if t_end >= duration:
            break
        x_end = float(sol.sol(t_end)[0])
        extrema.append((float(t_end), x_end, -extrema[-1][2]))
        if abs(x_end) <= DELTA:  # stuck for good
            rest = grid[grid >= t_end]
            t_all.append(rest)
            x_all.append(np.full(rest.size, x_end))
            break
        t0, state, sign = float(t_end), [x_end, 0.0], -sign
    return np.concatenate(t_all), np.concatenate(x_all), extrema


@pytest.fixture(scope="module")
def ode():
    return _ode_run(2.0)


def _perturbed(extrema, shift_t=1e-3, shift_x=5e-4):
    times = [e[0] + (shift_t if k else 0.0) for k, e in enumerate(extrema)]
    values = [e[1] + shift_x * (-1) ** k for k, e in enumerate(extrema)]
    return times, values, [e[2] for e in extrema]


def _map_of(extrema):
    a = np.array([e[2] * e[1] for e in extrema])
    return fit_map(a)


def test_exact_data_give_the_ode_reversals_and_frequency(ode):
    t, x, extrema = ode
    moving = extrema[:-1]  # the last reversal is the stop
    times, values, kinds = _perturbed(moving)
    fit = fit_extrema(t, x, times, values, kinds, centre=0.0, decay=SIGMA, offset=DELTA)
    assert fit is not None
    assert np.max(np.abs(fit.values - [e[1] for e in moving])) < 1e-9
    assert np.max(np.abs(fit.times - [e[0] for e in moving])) < 1e-8
    assert fit.frequency == pytest.approx(OMEGA, rel=1e-9)
    assert fit.residual_std < 1e-10


def test_a_final_stop_is_fitted_from_its_approach(ode):
    t, x, extrema = ode
    times, values, kinds = _perturbed(extrema)
    fit = fit_extrema(t, x, times, values, kinds, centre=0.0, decay=SIGMA, offset=DELTA, stop=extrema[-1][0] + 0.01)
    assert abs(fit.values[-1] - extrema[-1][1]) < 1e-9
    assert abs(fit.times[-1] - extrema[-1][0]) < 1e-7


@pytest.mark.parametrize("counts", [2 ** 10, 2 ** 12])
def test_on_a_lattice_the_reversals_are_found_to_a_tenth_of_a_count(ode, counts):
    """The samples' own reading error is up to half a count; the joint fit's, over 10 zero offsets: < 0.08 count
    rms between the ends (measured 0.065), < 0.2 at the start and the stop (0.11-0.16), and its standard errors
    are of that size."""
    t, x, extrema = ode
    q = 2 * math.pi / counts
    errors, stds = [], []
    for zero in np.linspace(0.0, q, 10, endpoint=False):
        y = q * np.round((x + zero) / q) - zero
        times, values, kinds = _perturbed(extrema)
        fit = fit_extrema(t, y, times, values, kinds, centre=0.0, decay=SIGMA, offset=DELTA,
                          stop=extrema[-1][0] + 0.001)
        errors.append(fit.values - [e[1] for e in extrema])
        stds.append(fit.std)
    errors = np.array(errors)
    rms = np.sqrt(np.mean(np.square(errors)))
    assert np.sqrt(np.mean(np.square(errors[:, 1:-1]))) < 0.08 * q
    assert np.all(np.sqrt(np.mean(np.square(errors[:, [0, -1]]), axis=0)) < 0.2 * q)
    assert 0.2 < np.sqrt(np.mean(np.square(stds))) / rms < 5.0


def test_refine_amplitudes_stands_back_off_a_lattice_and_where_the_model_fails(ode):
    t, x, extrema = ode
    ext = [(e[0], e[1]) for e in extrema]
    kinds = [e[2] for e in extrema]
    first = _map_of(extrema)
    q = 2 * math.pi / 2 ** 12
    y = q * np.round(x / q)
    common = dict(setpoint=0.0, stop=extrema[-1][0] + 0.01, noise=0.0, amplitude_std=q / math.sqrt(12))
    refined = refine_amplitudes(t, y, ext, kinds, first, np.ones(len(ext)), quantum=q, **common)
    assert refined is not None
    amplitudes, relative, fit = refined
    assert np.max(np.abs(amplitudes - first.amplitudes)) < 0.5 * q
    assert fit.r == pytest.approx(first.r, abs=1e-3)
    assert refine_amplitudes(t, y, ext, kinds, first, np.ones(len(ext)), quantum=0.0, **common) is None  # no lattice
    # a triangle wave through the same reversals: no damped oscillation fits it
    tri = np.interp(t, [e[0] for e in extrema], [e[1] for e in extrema])
    assert refine_amplitudes(t, q * np.round(tri / q), ext, kinds, first, np.ones(len(ext)), quantum=q,
                             **common) is None


def test_too_few_reversals_or_samples_give_none(ode):
    t, x, extrema = ode
    times, values, kinds = _perturbed(extrema)
    assert fit_extrema(t, x, times[:3], values[:3], kinds[:3], centre=0.0, decay=SIGMA, offset=DELTA) is None
    assert fit_extrema(t[::40], x[::40], times, values, kinds, centre=0.0, decay=SIGMA, offset=DELTA) is None
