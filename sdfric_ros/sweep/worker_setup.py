"""Preloaded into the workers of the embedded LocalCluster (``preload``): a Ctrl-C is for the client.

A terminal sends SIGINT to its whole foreground process group, so the worker
processes of ``sdfric sweep`` get it too, and each would print a KeyboardInterrupt
traceback from its event loop.  The client closes the cluster on a Ctrl-C (the
finished blocks stay written), so its workers ignore SIGINT: those started with
the cluster inherit the ignored signal from the client (``engine.connect``), a
worker restarted later ignores it from here on.
"""

from __future__ import annotations

import signal
import threading

__all__ = ["dask_setup"]


def dask_setup(worker: object) -> None:
    """Ignore SIGINT in this worker process (its main thread runs the worker's event loop)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
