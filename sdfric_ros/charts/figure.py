"""Figures on the Agg canvas: the object-oriented matplotlib API only (pyplot is never imported).

Nothing needs a display and nothing global is changed.  Every chart and history
module draws on a :func:`new_figure` and writes it with :func:`save_figure`.

Examples
--------
>>> new_figure(640, 480).get_size_inches().tolist()
[6.4, 4.8]
>>> figure_bytes(new_figure(200, 100))[:4]
b'\\x89PNG'
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from sdfric_ros.core import files
from sdfric_ros.core.errors import ConfigError

__all__ = ["FORMATS", "PLOT_FORMATS", "DPI", "YELLOW", "GREEN", "GREY", "RED", "BLUE", "new_figure", "check_output",
           "save_figure", "figure_bytes", "cell_edges", "geometric"]

FORMATS = (".png", ".svg")
#: What a history plot may also be written as.
PLOT_FORMATS = (".png", ".svg", ".pdf")
#: Pixels per inch of every figure: a W x H pixel request is a (W/DPI, H/DPI) inch figure.
DPI = 100

# colours close to the paper's: yellow stable region, green Coulomb extension, grey/red hatching
YELLOW = "#ffe27a"
GREEN = "#2ca02c"
GREY = "0.35"
RED = "#d62728"
BLUE = "#1f77b4"


def new_figure(width: int = 1000, height: int = 700) -> Figure:
    """A ``width`` x ``height`` pixel figure on the Agg canvas (no display, no pyplot)."""
    fig = Figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    FigureCanvasAgg(fig)
    return fig


def check_output(path: str | Path, option: str = "--out", formats: tuple[str, ...] | None = FORMATS) -> Path:
    """:func:`sdfric_ros.core.files.check_output` with the figure formats by default."""
    return files.check_output(path, option, formats)


def save_figure(fig: Figure, path: str | Path, option: str = "--out", formats: tuple[str, ...] = FORMATS) -> Path:
    """Write ``fig`` as PNG or SVG (by the extension) at its own pixel size; errors name the option and path."""
    path = check_output(path, option, formats)
    try:
        fig.savefig(path, dpi=DPI, format=path.suffix.lower()[1:], metadata=_metadata(path.suffix.lower()[1:]))
    except OSError as exc:
        raise ConfigError(f"{option} {str(path)!r} cannot be written: {exc.strerror or exc}") from None
    return path


def _metadata(fmt: str) -> dict:
    # reproducible files: no creation date in the PNG/SVG
    return {"Software": "sdfric_ros"} if fmt == "png" else {"Date": None}


def figure_bytes(fig: Figure, fmt: str = "png") -> bytes:
    """The figure encoded as PNG or SVG in memory (the report embeds these)."""
    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format=fmt, metadata=_metadata(fmt))
    return buf.getvalue()


def geometric(values: np.ndarray) -> bool:
    """A log-spaced axis (equal ratios, all positive, three points at least): drawn on a log scale."""
    values = np.asarray(values, dtype=float)
    if values.size < 3 or np.any(values <= 0.0):
        return False
    ratios = values[1:] / values[:-1]
    steps = np.diff(values)
    return bool(np.ptp(ratios) <= 1e-9 * ratios.mean() and np.ptp(steps) > 1e-6 * abs(steps.mean()))


def cell_edges(centres: np.ndarray) -> np.ndarray:
    """The edges of the cells around grid values (for ``pcolormesh``): half a step either side on an evenly
    spaced axis, geometric midpoints on a log-spaced one, arithmetic midpoints otherwise.

    >>> cell_edges(np.array([1.0, 2.0, 3.0])).tolist(), cell_edges(np.array([1.0, 10.0, 100.0])).round(3).tolist()
    ([0.5, 1.5, 2.5, 3.5], [0.316, 3.162, 31.623, 316.228])
    """
    centres = np.asarray(centres, dtype=float)
    if centres.size < 2:
        return np.array([centres[0] * 0.9, centres[0] * 1.1]) if centres[0] else np.array([-0.5, 0.5])
    steps = np.diff(centres)
    if np.ptp(steps) <= 1e-9 * abs(steps.mean()):
        step = centres[1] - centres[0]
        return np.concatenate([centres - step / 2, centres[-1:] + step / 2])
    log = geometric(centres)
    v = np.log(centres) if log else centres
    mid = (v[1:] + v[:-1]) / 2
    edges = np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])
    return np.exp(edges) if log else edges
