"""The delayed PD loop's one-step map (core/loop_stability.py) against independent routes.

Routes: the paper's Eq. 14-17 (core/stability.py) at d = kd = 0; the characteristic polynomial of the pulse
transfer function (modified z-transform of the ZOH plant, fractional and integer delay, PD law); direct
time stepping of the exact frictionless loop with scipy's matrix exponential; the small-theta asymptotes.
"""

from __future__ import annotations

import doctest
import math
import time

import numpy as np
import pytest
from scipy.linalg import expm

from sdfric_ros.core import loop_stability as ls
from sdfric_ros.core import stability as st
from sdfric_ros.core.errors import ParameterError
from sdfric_ros.core.parameters import ControlParameters, DiskParameters

TABLE1 = DiskParameters(inertia=7.58e-5, viscous_damping=1e-4, coulomb_friction=0.0)
UNIT = DiskParameters(inertia=1.0, viscous_damping=1.0, coulomb_friction=0.0)


def test_docstring_examples():
    result = doctest.testmod(ls, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0, result


# --- 1. d = kd = 0: the paper's map -----------------------------------------------------------

def test_radius_is_eq14_multipliers_over_all_regions():
    rng = np.random.default_rng(20240611)
    seen = set()
    for _ in range(300):
        theta = 10 ** rng.uniform(-4, 1)
        p = st.p_max(theta)[0] * 10 ** rng.uniform(-5, math.log10(3.0))
        tau = theta / TABLE1.beta
        kp = p * TABLE1.viscous_damping**2 / TABLE1.inertia
        ch = st.characteristic_si(TABLE1, ControlParameters(tau, kp))
        seen.add(ch.region)
        assert ls.loop_spectral_radius(TABLE1, tau, kp) == pytest.approx(ch.rho, rel=1e-10)
    assert seen == {"complex", "real_positive", "real_negative"}


@pytest.mark.parametrize("theta", [1e-4, 1e-3, 1e-2, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0])
def test_kp_max_is_the_papers_limit(theta):
    tau = theta / TABLE1.beta
    assert ls.loop_kp_max(TABLE1, tau) == pytest.approx(st.kp_max(TABLE1, tau)[0], rel=1e-9)
    assert ls.loop_p_max(theta) == pytest.approx(st.p_max(theta)[0], rel=1e-9)


def test_matrix_reduces_to_eq3_at_zero_delay_and_kd():
    theta, p = 0.3, 4.0
    matrix = ls.loop_matrix(UNIT, theta, p)
    assert matrix.shape == (4, 4)
    a, _ = st.transition_matrix(theta, p)
    # beta = 1: the paper's scaled velocity x' = v / beta is v, so the [x, v] block is Eq. 3's A
    assert np.allclose(matrix[:2, :2], a, rtol=1e-14, atol=1e-15)
    assert not matrix[:, 2].any() and not matrix[:, 3].any()  # x_{j-1} and c_{j-1} unused: zero eigenvalues
    eig = np.linalg.eigvals(matrix)
    assert np.sort(np.abs(eig))[-2:] == pytest.approx(np.sort(np.abs(np.linalg.eigvals(a))), rel=1e-12)


# --- 2. the pulse transfer function ------------------------------------------------------------

def pulse_characteristic_roots(disk: DiskParameters, tau: float, kp: float, kd: float, d: float) -> np.ndarray:
    """Roots of 1 + G(z) C(z) = 0 with G the modified z-transform of the delayed ZOH plant 1/(s (m s + b)).

    The pulse response of one command (acting over [d, d + tau)) at t = k tau is y(t - d) - y(t - d - tau),
    y(t) = (t - (1 - e^{-beta t}) / beta) / b the step response; for k tau >= d + tau it is
    (tau - A r^k) / b with r = e^{-b tau / m}, A = e^{beta d} (e^{beta tau} - 1) / beta, so
    G = sum_k g_k z^-k = Num(z) / (z^{K-1} (z - 1) (z - r)) with K the first such k.  The PD law is
    C(z) = -((kp + kd / tau) z - kd / tau) / z.
    """
    m, b = disk.inertia, disk.viscous_damping
    beta, r = b / m, math.exp(-b * tau / m)
    ratio = d / tau
    n = int(math.floor(ratio + 1e-12))
    frac = ratio - n
    frac = 0.0 if abs(frac) < 1e-12 else frac

    def step(t):
        return (t - (1.0 - math.exp(-beta * t)) / beta) / b

    big_k = n + 2 if frac > 0.0 else n + 1
    amp = math.exp(-beta * (big_k * tau - d)) * math.expm1(beta * tau) / beta  # A r^K
    poly = np.polynomial.Polynomial
    z = poly([0.0, 1.0])
    num = (tau / b) * (z - r) - (amp / b) * (z - 1.0)
    if frac > 0.0:
        num = num + step((n + 1) * tau - d) * (z - 1.0) * (z - r)
    law = (kp + kd / tau) * z - kd / tau
    char = z**big_k * (z - 1.0) * (z - r) + num * law
    return char.roots()


CASES = [  # (m, b, tau, kp, kd, d): fractional delays, d > tau, exact multiples of tau, P and PD
    (1.0, 1.0, 0.1, 5.0, 0.0, 0.03),
    (1.0, 1.0, 0.1, 8.0, 0.2, 0.0),
    (1.0, 1.0, 0.1, 4.0, 0.3, 0.1),
    (1.0, 1.0, 0.1, 3.0, 0.1, 0.25),
    (1.0, 2.0, 0.05, 20.0, 0.5, 0.15),
    (2.0, 0.5, 0.2, 1.0, 0.4, 0.37),
    (7.58e-5, 1e-4, 0.05, 0.002, 1e-4, 0.12),
    (1.0, 0.3, 0.5, 0.2, 0.0, 1.0),
    (1.0, 1.0, 0.3, 0.5, 0.05, 0.9),
]


@pytest.mark.parametrize("m, b, tau, kp, kd, d", CASES)
def test_eigenvalues_are_the_roots_of_the_pulse_transfer_characteristic(m, b, tau, kp, kd, d):
    disk = DiskParameters(m, b, 0.0)
    eig = np.linalg.eigvals(ls.loop_matrix(disk, tau, kp, kd, d))
    roots = pulse_characteristic_roots(disk, tau, kp, kd, d)
    eig = eig[np.abs(eig) > 1e-5]
    roots = roots[np.abs(roots) > 1e-5]
    assert eig.size == roots.size >= 2
    for root in roots:
        assert np.min(np.abs(eig - root)) <= 1e-8 * max(1.0, abs(root))
    assert np.sort(np.abs(eig))[-3:] == pytest.approx(np.sort(np.abs(roots))[-3:], rel=1e-8)
    assert ls.loop_spectral_radius(disk, tau, kp, kd, d) == pytest.approx(np.max(np.abs(roots)), rel=1e-8)


# --- 3. direct time stepping ---------------------------------------------------------------------

def step_directly(disk, tau, kp, kd, d, state, steps):
    """x_0..x_steps of the exact loop, piece by piece (scipy expm), the active command found by time."""
    m, b = disk.inertia, disk.viscous_damping
    n = int(math.floor(d / tau + 1e-12))
    x, v, x_prev = state[:3]
    commands = {k: state[3 + k + n + 1] for k in range(-n - 1, 0)}  # c_{-n-1} .. c_{-1}
    generator = np.array([[0.0, 1.0, 0.0], [0.0, -b / m, 1.0 / m], [0.0, 0.0, 0.0]])
    xs = [x]
    for j in range(steps):
        commands[j] = -kp * x - kd * (x - x_prev) / tau
        start, end = j * tau, (j + 1) * tau
        switches = [k * tau + d for k in range(j - n - 3, j + 2)]
        cuts = [start] + sorted(t for t in switches if start + 1e-9 * tau < t < end - 1e-9 * tau) + [end]
        x_prev = x
        y = np.array([x, v])
        for t0, t1 in zip(cuts[:-1], cuts[1:]):
            active = math.floor((0.5 * (t0 + t1) - d) / tau)  # c_k acts over [k tau + d, (k + 1) tau + d)
            y = (expm(generator * (t1 - t0)) @ np.array([y[0], y[1], commands[active]]))[:2]
        x, v = float(y[0]), float(y[1])
        xs.append(x)
    return np.array(xs)


@pytest.mark.parametrize("m, b, tau, kp, kd, d", CASES[:4] + CASES[5:6] + CASES[7:])
def test_matrix_steps_are_the_direct_recursion(m, b, tau, kp, kd, d):
    disk = DiskParameters(m, b, 0.0)
    matrix = ls.loop_matrix(disk, tau, kp, kd, d)
    rng = np.random.default_rng(7)
    state = rng.normal(size=matrix.shape[0])
    direct = step_directly(disk, tau, kp, kd, d, state, 400)
    s, stepped = state.copy(), [state[0]]
    for _ in range(400):
        s = matrix @ s
        stepped.append(s[0])
    stepped = np.array(stepped)
    scale = np.maximum.accumulate(np.abs(direct))
    assert np.max(np.abs(stepped - direct) / scale) < 1e-12


@pytest.mark.parametrize("factor", [0.8, 1.15])
@pytest.mark.parametrize("kd, d", [(0.0, 0.13), (0.1, 0.1), (0.05, 0.27)])
def test_growth_rate_of_the_direct_recursion_is_the_radius(factor, kd, d):
    disk, tau = UNIT, 0.1
    kp = factor * ls.loop_kp_max(disk, tau, kd, d)
    rho = ls.loop_spectral_radius(disk, tau, kp, kd, d)
    n = int(math.floor(d / tau + 1e-12))
    state = np.random.default_rng(3).normal(size=n + 4)
    xs = np.abs(step_directly(disk, tau, kp, kd, d, state, 400))
    rate = (math.log(xs[350:].max()) - math.log(xs[150:201].max())) / 200.0
    assert abs(rate - math.log(rho)) < 1e-3
    assert (rate > 0) == (factor > 1)


# --- 4. asymptotes and the paper's disk --------------------------------------------------------------

@pytest.mark.parametrize("kd, d, expected", [(0.0, 0.0, 0.200), (0.0, 5e-4, 0.100), (0.0, 1e-3, 0.0667),
                                             (1e-4, 0.0, 0.400)])
def test_table1_disk_limits(kd, d, expected):
    assert ls.loop_kp_max(TABLE1, 1e-3, kd, d) == pytest.approx(expected, rel=0.01)
    assert ls.small_theta_kp_max(TABLE1, 1e-3, kd, d) == pytest.approx(expected, rel=0.005)


@pytest.mark.parametrize("theta", [1e-3, 1e-4, 1e-5])
def test_delayed_p_max_times_theta_tends_to_two_over_one_plus_two_delta(theta):
    for delta in (0.5, 1.0, 2.5):
        assert abs(ls.loop_p_max(theta, delta) * theta - 2.0 / (1 + 2 * delta)) < theta


@pytest.mark.parametrize("kd_ratio, delta", [(1.0, 0.5), (1.0, 1.0), (2.0, 0.5), (3.0, 2.0)])
def test_asymptote_also_holds_with_kd_and_delay_together(kd_ratio, delta):
    errors = []
    for theta in (1e-2, 1e-3, 1e-4):
        asymptote = 2 * (1 + kd_ratio) / ((1 + 2 * delta) * theta)
        errors.append(abs(ls.loop_p_max(theta, delta, kd_ratio) / asymptote - 1))
    assert errors[2] < 1e-3 and errors[0] > errors[1] > errors[2]  # O(theta)


def test_undamped_disk():
    free = DiskParameters(1.0, 0.0, 0.0)
    assert ls.loop_kp_max(free, 0.01) == 0.0
    assert ls.loop_kp_max(free, 0.01, input_delay=0.013) == 0.0
    assert ls.loop_spectral_radius(free, 0.01, 1e-3) > 1.0
    assert ls.loop_kp_max(free, 0.01, kd=0.01) == pytest.approx(2.0, rel=1e-3)
    # a derivative gain too large for the delay: unstable at every small kp
    assert ls.loop_kp_max(free, 1.0, kd=1.0, input_delay=1.0) == 0.0


def test_kp_max_is_where_the_radius_crosses_one():
    for kd, d in [(0.0, 0.0), (0.2, 0.04), (0.1, 0.35)]:
        kp = ls.loop_kp_max(UNIT, 0.1, kd, d)
        assert ls.loop_spectral_radius(UNIT, 0.1, kp * (1 - 1e-9), kd, d) < 1.0
        assert ls.loop_spectral_radius(UNIT, 0.1, kp * (1 + 1e-9), kd, d) > 1.0
        assert all(ls.loop_spectral_radius(UNIT, 0.1, f * kp, kd, d) < 1.0 for f in np.geomspace(1e-6, 0.999, 40))


def test_a_200_point_curve_is_fast():
    start = time.perf_counter()
    curve = [ls.loop_p_max(theta, 0.5, 1.0) for theta in np.geomspace(1e-4, 10, 200)]
    assert time.perf_counter() - start < 1.0
    assert all(0.0 < p < math.inf for p in curve)


# --- 5. bad input ----------------------------------------------------------------------------------

@pytest.mark.parametrize("call, name", [
    (lambda: ls.loop_kp_max(TABLE1, 1e-3, input_delay=-1e-3), "input_delay"),
    (lambda: ls.loop_spectral_radius(TABLE1, 1e-3, 0.1, kd=math.nan), "kd"),
    (lambda: ls.loop_matrix(TABLE1, 0.0, 0.1), "sample_period"),
    (lambda: ls.loop_matrix(TABLE1, 1e-3, -0.1), "kp"),
    (lambda: ls.loop_p_max(1e-3, delay_ratio=math.inf), "delay_ratio"),
    (lambda: ls.loop_p_max(-1.0), "theta"),
    (lambda: ls.small_theta_kp_max(TABLE1, 1e-3, kd=-1.0), "kd"),
    (lambda: ls.loop_kp_max(TABLE1, 1e-7, input_delay=1.0), "input_delay"),
])
def test_bad_input_names_the_parameter(call, name):
    with pytest.raises(ParameterError) as info:
        call()
    message = str(info.value)
    assert message.startswith(f"{name} = ") and "allowed" in message and "\n" not in message
