"""SIGINT/SIGTERM as a stop request: a flag set by the handler, polled by the spin loop (no rclpy here).

The handler is installed first thing in every executable (:mod:`sdfric_ros.ros.entry`), before rclpy and
the node modules are imported, so a Ctrl-C during the second of start-up is a clean stop too.  The
handler never raises: an exception raised inside whatever callback is running would be caught and logged
by the executor, and the signal lost.
"""

from __future__ import annotations

import signal
import threading

__all__ = ["StopRequest", "STOP"]


class StopRequest:
    """SIGINT/SIGTERM set a flag; the spin loop (or a process body) polls it.  Nothing is raised."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.signals = 0
        #: True once a stop was requested: a plain attribute, for loops that test it per callback
        self.requested = False

    def install(self) -> None:
        """Handle SIGINT and SIGTERM from now on (main thread only)."""
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    @staticmethod
    def ignore() -> None:
        """Ignore further SIGINT/SIGTERM (while shutting down)."""
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)

    def _on_signal(self, signum: int, frame: object) -> None:
        self.signals += 1
        self.set()

    def set(self) -> None:
        self.requested = True
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float) -> bool:
        """Sleep up to ``timeout`` seconds; True as soon as a stop was requested."""
        return self._event.wait(timeout)


#: The process's stop request (one per process: signals are process-wide).
STOP = StopRequest()
