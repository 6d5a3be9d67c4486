"""Identification (core/identification) on disks no benchmark row names: random disks and loops, the torque
read at 1 kHz from a controller at another period, or at the loop's own period in either effort convention."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sdfric_ros.bench.estimator import loop_samples, random_loop
from sdfric_ros.core.envelope import estimate_envelope
from sdfric_ros.core.identification import consistent_readings, identify, with_envelope
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.simulator import simulate


def _random_disks(seed: int, n: int) -> list[tuple]:
    """(m, b, fC, kp, tau, run) of ``n`` random loops (``sdfric bench estimator``'s random disks)."""
    rng = np.random.default_rng(seed)
    disks = []
    while len(disks) < n:
        drawn = random_loop(rng)
        if drawn is not None:
            disk, control, _, run = drawn
            disks.append((disk.inertia, disk.viscous_damping, disk.coulomb_friction, control.kp,
                          control.sample_period, run))
    return disks


def _samples(disk: tuple, convention: str) -> tuple[np.ndarray, ...]:
    """t, x, v, effort (:func:`loop_samples`: '1kHz', 'interval' or 'held')."""
    m, b, fc, kp, tau, run = disk
    return loop_samples(ControlParameters(tau, kp), run, convention)


def _identified(disk: tuple, convention: str, rng: np.random.Generator, sigma: float = 1e-5, v_noise: float = 1e-2):
    m, b, fc, kp, tau, _ = disk
    t, x, v, u = _samples(disk, convention)
    xs, vs = x + sigma * rng.standard_normal(x.size), v + v_noise * rng.standard_normal(v.size)
    e = estimate_envelope(t, xs)
    return with_envelope(identify(t, xs, vs, u), e.r, e.r_ci, e.delta, e.delta_ci, kp, tau)


@pytest.mark.parametrize("convention", ["1kHz", "interval", "held"])
def test_random_disks_are_identified_within_their_intervals(convention):
    """m, b, fC within 1 % and inside their 95 % intervals on >= 90 % of random disks (before: m's interval held
    the truth for 77 % at 1 kHz and 66 % with the interval convention -- the reading of the torque with the smallest
    scatter was picked even where the data could not tell the readings apart, and short chunks lost m to the
    velocity noise)."""
    rng = np.random.default_rng(3)
    claimed, within, covered = 0, np.zeros(3), np.zeros(3)
    for disk in _random_disks(17, 40):
        ident = _identified(disk, convention, rng)
        values = (ident.inertia, ident.viscous_damping, ident.coulomb_friction)
        if None in values:
            continue
        claimed += 1
        truth = disk[:3]
        cis = (ident.inertia_ci, ident.viscous_damping_ci, ident.coulomb_friction_ci)
        within += [abs(value / true - 1) <= 0.01 for value, true in zip(values, truth)]
        covered += [ci is not None and ci[0] <= true <= ci[1] for ci, true in zip(cis, truth)]
    assert claimed >= 25
    assert np.all(within >= 0.9 * claimed), (within, claimed)
    assert np.all(covered >= 0.9 * claimed), (covered, claimed)


@pytest.mark.parametrize("convention", ["1kHz", "interval"])
def test_a_disk_at_rest_within_a_third_of_a_second_is_identified_within_its_intervals(convention):
    """Random disks that come to rest within 0.3 s (100-300 samples, 6-19 slip chunks): identified, m, b, fC
    inside their 95 % intervals on >= 90 % and within 1 % on >= 85 % (now 20 and 19 of 20 identified; before, a
    floor of 20 chunks left 9 and 7 unidentified)."""
    short = [disk for disk in _random_disks(6, 120) if disk[5].t_rest < 0.3][:20]
    assert len(short) == 20
    rng = np.random.default_rng(1)
    claimed, within, covered = 0, np.zeros(3), np.zeros(3)
    for disk in short:
        ident = _identified(disk, convention, rng)
        values = (ident.inertia, ident.viscous_damping, ident.coulomb_friction)
        if None in values:
            continue
        claimed += 1
        cis = (ident.inertia_ci, ident.viscous_damping_ci, ident.coulomb_friction_ci)
        within += [abs(value / true - 1) <= 0.01 for value, true in zip(values, disk[:3])]
        covered += [ci is not None and ci[0] <= true <= ci[1] for ci, true in zip(cis, disk[:3])]
    assert claimed >= 17
    assert np.all(covered >= 0.9 * claimed), (covered, claimed)
    assert np.all(within >= 0.85 * claimed), (within, claimed)


@pytest.mark.parametrize("convention", ["interval", "held"])
def test_exact_data_are_identified_exactly_in_either_convention(convention):
    """Noise-free, the right reading's residuals vanish: m exact, whichever convention the effort follows."""
    identified = 0
    for disk in _random_disks(23, 6):
        ident = identify(*_samples(disk, convention))
        if ident.inertia is None:  # too few slip chunks (a disk at rest after a few swings)
            continue
        identified += 1
        assert ident.inertia == pytest.approx(disk[0], rel=1e-8), ident.notes
        low, high = ident.inertia_ci
        assert low - 1e-12 * disk[0] <= disk[0] <= high + 1e-12 * disk[0]  # an exact interval, to rounding
    assert identified >= 4


#: A disk (m, b, fC, kp, tau, x0) where 'held' fits 'interval' data about as well as 'interval' itself.
AMBIGUOUS = (9.558188566508368e-05, 1.655404767874212e-04, 1.7698474989682023e-02, 0.5455356577094395,
             1.765564360513797e-03, 0.6657512607506051)


def _ambiguous_samples() -> tuple[np.ndarray, ...]:
    """t, x, v, effort of :data:`AMBIGUOUS` at the loop's period, the effort over the interval ending at a stamp."""
    m, b, fc, kp, tau, x0 = AMBIGUOUS
    run = simulate(DiskParameters(m, b, fc, fc), ControlParameters(tau, kp), InitialState(x0, 0.0), 4.0)
    return _samples((m, b, fc, kp, tau, run), "interval")


def test_readings_the_data_cannot_tell_apart_share_one_interval():
    """The loop's own period, effort over the interval ending at the stamp, velocity noise 1e-2 rad/s: 'held'
    (one torque too late, 1.8 % off in m on this disk) fits about as well -- its error is mostly kp tau dx, taken
    up by b -- so m's interval spans both readings, and the truth with it."""
    m, kp, tau = AMBIGUOUS[0], AMBIGUOUS[3], AMBIGUOUS[4]
    t, x, v, u = _ambiguous_samples()
    rng = np.random.default_rng(0)
    covered = 0
    for _ in range(20):
        ident = identify(t, x + 1e-5 * rng.standard_normal(x.size), v + 1e-2 * rng.standard_normal(v.size), u)
        assert abs(ident.inertia / m - 1) <= 0.01, ident.notes
        covered += ident.inertia_ci[0] <= m <= ident.inertia_ci[1]
    assert covered >= 18


def test_the_envelope_tells_the_readings_apart_by_their_b():
    """The disk above: where 'held' fits the interval equations as well as 'interval' (pooled, m 0.9 % low), its b
    is off by kp tau; the envelope's b at each reading's m picks 'interval': m within 0.1 % in all 20 draws, the
    interval still the hull of every reading."""
    m, kp, tau = AMBIGUOUS[0], AMBIGUOUS[3], AMBIGUOUS[4]
    t, x, v, u = _ambiguous_samples()
    rng = np.random.default_rng(0)
    ambiguous = 0
    for _ in range(20):
        xs, vs = x + 1e-5 * rng.standard_normal(x.size), v + 1e-2 * rng.standard_normal(v.size)
        ident, e = identify(t, xs, vs, u), estimate_envelope(t, xs)
        full = with_envelope(ident, e.r, e.r_ci, e.delta, e.delta_ci, kp, tau)
        assert abs(full.inertia / m - 1) <= 1e-3, full.notes
        assert full.inertia_ci == ident.inertia_ci
        if len(ident.readings) > 1:
            ambiguous += 1
            assert abs(ident.inertia / m - 1) > 5e-3  # pooled: pulled towards 'held'
            assert any(note.startswith("m from 'interval':") for note in full.notes), full.notes
    assert ambiguous >= 5


def test_consistent_readings_keep_those_within_the_f_quantile():
    assert consistent_readings({"held": (50, 1.0e-12), "interval": (50, 1.3e-12)}) == ["held", "interval"]
    assert consistent_readings({"held": (50, 1.0e-12), "interval": (50, 3.0e-12)}) == ["held"]
    assert consistent_readings({"equal": (500, 0.0), "held": (50, 1e-30)}) == ["equal"]


def test_values_beyond_a_floats_range_are_not_identified_and_say_so():
    """An effort of 1e200 N m (a hostile or mis-scaled bag): the normal equations overflow; no numpy warning, no
    value, a note."""
    m, b, fc, kp, tau, run = _random_disks(23, 1)[0]
    t, x, v, u = _samples((m, b, fc, kp, tau, run), "held")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ident = identify(t, x, v, u * 1e200)
    assert ident.inertia is None and "overflow" in ident.notes[0]
