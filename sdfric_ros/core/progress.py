"""A small progress bar for long jobs: drawn on a terminal only, silent on a pipe and in CI.

The bar appears once a job has run for ``delay`` seconds (1 s by default), so
quick commands never flicker; it is drawn on stderr, and only when stderr is a
TTY and the environment variable ``CI`` is not ``true``/``1``.

Examples
--------
>>> import io
>>> bar = Progress("chart", stream=io.StringIO())   # not a TTY: disabled
>>> bar.enabled
False
>>> bar(0.5); bar.close()                           # calls are harmless no-ops
"""

from __future__ import annotations

import os
import sys
import time
from typing import TextIO


def progress_wanted(stream: TextIO | None = None) -> bool:
    """True when a progress bar should be drawn on ``stream`` (default stderr).

    Parameters
    ----------
    stream : file, optional
        The stream to draw on (None: ``sys.stderr``).

    Returns
    -------
    bool
        False where ``CI`` is ``true``, ``1`` or ``yes`` (any case), or the stream is not an open TTY.

    Examples
    --------
    >>> import io
    >>> progress_wanted(io.StringIO())
    False
    """
    stream = sys.stderr if stream is None else stream
    if os.environ.get("CI", "").strip().lower() in ("true", "1", "yes"):
        return False
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except ValueError:  # closed stream
        return False


class Progress:
    """Callable progress sink: ``bar(fraction)`` with ``0 <= fraction <= 1``; ``bar.close()`` at the end.

    Parameters
    ----------
    label : str
        Shown left of the bar.
    stream : file, optional
        Where to draw (default ``sys.stderr``).
    enabled : bool, optional
        Force on/off; by default :func:`progress_wanted`.
    delay : float
        Seconds before the bar first appears.
    width : int
        Characters of the bar itself.
    """

    def __init__(self, label: str, *, stream: TextIO | None = None, enabled: bool | None = None,
                 delay: float = 1.0, width: int = 30) -> None:
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.enabled = progress_wanted(self.stream) if enabled is None else enabled
        self.delay = delay
        self.width = width
        self._t0 = time.monotonic()
        self._drawn = False
        self._last = -1.0

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        elapsed = now - self._t0
        if elapsed < self.delay:
            return
        fraction = min(1.0, max(0.0, float(fraction)))
        if self._drawn and fraction - self._last < 0.005 and fraction < 1.0:
            return
        self._last = fraction
        filled = int(round(fraction * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {fraction * 100:5.1f}% {elapsed:6.1f} s")
        self.stream.flush()
        self._drawn = True

    def stage(self, label: str) -> None:
        """Switch the label (a new stage of the same job).

        Parameters
        ----------
        label : str
            Shown left of the bar from the next draw on.
        """
        self.label = label

    def close(self) -> None:
        """End the bar's line (only if something was drawn)."""
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
