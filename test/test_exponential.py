"""The cancellation-free exponential functions against 100-digit arithmetic."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

from sdfric_ros.core.exponential import chi, phi1, phi1_array, phi2, phi2_array, psi

Z = [0.0, 1e-14, 1e-9, 1e-6, 1e-4, 1e-3, 0.01, 0.1, 0.5, 0.9, 0.999999, 1.0, 1.2, 3.0, 10.0, 60.0]


def exact(z: float) -> tuple[float, float, float, float]:
    with mpmath.workdps(100):
        if z == 0:
            return 1.0, 0.5, 0.5, 0.0
        zz = mpmath.mpf(z)
        e = mpmath.exp(-zz)
        return tuple(float(v) for v in ((1 - e) / zz, (zz - 1 + e) / zz**2, (1 - (1 + zz) * e) / zz**2,
                                        (zz - 2 + (2 + zz) * e) / zz**2))


@pytest.mark.parametrize("z", Z)
def test_scalar_functions_to_a_few_ulp(z):
    for got, ref in zip((phi1(z), phi2(z), psi(z), chi(z)), exact(z)):
        assert got == pytest.approx(ref, rel=1e-15, abs=1e-300)


def test_array_forms_equal_scalar_forms():
    z = np.array(Z)
    assert np.allclose(phi1_array(z), [phi1(v) for v in Z], rtol=2e-16, atol=0)
    assert np.allclose(phi2_array(z), [phi2(v) for v in Z], rtol=5e-16, atol=0)
    small = np.array([1e-6, 2e-3])  # fewer Horner terms when every z is small: still exact
    assert np.allclose(phi2_array(small), [phi2(v) for v in small], rtol=2e-16, atol=0)


@pytest.mark.parametrize("z", [-60.0, -3.0, -1.0, -0.999, -0.5, -1e-3, -1e-9])
def test_negative_arguments_too(z):
    """Outside the range in use (z >= 0), but right: the series only where |z| < 1, the direct form beyond."""
    for got, ref in zip((phi1(z), phi2(z), psi(z), chi(z)), exact(z)):
        assert got == pytest.approx(ref, rel=1e-13, abs=1e-300)
    mixed = np.array([z, 0.5, 3.0, -0.2])
    assert np.allclose(phi2_array(mixed), [phi2(v) for v in mixed.tolist()], rtol=5e-16, atol=0)
