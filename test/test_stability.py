"""Stability analysis against independent routes: numpy eigenvalues, mpmath, asymptotes, bisection."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest

from sdfric_ros.core import stability as st
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.simulator import simulate

THETAS = [1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0]


def eq15_literal(theta: float, p: float) -> tuple[complex, complex]:
    """Eq. 15-16 exactly as printed (with the two epsilons of the erratum), in 60-digit arithmetic."""
    with mpmath.workdps(60):
        th, pp = mpmath.mpf(theta), mpmath.mpf(p)
        eps = mpmath.exp(-th) - 1
        eps2 = mpmath.exp(-2 * th) - 2 * mpmath.exp(-th) + 1  # = eps^2
        delta = pp**2 * (eps2 + 2 * th * eps + th**2) + pp * (2 * th * eps - 2 * eps2) + eps2
        centre = (eps * (1 - pp) - pp * th + 2) / 2
        root = mpmath.sqrt(delta) / 2
        return complex(centre + root), complex(centre - root)


@pytest.mark.parametrize("theta", THETAS)
@pytest.mark.parametrize("p_factor", [0.01, 0.3, 0.9, 1.0001, 1.5, 8.0])
def test_multipliers_match_numpy_eigenvalues_and_eq15(theta, p_factor):
    p = p_factor * st.p_max(theta)[0]
    ch = st.multipliers(theta, p)
    matrix, _ = st.transition_matrix(theta, p)
    ours = sorted([ch.z1, ch.z2], key=lambda z: (z.real, z.imag))
    eig = sorted(np.linalg.eigvals(matrix).astype(complex), key=lambda z: (z.real, z.imag))
    lit = sorted(eq15_literal(theta, p), key=lambda z: (z.real, z.imag))
    for a, b, c in zip(ours, eig, lit):
        assert abs(a - c) <= 1e-12 * max(1.0, abs(c))  # Eq. 15 in high precision: the reference
        assert abs(a - b) <= 1e-8 * max(1.0, abs(b))  # numpy in double precision
    assert ch.rho == pytest.approx(max(abs(z) for z in lit), rel=1e-12)


@pytest.mark.parametrize("theta", [1e-6, 1e-4, 1e-2])
def test_rho_minus_one_resolved_at_small_theta(theta):
    # near the boundary rho - 1 ~ 1e-6 .. 1e-10: compare ln rho with 60-digit Eq. 15
    for factor in (0.999, 1.001):
        p = factor * st.p_max(theta)[0]
        with mpmath.workdps(60):
            ref = float(mpmath.log(abs(mpmath.mpc(*eq15_literal_parts(theta, p)))))
        ch = st.multipliers(theta, p)
        assert ch.log_rho == pytest.approx(ref, rel=1e-9)
        assert (ch.rho < 1) == (factor < 1)


def eq15_literal_parts(theta, p):
    with mpmath.workdps(60):
        th, pp = mpmath.mpf(theta), mpmath.mpf(p)
        eps = mpmath.expm1(-th)
        delta = pp**2 * (eps**2 + 2 * th * eps + th**2) + pp * (2 * th * eps - 2 * eps**2) + eps**2
        centre = (eps * (1 - pp) - pp * th + 2) / 2
        return centre, mpmath.sqrt(-delta) / 2


@pytest.mark.parametrize("theta", [1e-6, 1e-4, 1e-3, 1e-2])
def test_p_max_small_theta_asymptote(theta):
    p, kind = st.p_max(theta)
    assert kind == "neimark_sacker"
    assert p - 2.0 / theta == pytest.approx(1.0 / 3.0, abs=max(1e-6, 0.2 * theta))


@pytest.mark.parametrize("theta", [1e-3, 0.1, 1.0, 3.0, 5.0, 10.0, 20.0])
def test_p_max_is_where_numpy_eigenvalues_leave_the_unit_circle(theta):
    p, kind = st.p_max(theta)
    for factor, stable in ((1 - 1e-6, True), (1 + 1e-6, False)):
        matrix, _ = st.transition_matrix(theta, factor * p)
        assert (max(abs(np.linalg.eigvals(matrix))) < 1) == stable
    matrix, _ = st.transition_matrix(theta, p)
    z = np.linalg.eigvals(matrix)
    if kind == "flip":
        assert np.min(np.abs(z + 1)) < 1e-6
    else:
        assert np.all(np.abs(z.imag) > 0) and np.allclose(np.abs(z), 1, atol=1e-9)


def test_regions():
    theta = 1e-2
    low, high = st.kappa_complex_range(theta)
    assert st.characteristic(theta, 0.5 * low).region == "real_positive"
    assert st.characteristic(theta, math.sqrt(low * high)).region == "complex"
    assert st.characteristic(theta, 2 * high).region == "real_negative"
    # critical damping of the continuous limit: p = 1/4
    assert low / theta**2 == pytest.approx(0.25, rel=1e-2)


def test_table1_describing_function_damping():
    b_c = st.describing_function_damping(1.05e-2, 32.4593)
    assert b_c == pytest.approx(0.41187e-3, rel=1e-5)


def test_self_consistent_v_reproduces_table1(paper):
    v = st.self_consistent_velocity_amplitude(paper.disk, 0.5, 0.4)
    assert v == pytest.approx(32.4593, rel=2e-5)


def test_paper_claims_at_points(paper):
    from sdfric_ros.core.point_analysis import analyse_point
    rows = {p.name: analyse_point(paper, p) for p in paper.points.values()}
    for name in "ACE":
        assert rows[name]["envelope"] == "concave" and rows[name]["outcome"] == "rest"
        assert not rows[name]["frictionless_stable"] and rows[name]["coulomb_stable"]
    assert rows["D"]["envelope"] == "linear" and rows["D"]["frictionless_stable"]
    assert rows["B"]["outcome"] == "growing" and not rows["B"]["coulomb_stable"]
    assert rows["F"]["frictionless_stable"]
    # the describing function with Table 1's V is wrong at B (says stable) and C (says unstable)
    assert rows["B"]["df_stable"] is True and rows["C"]["df_stable"] is False
    assert rows["C"]["outcome"] == "rest"
    # where the theory applies (rho > 1) Eq. 24 agrees with the simulation at every point
    for row in rows.values():
        assert row["coulomb_stable"] == (row["outcome"] == "rest")


@pytest.mark.parametrize("name,tol", [("A", 1e-3), ("B", 1e-3), ("C", 1e-3), ("E", 5e-3)])
def test_eq23_x0_cr_against_bisection_with_exact_simulator(paper, name, tol):
    control = paper.control(paper.point(name))
    x0_cr = st.x0_critical(paper.disk, control)

    def grows(x0: float) -> bool:
        return simulate(paper.disk, control, InitialState(x0, 0.0), 3.0).outcome == "growing"

    lo, hi = 0.5 * x0_cr, 2.0 * x0_cr
    assert not grows(lo) and grows(hi)
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if grows(mid) else (mid, hi)
    assert 0.5 * (lo + hi) == pytest.approx(x0_cr, rel=tol)


def test_eq24_boundary_is_a_root_and_consistent_with_x0_cr(paper):
    disk = paper.disk
    for tau in (0.5e-3, 1e-3, 2e-3, 4e-3):
        kp_cr = st.kp_critical(disk, tau, 0.4)
        assert kp_cr is not None and kp_cr > st.kp_max(disk, tau)[0]
        # on the boundary the critical amplitude equals the initial amplitude
        assert st.x0_critical(disk, ControlParameters(tau, kp_cr)) == pytest.approx(0.4, rel=1e-9)
        assert st.coulomb_stable(disk, ControlParameters(tau, 0.99 * kp_cr), 0.4)
        assert not st.coulomb_stable(disk, ControlParameters(tau, 1.01 * kp_cr), 0.4)
    # dimensionless form: p_cr(theta; sigma/x0) and the SI form agree
    tau = 2e-3
    theta = disk.beta * tau
    sigma = disk.inertia * disk.coulomb_friction / disk.viscous_damping**2
    p_cr = st.p_critical(theta, sigma / 0.4)
    assert p_cr * disk.viscous_damping**2 / disk.inertia == pytest.approx(st.kp_critical(disk, tau, 0.4), rel=1e-10)


def test_eq24_negative_coth_region_is_stable(paper):
    # where rho < 1 Eq. 24 literally gives a negative p_cr; those points are stable
    control = paper.control(paper.point("F"))
    ch = st.characteristic_si(paper.disk, control)
    assert ch.rho < 1 and 1 / math.tanh(math.pi * ch.log_rho / (2 * ch.vartheta)) < 0
    assert st.coulomb_stable(paper.disk, control, 0.4) and st.x0_critical(paper.disk, control) is None


def test_undamped_disk_is_always_frictionless_unstable():
    disk = DiskParameters(7.58e-5, 0.0, 1.05e-2)
    for kp in (0.01, 0.5, 5.0):
        control = ControlParameters(1e-3, kp)
        ch = st.characteristic_si(disk, control)
        # double integrator with ZOH: det = 1 + kp tau^2 / (2 m)
        assert ch.rho**2 == pytest.approx(1 + kp * 1e-6 / (2 * 7.58e-5), rel=1e-12)
        assert not st.frictionless_stable(disk, control)
        assert st.x0_critical(disk, control) is not None  # friction can still hold small amplitudes


def test_self_consistent_v_changes_the_df_verdicts(tmp_path):
    # docs/design.md, "Physics and the paper's errata": with V = x0 omega_d recomputed per point the DF verdict at B and C flips
    from sdfric_ros.core.point_analysis import analyse_point
    from sdfric_ros.core.config import default_config_path, load_config
    text = default_config_path().read_text().replace("velocity_amplitude: 32.4593",
                                                     "velocity_amplitude: self_consistent")
    cfg_path = tmp_path / "sc.yaml"
    cfg_path.write_text(text)
    cfg = load_config(cfg_path)
    rows = {p.name: analyse_point(cfg, p) for p in cfg.points.values()}
    assert rows["B"]["df_stable"] is False and rows["C"]["df_stable"] is True
    assert rows["A"]["df_stable"] is True  # at A the self-consistent V is Table 1's V


def test_kp_critical_is_even_in_x0_and_none_without_motion(paper):
    disk = paper.disk
    assert st.kp_critical(disk, 0.02, -0.4) == st.kp_critical(disk, 0.02, 0.4) is not None
    assert st.kp_critical(disk, 0.02, 0.0) is None
