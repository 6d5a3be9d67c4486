"""Run a sweep on Dask: an embedded LocalCluster by default, or an existing scheduler.

Each unfinished block is one task (:func:`run_block`): the worker computes it with the exact batch
simulator and writes its region of the Zarr store itself, so the client only counts acknowledgements and
the store must be reachable from every worker under the same path (a shared file system on a cluster).
A worker that dies mid-block loses nothing: Dask runs the task again elsewhere, and writing a block twice
writes the same numbers.  An interrupted sweep keeps the blocks already written; a rerun skips them.

Without ``scheduler`` a ``distributed.LocalCluster`` of ``workers`` processes (default: the cores), one
thread each, is started and stopped here.  With ``tcp://host:8786`` or a scheduler file (JSON, as written
by ``dask scheduler --scheduler-file``) the sweep runs on that cluster (``dask scheduler`` /
``dask worker``, or dask-jobqueue on Slurm; README, "Sweeps on a cluster").
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

from sdfric_ros.sweep import store
from sdfric_ros.sweep.blocks import BlockPlan, compute_block, plan_blocks
from sdfric_ros.sweep.spec import SpecError, SweepSpec

__all__ = ["SweepReport", "run_sweep", "run_block", "run_in_process", "connect"]

#: Loggers raised to CRITICAL while an interrupted sweep closes its client and cluster.
TEARDOWN_LOGGERS = ("distributed", "tornado", "asyncio")


@dataclass(frozen=True)
class SweepReport:
    """What a sweep did: blocks in all, skipped (finished before), computed now; wall seconds; workers used;
    the seconds the blocks took on their workers (compute + write); each worker's peak resident memory."""

    blocks: int
    skipped: int
    computed: int
    seconds: float
    workers: int
    chunks: tuple[int, ...]
    work_seconds: float = 0.0
    peak_rss_bytes: tuple[int, ...] = ()
    startup_seconds: float = 0.0  #: of ``seconds``: connecting (and starting an own LocalCluster)

    @property
    def overhead_share(self) -> float:
        """The share of the workers' time after start-up not spent in blocks (Dask's per-task scheduling and
        transfer, the workers' first kernel load, idle workers at the end)."""
        busy = (self.seconds - self.startup_seconds) * max(self.workers, 1)
        return max(0.0, 1.0 - self.work_seconds / busy) if busy > 0 else 0.0


def _peak_rss() -> int:
    """This process's peak resident set [bytes] (run on each worker): ``VmHWM`` of /proc/self/status on Linux.

    Not ``getrusage``'s ru_maxrss, which Linux carries over fork + exec: a worker spawned by a large process
    would report its parent's size."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import resource
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def run_block(spec: SweepSpec, plan: BlockPlan, block: int, path: str) -> tuple[int, float]:
    """One task: compute block ``block`` and write it; returns ``(block, seconds of work)``."""
    t0 = time.perf_counter()
    store.write_block(path, plan, block, compute_block(spec, plan, block))
    return block, time.perf_counter() - t0


def _unfinished(spec: SweepSpec, path: str | Path) -> tuple[BlockPlan, list[int]]:
    """The spec's blocks and those not yet in the store at ``path`` (created, or checked to hold this spec)."""
    plan = plan_blocks(spec)
    store.prepare(path, spec, plan)
    finished = store.finished_blocks(path, plan)
    return plan, [b for b in plan.blocks() if b not in finished]


def run_in_process(spec: SweepSpec, path: str | Path, progress: Callable[[float], None] | None = None
                   ) -> SweepReport:
    """The same sweep without Dask, block after block in this process (the reference the tests compare with)."""
    plan, todo = _unfinished(spec, path)
    t0 = time.perf_counter()
    work = 0.0
    for k, block in enumerate(todo):
        work += run_block(spec, plan, block, str(path))[1]
        if progress is not None:
            progress((k + 1) / len(todo))
    return SweepReport(plan.n_blocks, plan.n_blocks - len(todo), len(todo), time.perf_counter() - t0, 1, plan.chunks,
                       work, (_peak_rss(),))


def connect(scheduler: str | None, workers: int | None):
    """A ``distributed.Client`` (and the LocalCluster it owns, or None) for ``scheduler`` / ``workers``.

    The LocalCluster's workers ignore SIGINT (the client closes them on a Ctrl-C); while it starts, SIGINT
    is ignored in this process too (the workers inherit that).
    """
    from distributed import Client, LocalCluster
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        # SIGINT ignored while the workers are spawned: they inherit it, so a terminal's Ctrl-C, sent to the
        # whole process group, reaches only this process, which closes the cluster (a Ctrl-C meanwhile is
        # lost); sweep/worker_setup.py does the same in a worker restarted later.  dashboard_address=None
        # would still bind 0.0.0.0:8787 (the scheduler's HTTP routes) and warn when another cluster has it.
        # Its logs (here and in the workers) only at CRITICAL: a block's error reaches the user as the client's
        # one line, and a worker whose heartbeat races the scheduler's close on a Ctrl-C logs an ERROR with a
        # traceback (seen under load) that the teardown's silencing here cannot reach.
        with _sigint_handled_by(signal.SIG_IGN):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL,
                                   preload=["sdfric_ros.sweep.worker_setup"])
        return Client(cluster), cluster
    try:
        if scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
            client = Client(scheduler, timeout="20s")
        elif Path(scheduler).is_file():
            client = Client(scheduler_file=scheduler, timeout="20s")
        else:
            raise SpecError(f"--scheduler {scheduler!r} is neither an address (tcp://host:port) nor a scheduler file")
    except (OSError, TimeoutError) as exc:
        raise SpecError(f"--scheduler {scheduler!r} cannot be reached: {exc}") from None
    return client, None


def run_sweep(spec: SweepSpec, path: str | Path, *, scheduler: str | None = None, workers: int | None = None,
              progress: Callable[[float], None] | None = None) -> SweepReport:
    """Run every unfinished block of ``spec`` on Dask, writing the store at ``path`` as blocks finish.

    Raises
    ------
    SpecError
        ``path`` holds another sweep, or the scheduler cannot be reached.
    KeyboardInterrupt
        Passed on after the client (and an own LocalCluster) is closed; the finished blocks stay written.
    """
    path = str(Path(path).absolute())
    plan, todo = _unfinished(spec, path)
    t0 = time.perf_counter()
    if not todo:
        return SweepReport(plan.n_blocks, plan.n_blocks, 0, 0.0, 0, plan.chunks)
    with _interrupt_request() as interrupted:
        client, cluster = connect(scheduler, workers)
        startup = time.perf_counter() - t0
        levels: dict[str, int] = {}  # of the loggers silenced for an interrupted sweep's teardown
        try:
            n_workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
            spec_f, plan_f = client.scatter([spec, plan], broadcast=True)
            futures = [client.submit(run_block, spec_f, plan_f, b, path, key=f"sdfric-block-{spec.digest()}-{b}",
                                     pure=False, retries=2) for b in todo]
            work = _collect(futures, interrupted, progress)
            seconds = time.perf_counter() - t0
            peaks = tuple(sorted(client.run(_peak_rss).values()))
        except KeyboardInterrupt:
            levels = _silence(TEARDOWN_LOGGERS)  # the blocks in flight are dropped: their errors are expected
            raise
        finally:
            try:
                client.close()
                if cluster is not None:
                    cluster.close()
            finally:
                for name, level in levels.items():
                    logging.getLogger(name).setLevel(level)
    return SweepReport(plan.n_blocks, plan.n_blocks - len(todo), len(todo), seconds, n_workers, plan.chunks, work,
                       peaks, startup)


@contextmanager
def _sigint_handled_by(handler) -> Iterator[None]:
    """``handler`` (a function, or ``signal.SIG_IGN``) for SIGINT meanwhile, the one before restored after;
    nothing changes outside the main thread (signals can be handled only there)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def _interrupt_request() -> Iterator[threading.Event]:
    """SIGINT only *sets* the returned event while the sweep runs (in the main thread).

    A KeyboardInterrupt raised inside distributed's ``sync`` (a ``future.result()``, a scatter) can reach
    its loop thread before the future exists: tornado then logs a traceback ("Exception in callback ...
    sync.<locals>.cancel").  Here the interrupt is raised by the sweep's own loop instead, between
    completions, and a second Ctrl-C during the clean-up is ignored.
    """
    interrupted = threading.Event()
    with _sigint_handled_by(lambda signum, frame: interrupted.set()):
        yield interrupted


def _silence(names: tuple[str, ...]) -> dict[str, int]:
    """Raise these loggers to CRITICAL; their levels before."""
    levels = {}
    for name in names:
        logger = logging.getLogger(name)
        levels[name] = logger.level
        logger.setLevel(logging.CRITICAL)
    return levels


def _collect(futures: list, interrupted: threading.Event, progress: Callable[[float], None] | None) -> float:
    """Wait for every block; the seconds they took on their workers.  KeyboardInterrupt once ``interrupted``
    is set (checked at least every 50 ms)."""
    from distributed import as_completed
    if interrupted.is_set():
        raise KeyboardInterrupt
    done, work = 0, 0.0
    pending = as_completed(futures)
    while not pending.is_empty():
        batch = pending.next_batch(block=False)
        if not batch:
            interrupted.wait(0.05)
        if interrupted.is_set():
            raise KeyboardInterrupt
        for future in batch:
            work += future.result()[1]  # a task's error is raised here
            done += 1
            if progress is not None:
                progress(done / len(futures))
    return work
