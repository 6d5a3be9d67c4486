"""``sdfric report``: one Markdown page and one self-contained HTML page (images embedded as base64).

Contents: the configuration, the point table (the analytic verdicts and the
exact simulation's outcome side by side, from :func:`sdfric_ros.core.point_analysis.analyse_point`
-- the same rows as ``sdfric points``), every chart kind, the agreement of the
simulated chart with the analytic limits, and the time histories of the points
(Fig. 5 / Fig. 6 style, three points per figure).  The Markdown page links the
PNG files written next to it; the HTML page needs nothing else.
"""

from __future__ import annotations

import base64
import html
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from sdfric_ros.charts.figure import save_figure
from sdfric_ros.charts.histories import figure_histories
from sdfric_ros.charts.stability import chart_dimensional, chart_dimensionless, chart_simulated
from sdfric_ros.core.config import Config
from sdfric_ros.core.errors import ConfigError
from sdfric_ros.core.formatting import format_value
from sdfric_ros.core.point_analysis import analyse_point

__all__ = ["TABLE", "cell_text", "point_rows", "markdown_table", "html_table", "write_report"]

#: Point-table columns: (key, heading).
TABLE = (("name", "point"), ("tau", "τ [s]"), ("kp", "kp [N m/rad]"), ("theta", "θ"), ("p", "p"),
         ("rho", "ρ"), ("region", "multipliers"), ("frictionless_stable", "frictionless"),
         ("df_stable", "describing fn."), ("coulomb_stable", "Eq. 24"), ("x0_cr", "x0_cr [rad]"),
         ("kp_cr", "kp_cr [N m/rad]"), ("outcome", "simulated"), ("t_rest", "t_rest [s]"),
         ("envelope", "envelope"), ("r", "r"), ("c", "c [rad]"))


def cell_text(value: object, key: str = "") -> str:
    """A table cell: verdicts as stable/unstable, rho to six decimals (rho - 1 is ~1e-3 here)."""
    return format_value(value, none="–", true="stable", false="unstable", fixed=6 if key == "rho" else None)


def point_rows(config: Config) -> list[dict]:
    """``analyse_point`` for every point of the config (the ``sdfric points --json`` objects)."""
    return [analyse_point(config, p) for p in config.points.values()]


def markdown_table(rows: list[dict]) -> str:
    """The point table as a GitHub Markdown table."""
    head = "| " + " | ".join(h for _, h in TABLE) + " |"
    rule = "|" + "---|" * len(TABLE)
    body = ["| " + " | ".join(cell_text(r.get(k), k) for k, _ in TABLE) + " |" for r in rows]
    return "\n".join([head, rule, *body])


def html_table(rows: list[dict]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for _, h in TABLE)
    body = []
    for r in rows:
        cells = []
        for k, _ in TABLE:
            v = r.get(k)
            cls = ""
            if isinstance(v, bool):
                cls = ' class="ok"' if v else ' class="bad"'
            elif k == "outcome":
                cls = ' class="ok"' if v == "rest" else ' class="bad"' if v == "growing" else ""
            cells.append(f"<td{cls}>{html.escape(cell_text(v, k))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _groups(names: list[str], size: int = 3) -> list[list[str]]:
    return [names[i:i + size] for i in range(0, len(names), size)]


@dataclass
class _Figure:
    file: str
    title: str
    caption: str
    notes: list[str] = field(default_factory=list)


class _Stages:
    """The report's progress: one stage per figure; the simulated chart reports inside its stage."""

    def __init__(self, total: int, progress: Callable[[float], None] | None) -> None:
        self.total, self.done, self.progress = total, 0, progress

    def step(self, label: str) -> None:
        self.done += 1
        if self.progress is not None:
            if hasattr(self.progress, "stage"):
                self.progress.stage(f"report: {label}")
            self.progress(self.done / self.total)

    def within(self, fraction: float) -> None:
        if self.progress is not None:
            self.progress((self.done + fraction) / self.total)


def _draw_figures(config: Config, out: Path, stages: _Stages, *, grid: int, duration: float,
                  sigma_over_x0: float) -> list[_Figure]:
    """Every chart and history of the report as PNG files in ``out``."""
    figures: list[_Figure] = []

    def add(fig, name: str, title: str, caption: str, notes: list[str] | None = None) -> None:
        png = out / f"{name}.png"
        save_figure(fig, png)
        figures.append(_Figure(png.name, title, caption, notes or []))
        stages.step(title.split(" –")[0])

    add(chart_dimensionless(None).figure, "fig1_dimensionless_frictionless",
        "Fig. 1 – stability chart neglecting dry friction",
        "(θ, p) plane: stable region (yellow), real positive multipliers (grey hatching), real negative "
        "multipliers inside the stable region (red hatching, the flip side).")
    add(chart_dimensionless(sigma_over_x0).figure, "fig3_dimensionless_friction",
        f"Fig. 3 – with dry friction, σ/x0 = {sigma_over_x0:g}",
        "Fig. 1 plus the region Eq. 24 adds (green hatching): stable by Coulomb friction for this σ/x0.")
    add(chart_dimensional(config).figure, "fig4_dimensional", "Fig. 4 – (τ, kp) stability chart of this disk",
        "Frictionless (yellow), Eq. 24 (green) and describing-function (grey hatching) stable regions; "
        "the config's points marked.")
    ch = chart_simulated(config, grid=grid, duration=duration, progress=stages.within)
    add(ch.figure, "simulated_chart", f"Brute force – exact simulation on a {grid} × {grid} grid",
        f"Every cell simulated exactly for {duration:g} s from the config's x0 (batch simulator): rest, "
        "growing or undecided, with the analytic limits overlaid.", ch.notes)
    for group in _groups(list(config.points)):
        label = "".join(group)
        paper = {"ABC": "Fig. 5", "DEF": "Fig. 6"}.get(label, "time histories")
        add(figure_histories(config, group), f"histories_{label}",
            f"{paper} – time histories at {', '.join(group)}",
            "Blue: exact simulation with Coulomb friction; green: the effective-viscous-damping model "
            "(describing function); grey band: the stick band ±Δ = ±fC/kp; red: half-cycle amplitudes "
            "and the fitted envelope A_{k+1} = r A_k − c with its class.")
    return figures


def _summary(config: Config) -> str:
    d = config.disk
    return (f"Configuration `{config.source}`: m = {d.inertia:g} kg m², b = {d.viscous_damping:g} N m s, "
            f"fC = {d.coulomb_friction:g} N m, x0 = {config.initial.position:g} rad, "
            f"v0 = {config.initial.velocity:g} rad/s, setpoint {config.setpoint:g} rad, "
            f"describing-function V = {config.velocity_amplitude}, point runs {config.duration:g} s.")


def _markdown(summary: str, stamp: str, rows: list[dict], figures: list[_Figure]) -> str:
    md = ["# sdfric report", "", f"Generated {stamp} by `sdfric report`.", "", summary, "",
          "## Points: analytic verdicts and exact simulation", "",
          "Analytic columns: frictionless (|z| < 1 with viscous damping only), describing function "
          "(effective damping b + 4fC/(πV)), Eq. 24 (for the config's x0); *simulated*: the exact "
          "stick-slip simulation of the config's run, with the envelope class of its half-cycle amplitudes.",
          "", markdown_table(rows) if rows else "*(no points in this configuration)*", ""]
    for f in figures:
        md += [f"## {f.title}", "", f.caption, ""]
        md += [f"- {n}" for n in f.notes]
        md += ["" if f.notes else "", f"![{f.title}]({f.file})", ""]
    return "\n".join(md)


def _html(summary: str, stamp: str, rows: list[dict], figures: list[_Figure], out: Path) -> str:
    parts = [f"<h1>sdfric report</h1><p class='meta'>Generated {html.escape(stamp)} by <code>sdfric report</code>.</p>",
             f"<p>{html.escape(summary)}</p>", "<h2>Points: analytic verdicts and exact simulation</h2>",
             "<p>Analytic columns: frictionless (|z| &lt; 1 with viscous damping only), describing function "
             "(effective damping b + 4f<sub>C</sub>/(πV)), Eq. 24 (for the config's x0); <em>simulated</em>: "
             "the exact stick-slip simulation of the config's run and the envelope class.</p>",
             html_table(rows) if rows else "<p>(no points in this configuration)</p>"]
    for f in figures:
        data = base64.b64encode((out / f.file).read_bytes()).decode("ascii")
        parts.append(f"<h2>{html.escape(f.title)}</h2><p>{html.escape(f.caption)}</p>")
        if f.notes:
            parts.append("<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in f.notes) + "</ul>")
        parts.append(f"<img alt='{html.escape(f.title)}' src='data:image/png;base64,{data}'>")
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>sdfric report</title><style>"
            "body{font-family:sans-serif;max-width:1450px;margin:2em auto;padding:0 1em;color:#222}"
            "table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #bbb;padding:3px 6px;"
            "text-align:right}th{background:#eee}td.ok{background:#dff0d8}td.bad{background:#f8d7da}"
            "img{max-width:100%;border:1px solid #ddd}.meta{color:#666}</style></head><body>"
            + "\n".join(parts) + "</body></html>\n")


def write_report(config: Config, out: Path, *, grid: int = 200, duration: float = 3.0,
                 sigma_over_x0: float = 1.0, progress: Callable[[float], None] | None = None
                 ) -> tuple[Path, Path]:
    """Write ``report.md`` (+ PNG files) and ``report.html`` (self-contained) into ``out``; return both paths."""
    out = Path(out)
    stages = _Stages(6 + len(_groups(list(config.points))), progress)
    rows = point_rows(config)
    stages.step("point table")
    figures = _draw_figures(config, out, stages, grid=grid, duration=duration, sigma_over_x0=sigma_over_x0)
    summary = _summary(config)
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    md_path, html_path = out / "report.md", out / "report.html"
    _write(md_path, _markdown(summary, stamp, rows, figures))
    _write(html_path, _html(summary, stamp, rows, figures, out))
    return md_path, html_path


def _write(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"--out {str(path.parent)!r}: {path.name} cannot be written: {exc.strerror or exc}") from None
