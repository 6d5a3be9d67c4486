"""Hostile command-line and config input: each refused with one line and exit 2 (or given the right result)."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from sdfric_ros.cli.main import main
from sdfric_ros.core import stability
from sdfric_ros.core.parameters import LIMITS
from sdfric_ros.core.simulator import MAX_SAMPLES

from conftest import CONFIG


def one_line_error(capsys, argv: list[str], *needles: str) -> str:
    """Run the CLI in this process; assert exit 2, nothing on stdout, one line naming the needles."""
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, (argv, rc, out, err)
    assert out == "" and err.count("\n") == 1 and err.startswith("sdfric: error: "), (argv, err)
    assert "Traceback" not in err and "Warning" not in err
    for needle in needles:
        assert needle in err, (argv, err)
    return err


def json_of(capsys, argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


# --- negative numbers in exponent form are values, not options ----------------------------------

def test_negative_exponent_numbers_are_values(capsys):
    res = json_of(capsys, ["stability", "--tau", "2e-3", "--kp", "0.5", "--x0", "-4e-1", "--json"])
    ref = json_of(capsys, ["stability", "--tau", "2e-3", "--kp", "0.5", "--x0=-0.4", "--json"])
    assert res == ref and res["coulomb_stable"] is True
    sim = json_of(capsys, ["simulate", "--tau", "2e-3", "--kp", "0.5", "--x0", "-4e-1", "--setpoint", "-1e-2",
                           "--v0", "-1e1", "--duration", "1", "--json"])
    ref = json_of(capsys, ["simulate", "--tau", "2e-3", "--kp", "0.5", "--x0=-0.4", "--setpoint=-0.01",
                           "--v0=-10", "--duration", "1", "--json"])
    assert sim == ref
    one_line_error(capsys, ["stability", "--tau", "2e-3", "--kp", "0.5", "--x0", "-inf"], "--x0 = -inf is not finite")


# --- values that overflowed: refused with the range ------------------------------------------------

@pytest.mark.parametrize("argv, needle", [
    (["stability", "--tau", "1e308", "--kp", "0.5"], "--tau = 1e+308 is out of range: allowed 1e-07 <= --tau <= 10"),
    (["stability", "--tau", "1e-3", "--kp", "0.5", "--b", "1e308"], "--b = 1e+308 is out of range"),
    (["stability", "--tau", "1e-3", "--kp", "0.5", "--m", "1e-308"], "--m = 1e-308 is out of range: allowed 1e-12"),
    (["stability", "--tau", "1e-3", "--kp", "0.5", "--m", "5e-324"], "--m = 4.94066e-324 is out of range"),
    (["boundary", "--theta", "1e-300"], "--theta = 1e-300 is out of range: allowed 1e-09 <= --theta <= 10000"),
    (["boundary", "--theta", "1e308"], "--theta = 1e+308 is out of range"),
    (["simulate", "--point", "A", "--duration", "1e308"], "--duration = 1e+308 is out of range"),
    (["chart", "--kind", "dimensional", "--tau-max", "1e308"], "--tau-max = 1e+308 is out of range"),
    (["chart", "--kind", "simulated", "--duration", "1e308"], "--duration = 1e+308 is out of range"),
    (["stability", "--tau", "1e-3", "--kp", "1e9"], "--kp = 1e+09 is out of range: allowed 0 <= --kp <= 1e+06"),
])
def test_values_that_overflowed_are_refused_with_the_range(capsys, tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    one_line_error(capsys, argv, needle)


def test_extreme_but_allowed_values_give_finite_answers(capsys):
    """The corners of LIMITS: no exception, no NaN in the JSON."""
    for tau in (LIMITS["sample_period"].low, LIMITS["sample_period"].high):
        for m in (LIMITS["inertia"].low, LIMITS["inertia"].high):
            for b in (0.0, 1e-300, LIMITS["viscous_damping"].high):
                res = json_of(capsys, ["stability", "--tau", repr(tau), "--kp", "1e6", "--m", repr(m), "--b", repr(b),
                                       "--fc", "1e3", "--x0", "1e6", "--json"])
                assert res["region"] in ("complex", "real_positive", "real_negative"), res
    for theta in (LIMITS["theta"].low, LIMITS["theta"].high):
        for s in (LIMITS["sigma_over_x0"].low, LIMITS["sigma_over_x0"].high):
            res = json_of(capsys, ["boundary", "--theta", repr(theta), "--sigma-over-x0", repr(s), "--json"])
            assert res["p_max"] > 0


# --- no unbounded work: refused up front with the limit named ----------------------------------------

@pytest.mark.parametrize("argv, needles", [
    (["simulate", "--point", "A", "--duration", "1e6"], ["5e+08 sampling instants", "at most 1e+07 per run"]),
    (["simulate", "--tau", "1e-7", "--kp", "0.5", "--duration", "1.5"], ["1.5e+07 sampling instants"]),
    (["simulate", "--tau", "1e-9", "--kp", "0.5", "--duration", "1"], ["--tau = 1e-09 is out of range"]),
    (["simulate", "--point", "A", "--csv", "x.csv", "--dense", "1e-9"], ["--dense = 1e-09 is out of range"]),
    (["simulate", "--point", "A", "--csv", "x.csv", "--dense", "1e-7"], ["5e+07 rows", "at most 1e+07"]),
    (["chart", "--kind", "simulated", "--grid", "2000", "--duration", "1e6"], ["sampling intervals", "at most 2e+10"]),
])
def test_unbounded_work_is_refused_before_it_starts(capsys, tmp_path, monkeypatch, argv, needles):
    monkeypatch.chdir(tmp_path)
    t0 = time.monotonic()
    one_line_error(capsys, argv, *needles)
    assert not (tmp_path / "x.csv").exists()
    assert time.monotonic() - t0 < 30  # refused, not computed (generous: the machine is shared)


@pytest.mark.parametrize("text, needles", [
    ("run:\n  duration: 1.0e12\n", ["run.duration = 1e+12 is out of range"]),
    ("points:\n  A: {sample_period: 1.0e-300, kp: 0.5}\n", ["points.A.sample_period = 1e-300 is out of range"]),
    ("disk:\n  inertia: true\n", ["disk.inertia = True is a boolean, not a number"]),
])
def test_config_values_out_of_range_or_boolean(capsys, tmp_path, text, needles):
    cfg = tmp_path / "c.yaml"
    base = "disk:\n  inertia: 7.58e-5\n  viscous_damping: 1.0e-4\n  coulomb_friction: 1.05e-2\n"
    cfg.write_text(text if text.startswith("disk") else base + text)
    if text.startswith("disk"):
        cfg.write_text(text + "  viscous_damping: 1.0e-4\n  coulomb_friction: 1.05e-2\n")
    one_line_error(capsys, ["points", "--config", str(cfg)], *needles)


def test_one_rule_for_an_integer_double_in_a_params_file(capsys, tmp_path):
    """``kp: 1`` in a ROS params file: the CLI refuses it with the node's own words."""
    params = tmp_path / "rig.yaml"
    params.write_text("/**:\n  ros__parameters:\n    inertia: 7.58e-5\n    viscous_damping: 1.0e-4\n"
                      "    coulomb_friction: 1.05e-2\n    sample_period: 2.0e-3\n    kp: 1\n")
    err = one_line_error(capsys, ["points", "--config", str(params)], "kp = 1 has the wrong type (integer): write 1.0")
    node = subprocess.run([sys.executable, "-m", "sdfric_ros.ros.entry", "controller", "--ros-args",
                           "--params-file", str(params)], capture_output=True, text=True, timeout=120)
    assert node.returncode == 2
    assert err.split("error: ", 1)[1].strip() in node.stderr  # the same sentence


def test_a_huge_value_is_not_echoed_whole(capsys):
    err = one_line_error(capsys, ["stability", "--tau", "x" * 100_000, "--kp", "0.5"], "--tau =", "is not a number")
    assert len(err) < 200


# --- the CLI's own conflicts and options -------------------------------------------------------------

@pytest.mark.parametrize("argv, needles", [
    (["loop", "--point", "A", "--params-file", str(CONFIG / "point_B.yaml")], ["either --point A or --params-file"]),
    (["loop", "--params-file", "missing/p.yaml"], ["'missing/p.yaml' does not exist"]),  # in tmp_path
    (["bench", "sim", "--repeat", "-1"], ["--repeat = -1 is out of range: allowed 1 <= repeat <= 100"]),
    (["bench", "sim", "--markdown", "missing/dir/B.md"], ["--markdown 'missing/dir/B.md' cannot be written"]),
    (["bench", "foo"], ["argument SUITE: invalid choice: 'foo'"]),
    (["simulate", "--point", "A", "--dense", "0.001"], ["--dense DT sets the rows of --csv FILE"]),
    (["simulate", "--point", "A", "--plot", "x.jpg"], ["--plot 'x.jpg': the extension must be .png or .svg"]),
])
def test_conflicts_and_misused_options(capsys, tmp_path, monkeypatch, argv, needles):
    monkeypatch.chdir(tmp_path)
    t0 = time.monotonic()
    one_line_error(capsys, argv, *needles)
    assert time.monotonic() - t0 < 30  # refused before any work


def test_loop_refuses_a_bad_value_before_starting_any_node(capsys, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    kp: -1.0\n")
    one_line_error(capsys, ["loop", "--params-file", str(bad)], "controller: parameter kp = -1 is out of range")


def test_analyze_point_without_config(capsys, tmp_path):
    from sdfric_ros.bags import write_trajectory_bag
    t = np.arange(100) * 2e-3
    bag = write_trajectory_bag(tmp_path, t, 0.4 * np.cos(40 * t), 0 * t, name="b")
    one_line_error(capsys, ["analyze", str(bag), "--point", "B"], "--point 'B' needs --config FILE")


# --- a diverging run is growing, not NaN -------------------------------------------------------------

def test_a_diverging_run_is_growing_and_writes_no_nan(capsys, tmp_path):
    out = tmp_path / "b.csv"
    res = json_of(capsys, ["simulate", "--tau", "0.01", "--kp", "100", "--csv", str(out), "--json"])
    assert res["outcome"] == "growing" and res["envelope"] == "growing"
    rows = list(csv.reader(out.open()))[1:]
    values = np.array([[float(c) for c in r] for r in rows])
    assert np.all(np.isfinite(values)) and len(rows) == res["n_samples"] < 501


# --- the Eq. 24 root where it is about to disappear, and at tiny friction ---------------------------

def _dense_root(theta: float, sigma_over_x0: float) -> float | None:
    """An independent route: the residual on a 200,000-point grid, the first sign change, refined by bisection."""
    kappa_ns, _ = stability.kappa_max(theta)
    _, high = stability.kappa_complex_range(theta)
    F = sigma_over_x0 * theta * theta

    def f(k: float) -> float:
        ratio = stability.critical_amplitude_ratio(stability.characteristic(theta, k))
        return (k / ratio if ratio else 0.0) - F
    grid = np.linspace(kappa_ns, high * (1 - 1e-12), 200_000)
    values = np.array([f(float(k)) for k in grid])
    crossing = np.flatnonzero((values[:-1] < 0) & (values[1:] >= 0))
    if not crossing.size:
        return None
    lo, hi = float(grid[crossing[0]]), float(grid[crossing[0] + 1])
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return hi / theta**2


def test_boundary_finds_the_root_just_before_it_disappears(capsys):
    res = json_of(capsys, ["boundary", "--theta", "1.8545175", "--json"])
    assert res["p_cr"] == pytest.approx(4.2364, abs=1e-4)
    assert res["p_cr"] == pytest.approx(_dense_root(1.8545175, 1.0), rel=1e-9)
    assert json_of(capsys, ["boundary", "--theta", "1.87", "--json"])["p_cr"] is None
    assert _dense_root(1.87, 1.0) is None


@pytest.mark.parametrize("sigma_over_x0", [1e-12, 1e-13, 1e-30])
def test_boundary_at_tiny_friction_is_just_above_p_max(capsys, sigma_over_x0):
    res = json_of(capsys, ["boundary", "--theta", "1e-3", "--sigma-over-x0", repr(sigma_over_x0), "--json"])
    assert res["p_cr"] is not None and res["p_cr"] >= res["p_max"]
    assert res["p_cr"] == pytest.approx(res["p_max"], rel=1e-6)
    assert not math.isnan(res["p_cr"])


def test_the_sample_limit_is_the_documented_one():
    assert MAX_SAMPLES == 10_000_000
