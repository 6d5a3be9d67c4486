"""The basin of attraction at one (tau, kp) point: its rest boundary at v0 = 0 is Eq. 23's x0_cr."""

from __future__ import annotations

import doctest
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sdfric_ros.charts import basin
from sdfric_ros.charts.curves import read_curves_csv
from sdfric_ros.cli.main import main
from sdfric_ros.core import stability
from sdfric_ros.core.batch import REST, simulate_batch
from sdfric_ros.core.config import load_config

CONFIG = load_config()
A = CONFIG.point("A")
#: Eq. 23 at point A (tau = 2 ms, kp = 0.5 N m/rad of the Table 1 disk).
X0_CR_A = 0.41369


@pytest.fixture(scope="module")
def grid_a() -> basin.Basin:
    # 201 x 201 over +-0.6 rad: x0_cr is not a node (step 0.006 rad); 8 s decide every cell near the boundary
    return basin.basin_grid(CONFIG, A.sample_period, A.kp, grid=201, duration=8.0, x0_max=0.6)


def test_eq23_at_point_a_is_the_limit_cycle_amplitude() -> None:
    control = CONFIG.control(A)
    x_cr = stability.x0_critical(CONFIG.disk, control)
    r = stability.half_cycle_ratio(stability.characteristic_si(CONFIG.disk, control))
    c = CONFIG.disk.coulomb_friction / A.kp * (1 + r)
    assert round(x_cr, 5) == X0_CR_A
    assert math.isclose(c / (r - 1), x_cr, rel_tol=1e-12)  # c/(r - 1) of the half-cycle map is Eq. 23


def test_grid_rest_boundary_at_v0_zero_is_eq23_within_one_step(grid_a: basin.Basin) -> None:
    b = grid_a
    assert b.x0.size == b.v0.size == 201 and 0.0 in b.v0 and b.setpoint in b.x0
    assert math.isclose(b.step_x0, 0.006, rel_tol=1e-12)
    edge = b.rest_boundary()
    assert edge - b.step_x0 < X0_CR_A <= edge  # the first cell that moves is the first one beyond x0_cr
    assert np.all(b.outcome[b.v0 == 0.0][0][np.abs(b.x0 - b.setpoint) < X0_CR_A] == REST)
    assert b.counts()["undecided"] == 0
    # the paper's loop is odd: the basin is symmetric under (x0, v0) -> (-x0, -v0)
    assert np.mean(b.outcome == b.outcome[::-1, ::-1]) > 0.999


def test_refined_boundary_at_v0_zero_is_eq23_to_1e_3(grid_a: basin.Basin) -> None:
    edge = grid_a.rest_boundary()
    low, high = basin.refine_boundary(CONFIG, A.sample_period, A.kp, edge - grid_a.step_x0, edge,
                                      duration=12.0, rtol=1e-7)
    assert high - low <= 1e-7 * high
    measured = 0.5 * (low + high)
    x_cr = stability.x0_critical(CONFIG.disk, CONFIG.control(A))
    assert abs(measured / X0_CR_A - 1) < 1e-3
    assert abs(measured / x_cr - 1) < 1e-5  # measured: +2.8e-6 (Eq. 23 neglects the sampling harmonics)


def test_refine_needs_a_bracket() -> None:
    with pytest.raises(ValueError, match="must rest"):
        basin.refine_boundary(CONFIG, A.sample_period, A.kp, 0.5, 0.6, duration=3.0)


def test_limit_cycle_orbit_is_closed_at_x0_cr() -> None:
    orbit = basin.limit_cycle_orbit(CONFIG, A.sample_period, A.kp)
    assert orbit["amplitudes"].size == 4
    assert np.allclose(orbit["amplitudes"], X0_CR_A, rtol=1e-4)
    assert abs(orbit["x"][-1] - orbit["x"][0]) < 1e-3 and abs(orbit["v"][-1]) < 0.1  # back at (x0_cr, 0)
    assert np.max(np.abs(orbit["v"])) > 20.0  # a closed curve in (x, v), not a line


def test_no_x0_cr_where_rho_below_one_gives_default_ranges_and_a_note() -> None:
    b = basin.basin_grid(CONFIG, A.sample_period, 0.1, grid=9, duration=2.0)
    assert b.x0_cr is None and math.isnan(b.rest_boundary())
    assert b.counts()["rest"] == 81
    assert len(b.notes) == 1 and "no unstable limit cycle" in b.notes[0]
    assert math.isclose(b.x0[-1] - b.setpoint, 0.8, rel_tol=1e-12)  # 2 |x0 - x_d| of the config
    assert basin.limit_cycle_orbit(CONFIG, A.sample_period, 0.1) is None


def test_extensions_pass_through_to_the_batch_simulator() -> None:
    cfg = CONFIG.with_overrides(input_delay=2e-4, static_friction=1.2e-2, kd=1e-4, position_quantum=1e-3)
    b = basin.basin_grid(cfg, A.sample_period, A.kp, grid=12, duration=2.0, x0_max=0.5, v0_max=40.0)
    xs, vs = np.meshgrid(b.x0, b.v0)
    d = cfg.disk
    direct = simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, A.sample_period, A.kp, xs, vs,
                            duration=2.0, static_friction=1.2e-2, kd=1e-4, input_delay=2e-4,
                            position_quantum=1e-3).outcome
    assert np.array_equal(b.outcome, direct)
    assert math.isclose(b.rest_band, 1.2e-2 / A.kp)  # fS / kp


def test_bad_ranges_are_named() -> None:
    with pytest.raises(ValueError, match="x0_max"):
        basin.basin_grid(CONFIG, A.sample_period, A.kp, grid=4, duration=1.0, x0_max=-1.0)
    with pytest.raises(ValueError, match="grid"):
        basin.basin_grid(CONFIG, A.sample_period, A.kp, grid=1, duration=1.0)


def test_grid_and_boundary_need_no_matplotlib() -> None:
    code = ("import sys; from sdfric_ros.charts import basin; from sdfric_ros.core.config import load_config; "
            "b = basin.basin_grid(load_config(), 2e-3, 0.5, grid=6, duration=1.0); "
            "assert 'matplotlib' not in sys.modules, 'matplotlib imported'; print(b.outcome.shape)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "(6, 6)", proc.stderr


def test_docstring_examples() -> None:
    result = doctest.testmod(basin, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0, result


# --- CLI ----------------------------------------------------------------------------------------------

def test_cli_writes_png_and_boundary_csv(tmp_path: Path, capsys) -> None:
    png, csv_path = tmp_path / "basin.png", tmp_path / "basin.csv"
    assert main(["chart", "--kind", "basin", "--tau", str(A.sample_period), "--kp", str(A.kp), "--grid", "41",
                 "--duration", "4", "--x0-max", "0.6", "--out", str(png), "--csv", str(csv_path),
                 "--size", "800x600"]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    out = capsys.readouterr().out
    assert f"wrote {png}" in out and f"wrote {csv_path}" in out and "Eq. 23: x0_cr = 0.41369 rad" in out
    assert "refined 0.41369" in out
    c = read_curves_csv(csv_path)
    assert list(c) == ["v0_rad_per_s", "x0_boundary_rad"] and c["v0_rad_per_s"].size == 41
    row = int(np.flatnonzero(c["v0_rad_per_s"] == 0.0)[0])
    assert 0.0 <= c["x0_boundary_rad"][row] - X0_CR_A < 0.6 / 20  # within one step (0.03 rad) above x0_cr


@pytest.mark.parametrize("argv, needle", [
    (["chart", "--kind", "basin", "--kp", "0.5"], "--kind basin needs --tau S and --kp K"),
    (["chart", "--kind", "basin", "--tau", "2e-3"], "--kind basin needs --tau S and --kp K"),
    (["chart", "--kind", "basin", "--tau", "2e-3", "--kp", "0.5", "--x0-max", "-1"], "--x0-max"),
    (["chart", "--kind", "basin", "--tau", "0", "--kp", "0.5"], "--tau"),
])
def test_cli_bad_input_is_one_line_exit_2(argv, needle, capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sdfric: error:") and needle in err, err
    assert not list(tmp_path.iterdir())  # nothing written
