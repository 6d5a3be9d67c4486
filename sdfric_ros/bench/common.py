"""What every benchmark shares: best-of timing, the machine line, Markdown sections of BENCHMARKS.md.

Timing on shared machines is noisy, so every benchmark reports a ratio of two
things timed in the same run (best of ``--repeat``), never an absolute target.
"""

from __future__ import annotations

import os
import platform
import re
import time
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["best_time", "machine_line", "replace_section", "package_version"]


def best_time(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """Best wall time of ``repeat`` calls and the last result."""
    best, result = float("inf"), None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def machine_line() -> str:
    """Architecture, cores, Python, numpy, date: the first words of every benchmark section."""
    return (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"numpy {np.__version__}, {time.strftime('%Y-%m-%d')}")


def replace_section(path: Path, name: str, body: str, title: str) -> None:
    """Replace (or append) the ``<!-- bench:name -->`` section of a Markdown file."""
    start, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
    block = f"{start}\n{body}\n{end}"
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    if start in text and end in text:
        text = re.sub(re.escape(start) + r".*?" + re.escape(end), lambda _m: block, text, flags=re.S)
    else:
        text = text.rstrip("\n") + f"\n\n## {title}\n\n{block}\n"
    path.write_text(text)


def package_version(distribution: str) -> str:
    """The installed version of a distribution, or '?'."""
    try:
        from importlib.metadata import version
        return version(distribution)
    except Exception:  # noqa: BLE001 -- not installed
        return "?"
