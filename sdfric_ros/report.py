"""``sdfric report``: one Markdown page and one self-contained HTML page (images embedded as base64).

Contents: the configuration, the point table (the analytic verdicts and the
exact simulation's outcome side by side, from :func:`sdfric_ros.analysis.analyse_point`
-- the same rows as ``sdfric points``), every chart kind, the agreement of the
simulated chart with the analytic limits, and the time histories of the points
(Fig. 5 / Fig. 6 style, three points per figure).  The Markdown page links the
PNG files written next to it; the HTML page needs nothing else.
"""

from __future__ import annotations

import base64
import html
import time
from pathlib import Path
from typing import Callable

from sdfric_ros.analysis import analyse_point
from sdfric_ros.config import Config, ConfigError

#: Point-table columns: (key, heading).
TABLE = (("name", "point"), ("tau", "τ [s]"), ("kp", "kp [N m/rad]"), ("theta", "θ"), ("p", "p"),
         ("rho", "ρ"), ("region", "multipliers"), ("frictionless_stable", "frictionless"),
         ("df_stable", "describing fn."), ("coulomb_stable", "Eq. 24"), ("x0_cr", "x0_cr [rad]"),
         ("kp_cr", "kp_cr [N m/rad]"), ("outcome", "simulated"), ("t_rest", "t_rest [s]"),
         ("envelope", "envelope"), ("r", "r"), ("c", "c [rad]"))


def _fmt(value: object, key: str = "") -> str:
    if key == "rho" and isinstance(value, float):
        return f"{value:.6f}"  # rho - 1 is ~1e-3 here: four significant digits would print 1
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "stable" if value else "unstable"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def point_rows(config: Config) -> list[dict]:
    """``analyse_point`` for every point of the config (the ``sdfric points --json`` objects)."""
    return [analyse_point(config, p) for p in config.points.values()]


def markdown_table(rows: list[dict]) -> str:
    """The point table as a GitHub Markdown table."""
    head = "| " + " | ".join(h for _, h in TABLE) + " |"
    rule = "|" + "---|" * len(TABLE)
    body = ["| " + " | ".join(_fmt(r.get(k), k) for k, _ in TABLE) + " |" for r in rows]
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
            cells.append(f"<td{cls}>{html.escape(_fmt(v, k))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _groups(names: list[str], size: int = 3) -> list[list[str]]:
    return [names[i:i + size] for i in range(0, len(names), size)]


def write_report(config: Config, out: Path, *, grid: int = 200, duration: float = 3.0,
                 sigma_over_x0: float = 1.0, progress: Callable[[float], None] | None = None
                 ) -> tuple[Path, Path]:
    """Write ``report.md`` (+ PNG files) and ``report.html`` (self-contained) into ``out``; return both paths."""
    from sdfric_ros import plots

    out = Path(out)
    stages = 6 + len(_groups(list(config.points)))
    done = [0]

    def step(label: str) -> None:
        done[0] += 1
        if progress is not None:
            if hasattr(progress, "stage"):
                progress.stage(f"report: {label}")
            progress(done[0] / stages)

    def sub_progress(fraction: float) -> None:  # the simulated chart's own progress inside its stage
        if progress is not None:
            progress((done[0] + fraction) / stages)

    rows = point_rows(config)
    step("point table")
    figures: list[tuple[str, str, str, list[str]]] = []  # (file, title, caption, notes)

    def add(fig, name: str, title: str, caption: str, notes: list[str] | None = None) -> None:
        png = out / f"{name}.png"
        plots.save_figure(fig, png)
        figures.append((png.name, title, caption, notes or []))

    ch = plots.chart_dimensionless(None)
    add(ch.figure, "fig1_dimensionless_frictionless", "Fig. 1 – stability chart neglecting dry friction",
        "(θ, p) plane: stable region (yellow), real positive multipliers (grey hatching), real negative "
        "multipliers inside the stable region (red hatching, the flip side).")
    step("Fig. 1")
    ch = plots.chart_dimensionless(sigma_over_x0)
    add(ch.figure, "fig3_dimensionless_friction", f"Fig. 3 – with dry friction, σ/x0 = {sigma_over_x0:g}",
        "Fig. 1 plus the region Eq. 24 adds (green hatching): stable by Coulomb friction for this σ/x0.")
    step("Fig. 3")
    ch = plots.chart_dimensional(config)
    add(ch.figure, "fig4_dimensional", "Fig. 4 – (τ, kp) stability chart of this disk",
        "Frictionless (yellow), Eq. 24 (green) and describing-function (grey hatching) stable regions; "
        "the config's points marked.")
    step("Fig. 4")
    ch = plots.chart_simulated(config, grid=grid, duration=duration, progress=sub_progress)
    add(ch.figure, "simulated_chart", f"Brute force – exact simulation on a {grid} × {grid} grid",
        f"Every cell simulated exactly for {duration:g} s from the config's x0 (batch simulator): rest, "
        "growing or undecided, with the analytic limits overlaid.", ch.notes)
    step("simulated chart")
    names = list(config.points)
    for group in _groups(names):
        fig = plots.figure_histories(config, group)
        label = "".join(group)
        paper = {"ABC": "Fig. 5", "DEF": "Fig. 6"}.get(label, "time histories")
        add(fig, f"histories_{label}", f"{paper} – time histories at {', '.join(group)}",
            "Blue: exact simulation with Coulomb friction; green: the effective-viscous-damping model "
            "(describing function); grey band: the stick band ±Δ = ±fC/kp; red: half-cycle amplitudes "
            "and the fitted envelope A_{k+1} = r A_k − c with its class.")
        step(f"histories {label}")

    d = config.disk
    summary = (f"Configuration `{config.source}`: m = {d.inertia:g} kg m², b = {d.viscous_damping:g} N m s, "
               f"fC = {d.coulomb_friction:g} N m, x0 = {config.initial.position:g} rad, "
               f"v0 = {config.initial.velocity:g} rad/s, setpoint {config.setpoint:g} rad, "
               f"describing-function V = {config.velocity_amplitude}, point runs {config.duration:g} s.")
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())

    md = ["# sdfric report", "", f"Generated {stamp} by `sdfric report`.", "", summary, "",
          "## Points: analytic verdicts and exact simulation", "",
          "Analytic columns: frictionless (|z| < 1 with viscous damping only), describing function "
          "(effective damping b + 4fC/(πV)), Eq. 24 (for the config's x0); *simulated*: the exact "
          "stick-slip simulation of the config's run, with the envelope class of its half-cycle amplitudes.",
          "", markdown_table(rows) if rows else "*(no points in this configuration)*", ""]
    for file, title, caption, notes in figures:
        md += [f"## {title}", "", caption, ""]
        md += [f"- {n}" for n in notes]
        md += ["" if notes else "", f"![{title}]({file})", ""]
    md_path = out / "report.md"
    _write(md_path, "\n".join(md))

    parts = [f"<h1>sdfric report</h1><p class='meta'>Generated {html.escape(stamp)} by <code>sdfric report</code>.</p>",
             f"<p>{html.escape(summary)}</p>", "<h2>Points: analytic verdicts and exact simulation</h2>",
             "<p>Analytic columns: frictionless (|z| &lt; 1 with viscous damping only), describing function "
             "(effective damping b + 4f<sub>C</sub>/(πV)), Eq. 24 (for the config's x0); <em>simulated</em>: "
             "the exact stick-slip simulation of the config's run and the envelope class.</p>",
             html_table(rows) if rows else "<p>(no points in this configuration)</p>"]
    for file, title, caption, notes in figures:
        data = base64.b64encode((out / file).read_bytes()).decode("ascii")
        parts.append(f"<h2>{html.escape(title)}</h2><p>{html.escape(caption)}</p>")
        if notes:
            parts.append("<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in notes) + "</ul>")
        parts.append(f"<img alt='{html.escape(title)}' src='data:image/png;base64,{data}'>")
    page = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>sdfric report</title><style>"
            "body{font-family:sans-serif;max-width:1450px;margin:2em auto;padding:0 1em;color:#222}"
            "table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #bbb;padding:3px 6px;"
            "text-align:right}th{background:#eee}td.ok{background:#dff0d8}td.bad{background:#f8d7da}"
            "img{max-width:100%;border:1px solid #ddd}.meta{color:#666}</style></head><body>"
            + "\n".join(parts) + "</body></html>\n")
    html_path = out / "report.html"
    _write(html_path, page)
    return md_path, html_path


def _write(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"--out {str(path.parent)!r}: {path.name} cannot be written: {exc.strerror or exc}") from None
