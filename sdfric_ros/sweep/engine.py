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
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from sdfric_ros.sweep import store
from sdfric_ros.sweep.blocks import BlockPlan, compute_block, plan_blocks
from sdfric_ros.sweep.spec import SpecError, SweepSpec

__all__ = ["SweepReport", "run_sweep", "run_block", "run_in_process", "connect"]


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
    """A ``distributed.Client`` (and the LocalCluster it owns, or None) for ``scheduler`` / ``workers``."""
    from distributed import Client, LocalCluster
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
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
    from distributed import as_completed
    path = str(Path(path).absolute())
    plan, todo = _unfinished(spec, path)
    t0 = time.perf_counter()
    if not todo:
        return SweepReport(plan.n_blocks, plan.n_blocks, 0, 0.0, 0, plan.chunks)
    client, cluster = connect(scheduler, workers)
    startup = time.perf_counter() - t0
    try:
        n_workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        spec_f, plan_f = client.scatter([spec, plan], broadcast=True)
        futures = [client.submit(run_block, spec_f, plan_f, b, path, key=f"sdfric-block-{spec.digest()}-{b}",
                                 pure=False, retries=2) for b in todo]
        work = 0.0
        for k, future in enumerate(as_completed(futures)):
            work += future.result()[1]
            if progress is not None:
                progress((k + 1) / len(todo))
        seconds = time.perf_counter() - t0
        peaks = tuple(sorted(client.run(_peak_rss).values()))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return SweepReport(plan.n_blocks, plan.n_blocks - len(todo), len(todo), seconds, n_workers, plan.chunks, work,
                       peaks, startup)
