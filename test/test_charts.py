"""Charts, CSV boundaries, the simulated chart against Eq. 24 and the describing function, report, CLI errors."""

from __future__ import annotations

import io
import math
import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sdfric_ros.charts import KINDS, curves, figure, histories
from sdfric_ros.charts import stability as charts
from sdfric_ros.core import stability
from sdfric_ros.core.batch import GROWING, REST, UNDECIDED
from sdfric_ros.cli.main import main
from sdfric_ros.core.config import load_config
from sdfric_ros.core.progress import Progress, progress_wanted

CONFIG = load_config()


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def svg_size_px(path: Path) -> tuple[float, float]:
    head = path.read_text()[:2000]
    w = re.search(r'<svg[^>]*\swidth="([\d.]+)pt"', head, re.S)
    h = re.search(r'<svg[^>]*\sheight="([\d.]+)pt"', head, re.S)
    assert w and h, head[:300]
    return float(w.group(1)) * figure.DPI / 72.0, float(h.group(1)) * figure.DPI / 72.0


# --- every kind, PNG and SVG, requested size --------------------------------------------------

def colour_fraction(png: Path, colour: str) -> float:
    """Fraction of the image's pixels within 1/255 of ``colour`` (what was drawn, not how many bytes)."""
    from matplotlib.colors import to_rgb
    from matplotlib.image import imread
    rgb = imread(str(png))[..., :3]
    return float(np.mean(np.all(np.abs(rgb - np.array(to_rgb(colour))) <= 1.5 / 255, axis=-1)))


#: The fill each chart kind must show: the stable region, or the simulated rest and growing cells.
FILLS = {"dimensionless-frictionless": [figure.YELLOW], "dimensionless-friction": [figure.YELLOW],
         "dimensional": [figure.YELLOW], "simulated": [charts.SIM_COLOURS["rest"], charts.SIM_COLOURS["growing"]],
         "delay": [figure.YELLOW], "basin": [charts.SIM_COLOURS["rest"], charts.SIM_COLOURS["growing"]],
         "robust": ["#006837", "#a50026"]}  # RdYlGn at P(rest) = 1 and 0


def _robust_store(tmp_path: Path) -> Path:
    from sdfric_ros.sweep import spec_from_mapping
    from sdfric_ros.sweep.engine import run_in_process
    spec = spec_from_mapping({"point": "A", "duration": 2.0, "draws": 4, "axes": {
        "sample_period": {"log": [4e-4, 3e-3], "n": 8}, "kp": {"linear": [0.05, 1.2], "n": 8}},
        "random": {"coulomb_friction": {"normal": {"rel_std": 0.2}}}})
    run_in_process(spec, tmp_path / "robust.zarr")
    return tmp_path / "robust.zarr"


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_writes_png_and_svg_of_the_requested_size(kind: str, tmp_path: Path, capsys) -> None:
    extra = {"simulated": ["--grid", "12", "--duration", "2"], "delay": ["--duration", "0.5"],
             "basin": ["--tau", "2e-3", "--kp", "0.5", "--grid", "12", "--duration", "2"]}.get(kind, [])
    if kind == "robust":
        extra = ["--from", str(_robust_store(tmp_path))]
    png, svg = tmp_path / "c.png", tmp_path / "c.svg"
    assert main(["chart", "--kind", kind, "--out", str(png), "--width", "640", "--height", "480", *extra]) == 0
    assert main(["chart", "--kind", kind, "--out", str(svg), "--size", "900x500", *extra]) == 0
    assert png_size(png) == (640, 480)
    for colour in FILLS[kind]:
        assert colour_fraction(png, colour) > 0.03, colour  # a region of the plot, not a legend patch
    w, h = svg_size_px(svg)
    assert (round(w), round(h)) == (900, 500)
    text = svg.read_text()
    if kind in ("simulated", "basin", "robust"):  # the cells are rasterized into the SVG; the limits are paths
        assert "<image" in text and text.count("<path") > (20 if kind == "simulated" else 5)
    else:
        assert f"fill: {figure.YELLOW}" in text
    assert f"wrote {png}" in capsys.readouterr().out


# --- CSV columns equal the core functions ------------------------------------------------------

def test_csv_dimensionless_friction_equals_core_functions(tmp_path: Path) -> None:
    csv_path = tmp_path / "b.csv"
    assert main(["chart", "--kind", "dimensionless-friction", "--sigma-over-x0", "2", "--out",
                 str(tmp_path / "f.png"), "--csv", str(csv_path)]) == 0
    c = curves.read_curves_csv(csv_path)
    assert list(c) == ["theta", "p_max", "p_max_flip", "p_complex_low", "p_complex_high", "p_cr"]
    assert c["theta"].size == 400
    for i in range(0, 400, 7):
        th = float(c["theta"][i])
        p_max, kind = stability.p_max(th)
        assert c["p_max"][i] == p_max
        assert c["p_max_flip"][i] == (kind == "flip")
        lo, hi = stability.kappa_complex_range(th)
        assert c["p_complex_low"][i] == lo / th**2 and c["p_complex_high"][i] == hi / th**2
        p_cr = stability.p_critical(th, 2.0)
        assert (math.isnan(c["p_cr"][i]) and p_cr is None) or c["p_cr"][i] == p_cr
    assert np.isfinite(c["p_cr"]).sum() > 100 and np.isnan(c["p_cr"]).sum() > 10  # both cases covered


def test_csv_dimensional_equals_core_functions_in_si_units(tmp_path: Path) -> None:
    csv_path = tmp_path / "d.csv"
    assert main(["chart", "--kind", "dimensional", "--out", str(tmp_path / "d.png"), "--csv", str(csv_path)]) == 0
    c = curves.read_curves_csv(csv_path)
    assert list(c) == ["tau_s", "kp_frictionless_Nm_per_rad", "kp_describing_function_Nm_per_rad",
                       "kp_eq24_Nm_per_rad"]
    assert c["tau_s"][-1] == pytest.approx(5e-3)  # default range from the points: 1.25 x 4 ms
    disk = CONFIG.disk
    for i in range(0, c["tau_s"].size, 11):
        tau = float(c["tau_s"][i])
        assert c["kp_frictionless_Nm_per_rad"][i] == stability.kp_max(disk, tau)[0]
        assert c["kp_describing_function_Nm_per_rad"][i] == stability.kp_df_max(disk, tau, 32.4593)[0]
        assert c["kp_eq24_Nm_per_rad"][i] == stability.kp_critical(disk, tau, 0.4)
    # the points of Table 2 against the curves, as the paper's Fig. 4 shows them
    k = lambda key, tau: float(np.interp(tau, c["tau_s"], c[key]))  # noqa: E731
    assert stability.kp_max(disk, 0.33e-3)[0] == pytest.approx(0.6, rel=0.02)  # D: on the frictionless limit
    assert k("kp_eq24_Nm_per_rad", 1.25e-3) < 0.75 < k("kp_describing_function_Nm_per_rad", 1.25e-3)  # B
    assert k("kp_describing_function_Nm_per_rad", 4e-3) < 0.285 < k("kp_eq24_Nm_per_rad", 4e-3)  # C


# --- the brute-force chart against the analytic limits -----------------------------------------

@pytest.fixture(scope="module")
def grid40():
    tau_hi, kp_hi = curves.default_ranges(CONFIG)
    tau, kp, outcome = curves.simulate_grid(CONFIG, grid=40, duration=3.0, tau_range=(tau_hi / 50, tau_hi),
                                           kp_range=(kp_hi / 40, kp_hi))
    return tau, kp, outcome, curves.dimensional_curves(CONFIG, tau)


def test_simulated_chart_agrees_with_eq24_outside_a_1_percent_band(grid40) -> None:
    tau, kp, outcome, limits = grid40
    a = curves.agreement(tau, kp, outcome, limits["kp_eq24_Nm_per_rad"], band=curves.AGREEMENT_BAND, name="Eq. 24")
    assert curves.AGREEMENT_BAND == 0.01
    assert a.compared > 0.95 * outcome.size
    assert a.agree == a.compared, a.line()  # every cell outside +-1 % of kp_cr: rest below, growing above
    assert np.sum(outcome == REST) > 500 and np.sum(outcome == GROWING) > 500


def test_simulated_chart_disagrees_with_the_describing_function_at_small_tau(grid40) -> None:
    tau, kp, outcome, limits = grid40
    r24 = kp[:, None] / limits["kp_eq24_Nm_per_rad"][None, :]
    rdf = kp[:, None] / limits["kp_describing_function_Nm_per_rad"][None, :]
    band = curves.AGREEMENT_BAND
    # DF says stable, Eq. 24 unstable: only at small tau (the paper: not conservative there) -- and it grows
    optimistic = (r24 > 1 + band) & (rdf < 1 - band)
    assert optimistic.sum() >= 5
    assert np.all(outcome[optimistic] == GROWING)
    assert tau[optimistic.any(axis=0)].max() < 2e-3  # left of point A, where the two limits cross
    # DF says unstable, Eq. 24 stable: at large tau (point C) -- and it comes to rest
    pessimistic = (r24 < 1 - band) & (rdf > 1 + band)
    assert pessimistic.sum() >= 5 and np.all(outcome[pessimistic] == REST)
    assert tau[pessimistic.any(axis=0)].min() > 2e-3
    a = curves.agreement(tau, kp, outcome, limits["kp_describing_function_Nm_per_rad"], band=band, name="DF")
    # (cells within the band of kp_cr but not of the DF limit add a few more disagreements)
    assert a.disagree >= optimistic.sum() + pessimistic.sum()
    assert a.fraction < 0.98


def test_simulated_chart_notes_and_point_b(tmp_path: Path) -> None:
    chart = charts.chart_simulated(CONFIG, grid=10, duration=1.0, tau_max=2e-3, kp_max=1.0)
    assert chart.data["outcome"].shape == (10, 10)
    assert sum(chart.data["counts"].values()) == 100
    assert any(n.startswith("Eq. 24:") for n in chart.notes)
    from sdfric_ros.core.batch import simulate_batch
    b = CONFIG.point("B")
    res = simulate_batch(CONFIG.disk.inertia, CONFIG.disk.viscous_damping, CONFIG.disk.coulomb_friction,
                         b.sample_period, b.kp, 0.4, duration=5.0)
    assert int(res.outcome) == GROWING
    assert stability.df_stable(CONFIG.disk, CONFIG.control(b), 32.4593)  # the DF calls B stable


def test_agreement_counts_undecided_separately() -> None:
    tau, kp = np.array([1.0]), np.array([0.5, 2.0])
    a = curves.agreement(tau, kp, np.array([[UNDECIDED], [REST]]), np.array([1.0]), band=0.1, name="t")
    assert (a.compared, a.agree, a.undecided, a.disagree) == (2, 0, 1, 1)


# --- time histories, report ---------------------------------------------------------------------

def test_simulate_plot_writes_history(tmp_path: Path, capsys) -> None:
    out = tmp_path / "a.png"
    assert main(["simulate", "--point", "A", "--plot", str(out)]) == 0
    assert png_size(out) == (1400, 450)
    h = histories.history(CONFIG, CONFIG.point("A"))
    assert h.envelope.envelope == "concave" and h.nonlinear.outcome == "rest"
    assert h.effective is not None and h.effective.outcome == "undecided"  # no friction: it never sticks
    assert h.delta == pytest.approx(0.021)
    tk, ak = histories.fitted_envelope(h.envelope)
    assert ak[0] == h.envelope.amplitudes[0] and ak[1] == pytest.approx(h.envelope.r * ak[0] - h.envelope.c)


def test_report_markdown_and_self_contained_html(tmp_path: Path, capsys) -> None:
    out = tmp_path / "rep"
    assert main(["report", "--out", str(out), "--grid", "12", "--duration", "0.5"]) == 0
    md = (out / "report.md").read_text()
    page = (out / "report.html").read_text()
    for name in "ABCDEF":
        assert f"| {name} |" in md and f"<td>{name}</td>" in page
    images = re.findall(r"!\[[^]]*\]\(([^)]+)\)", md)
    assert len(images) == 6 and all((out / f).is_file() for f in images)
    srcs = re.findall(r"<img[^>]*src='([^']+)'", page)
    assert len(srcs) == 6 and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "Fig. 5" in md and "Fig. 6" in md and "Eq. 24:" in md
    # the table's verdicts are analyse_point's
    from sdfric_ros.core.point_analysis import analyse_point
    row_b = analyse_point(CONFIG, CONFIG.point("B"))
    assert row_b["outcome"] == "growing" and row_b["df_stable"] is True
    line_b = next(line for line in md.splitlines() if line.startswith("| B |"))
    assert "growing" in line_b


# --- errors: one line, exit 2 -------------------------------------------------------------------

@pytest.mark.parametrize("argv, needle", [
    (["chart", "--kind", "fig9"], "--kind"),
    (["chart", "--kind", "dimensional", "--out", "missing-dir/x.png"], "--out"),
    (["chart", "--kind", "dimensional", "--out", "x.pdf"], ".png or .svg"),
    (["chart", "--kind", "simulated", "--grid", "1"], "--grid"),
    (["chart", "--kind", "simulated", "--grid", "abc"], "--grid"),
    (["chart", "--kind", "simulated", "--grid", "5000"], "--grid"),
    (["chart", "--kind", "dimensional", "--size", "20x20"], "--size"),
    (["chart", "--kind", "dimensional", "--width", "-3"], "--width"),
    (["chart", "--kind", "dimensional", "--csv", "missing-dir/c.csv"], "--csv"),
    (["simulate", "--point", "A", "--plot", "missing-dir/a.png"], "--plot 'missing-dir/a.png'"),
    (["simulate", "--point", "A", "--plot", "a.jpg"], "--plot 'a.jpg': the extension must be .png or .svg"),
    (["report", "--out", "/dev/null"], "--out"),
])
def test_bad_input_is_one_line_exit_2(argv, needle, capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sdfric: error:") and needle in err, err
    assert "Traceback" not in err


def test_out_is_a_directory(tmp_path: Path, capsys) -> None:
    assert main(["chart", "--kind", "dimensional", "--out", str(tmp_path / "d.png" / "..")]) == 2
    assert "--out" in capsys.readouterr().err


# --- progress --------------------------------------------------------------------------------------

class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_only_on_a_terminal_and_not_in_ci(monkeypatch) -> None:
    monkeypatch.delenv("CI", raising=False)
    assert not progress_wanted(io.StringIO())
    assert progress_wanted(_Tty())
    monkeypatch.setenv("CI", "true")
    assert not progress_wanted(_Tty())
    monkeypatch.delenv("CI")
    tty = _Tty()
    bar = Progress("job", stream=tty, delay=0.0)
    bar(0.25)
    bar(1.0)
    bar.close()
    text = tty.getvalue()
    assert "job [" in text and "100.0%" in text and text.endswith("\n")
    quiet = _Tty()
    slow = Progress("job", stream=quiet, delay=60.0)  # a job faster than the delay draws nothing
    slow(0.5)
    slow.close()
    assert quiet.getvalue() == ""


def test_cli_on_a_pipe_prints_no_progress(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "sdfric_ros", "chart", "--kind", "simulated", "--grid", "30",
                           "--out", str(tmp_path / "s.png")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert "cells" in proc.stdout


def test_undamped_disk_b_zero_charts_and_eq24(tmp_path: Path) -> None:
    cfg = tmp_path / "ros.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    inertia: 7.58e-5\n    viscous_damping: 0.0\n"
                   "    coulomb_friction: 1.05e-2\n    initial_position: 0.3\n    sample_period: 1.0e-3\n"
                   "    kp: 0.3\n")
    config = load_config(cfg)
    kp_cr = stability.kp_critical(config.disk, 1e-3, 0.3)  # theta = 0: the root search starts above kappa = 0
    assert kp_cr is not None and kp_cr > 0.3
    assert stability.kp_max(config.disk, 1e-3)[0] == 0.0  # no damping: never stable without friction
    chart = charts.chart_simulated(config, grid=8, duration=1.0, kp_max=2 * kp_cr)
    tau, kp, outcome = chart.data["tau"], chart.data["kp"], chart.data["outcome"]
    a = curves.agreement(tau, kp, outcome, curves.dimensional_curves(config, tau)["kp_eq24_Nm_per_rad"],
                        band=0.05, name="Eq. 24")
    assert a.compared > 30 and a.disagree == 0
    assert main(["chart", "--kind", "dimensional", "--config", str(cfg), "--out", str(tmp_path / "d.png")]) == 0


def test_delay_chart_curves_shrink_with_the_delay_and_match_eq24_without_it() -> None:
    """kp_max(tau) falls as 1/(1 + 2 delta) at small theta; the simulated kp_cr at delta = 0 is Eq. 24's."""
    from sdfric_ros.charts.curves import delay_curves
    tau = np.linspace(5e-4, 4e-3, 8)
    c = delay_curves(CONFIG, tau, (0.0, 0.5, 1.0), simulated_points=3, duration=3.0)
    k0, k5, k1 = (c[f"kp_max_delta_{r}_Nm_per_rad"] for r in ("0", "0.5", "1"))
    assert np.all(k5 < k0) and np.all(k1 < k5)
    assert np.allclose(k5 / k0, 0.5, rtol=0.01) and np.allclose(k1 / k0, 1 / 3, rtol=0.01)
    sim0, eq24 = c["kp_cr_delta_0_Nm_per_rad"], c["kp_eq24_Nm_per_rad"]
    ok = np.isfinite(sim0)
    assert ok.sum() == 3
    # a lower bound: the chart's 0.4 % tolerance, and runs near the limit still moving after 3 s count as not at rest
    assert np.allclose(sim0[ok], eq24[ok], rtol=1e-2) and np.all(sim0[ok] <= eq24[ok] * 1.001)
    assert np.all(c["kp_cr_delta_1_Nm_per_rad"][ok] < sim0[ok])
