"""The sdfric CLI contract (docs/design.md, "CLI"): keys, files, exit codes, one-line errors."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sdfric_ros.cli.main import main

POINT_KEYS = ("name tau kp theta p sigma delta rho vartheta region frictionless_stable df_stable "
              "coulomb_stable x0_cr kp_cr outcome t_rest x_rest envelope r c").split()


def run_cli(*args: str) -> subprocess.CompletedProcess:
    """The real entry point in a subprocess (python -m sdfric_ros), as a user runs it."""
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    return subprocess.run([sys.executable, "-m", "sdfric_ros", *args], capture_output=True, text=True,
                          env=env, timeout=120)


def test_points_json_has_every_key_for_a_to_f():
    proc = run_cli("points", "--json")
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)
    assert [r["name"] for r in rows] == list("ABCDEF")
    for row in rows:
        assert set(POINT_KEYS) <= set(row)
        assert row["region"] in ("complex", "real_positive", "real_negative")
        assert row["outcome"] in ("rest", "growing", "limit_cycle", "undecided")
    a = rows[0]
    assert a["tau"] == 0.002 and a["kp"] == 0.5 and a["envelope"] == "concave"
    assert rows[3]["x0_cr"] is None  # D: rho < 1


def test_simulate_point_a_writes_sampled_csv(tmp_path):
    out = tmp_path / "out.csv"
    proc = run_cli("simulate", "--point", "A", "--csv", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.reader(out.open()))
    assert rows[0] == ["t", "x", "v", "u"] and len(rows) == 2502
    assert float(rows[1][1]) == 0.4 and float(rows[1][3]) == pytest.approx(-0.2)
    assert float(rows[2][0]) == pytest.approx(0.002)


def test_simulate_json_and_dense(tmp_path, capsys):
    out = tmp_path / "dense.csv"
    assert main(["simulate", "--point", "C", "--json", "--csv", str(out), "--dense", "1e-4"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert {"outcome", "t_rest", "x_rest", "envelope", "r", "c", "n_reversals", "n_samples"} <= set(res)
    assert res["n_samples"] == 1251
    rows = list(csv.reader(out.open()))
    assert len(rows) == 1 + 50001 and float(rows[-1][0]) == pytest.approx(5.0)


def test_simulate_effective_and_custom_point(capsys):
    assert main(["simulate", "--tau", "2e-3", "--kp", "0.5", "--model", "effective", "--duration", "1",
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    # no friction: it decays (convex, r < 1) without ever sticking, still moving after 1 s
    assert (res["outcome"], res["envelope"], res["n_reversals"], res["n_samples"]) == ("undecided", "convex", 25, 501)
    assert res["r"] == pytest.approx(0.99670, abs=1e-5)


def test_stability_and_boundary_json(capsys):
    assert main(["stability", "--tau", "2e-3", "--kp", "0.5", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(POINT_KEYS[:15]) <= set(res) and res["coulomb_stable"] is True
    assert main(["boundary", "--theta", "1e-3", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["p_max_kind"] == "neimark_sacker" and res["p_cr"] > res["p_max"] > 2000
    assert main(["boundary", "--theta", "10", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["p_max_kind"] == "flip" and res["p_cr"] is None


BAD = [
    (("stability", "--tau", "1e-3", "--kp", "1", "--m", "-1"), "--m"),
    (("simulate", "--tau", "0", "--kp", "1"), "--tau"),
    (("simulate", "--tau", "nan", "--kp", "1"), "--tau"),
    (("stability", "--tau", "1e-3", "--kp", "inf"), "--kp"),
    (("simulate", "--point", "Z"), "point"),
    (("simulate",), "--tau"),
    (("points", "--config", str(Path(__file__).parent / "data" / "missing" / "x.yaml")), "does not exist"),
    (("boundary", "--theta", "abc"), "--theta"),
    (("chartz",), "invalid choice"),
]


@pytest.mark.parametrize("args,needle", BAD)
def test_bad_input_exits_2_with_one_line(args, needle):
    proc = run_cli(*args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sdfric: error: ") and needle in lines[0]
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("text,needle", [
    ("disk: [1, 2\n", "not valid YAML"),
    ("disk:\n  inertia: -1\n  viscous_damping: 1e-4\n  coulomb_friction: 0\n", "inertia"),
    ("disk:\n  inertia: .nan\n  viscous_damping: 1e-4\n  coulomb_friction: 0\n", "inertia"),
    ("disk:\n  inertia: 1e-4\n  viscous_damping: 1e-4\n  coulomb_friction: 0\npoints:\n  A: {sample_period: 0, kp: 1}\n",
     "points.A.sample_period"),
    ("disk:\n  inertia: 1e-4\n  viscous_damping: 1e-4\n  coulomb_friction: 0\nfoo: 1\n", "foo"),
    ("- 1\n- 2\n", "mapping"),
    ("disk:\n  inertia: heavy\n  viscous_damping: 1e-4\n  coulomb_friction: 0\n", "inertia"),
])
def test_malformed_config_exits_2(tmp_path, text, needle):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    proc = run_cli("points", "--config", str(cfg))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr


def test_ros_params_file_is_a_config(tmp_path, capsys):
    cfg = tmp_path / "rig.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    inertia: 7.58e-5\n    viscous_damping: 1.0e-4\n"
                   "    coulomb_friction: 1.05e-2\n    initial_position: 0.4\n    sample_period: 0.004\n"
                   "    kp: 0.285\n")
    assert main(["points", "--config", str(cfg), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 1 and rows[0]["name"] == "rig" and rows[0]["envelope"] == "concave"


def test_unwritable_csv_is_a_clear_error(tmp_path):
    proc = run_cli("simulate", "--point", "A", "--csv", str(tmp_path / "no" / "such" / "dir.csv"))
    assert proc.returncode == 2 and "--csv" in proc.stderr and "Traceback" not in proc.stderr
