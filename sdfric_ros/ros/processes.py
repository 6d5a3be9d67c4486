"""The node processes of the harness: start one, stop it with a signal and time its exit, load the CPU.

:class:`Proc` is a started process whose output goes to a file; :meth:`Proc.terminate` sends a signal and
times both the process's own end (:func:`leader_exited`) and its disappearance (a pidfd).  No rclpy here.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Proc", "EXIT_POLL", "leader_exited", "rss_bytes", "cpu_seconds", "CpuLoad", "start"]


@dataclass
class Proc:
    """A started node process; its output goes to files (no pipe can fill up)."""

    name: str
    popen: subprocess.Popen
    log: Path
    exit_seconds: float = 0.0  # of the last terminate(): from the signal to the process's own end (see there)

    def output(self) -> str:
        try:
            return self.log.read_text(errors="replace")
        except OSError:
            return ""

    def terminate(self, sig: int = signal.SIGTERM, timeout: float = 5.0) -> float:
        """Send ``sig``; return the seconds until the process was gone (kill after ``timeout``).

        The end is seen through a pidfd (``Popen.wait`` sleeps up to 50 ms between polls); on the way,
        :attr:`exit_seconds` records when the process's own code had ended (:func:`leader_exited`).
        """
        self.exit_seconds = 0.0
        if self.popen.poll() is not None:
            return 0.0
        try:
            pidfd = os.pidfd_open(self.popen.pid)
        except OSError:  # no pidfd (an old kernel): Popen.poll every EXIT_POLL
            pidfd = None
        t0 = time.monotonic()
        self.popen.send_signal(sig)
        exit_seconds, gone = None, False
        poller = select.poll()
        if pidfd is not None:
            poller.register(pidfd, select.POLLIN)
        while not gone and time.monotonic() < t0 + timeout:
            gone = bool(poller.poll(EXIT_POLL * 1000.0)) if pidfd is not None else self.popen.poll() is not None
            if exit_seconds is None and not gone and leader_exited(self.popen.pid):
                exit_seconds = time.monotonic() - t0
        seconds = time.monotonic() - t0
        if pidfd is not None:
            os.close(pidfd)
        if not gone:
            self.popen.kill()
        self.popen.wait()
        self.exit_seconds = seconds if exit_seconds is None else exit_seconds
        return seconds


#: How often [s] :meth:`Proc.terminate` looks whether the process's main thread has ended yet.
EXIT_POLL = 0.005


def leader_exited(pid: int) -> bool:
    """Whether the main thread of a live process has ended (a zombie while the kernel finishes the exit).

    Traced under load: in 7 of 458 realtime controller stops the last thread of the node sat 0.5-2 s in
    uninterruptible sleep in the kernel's address-space teardown (a lock wait in ``unlink_anon_vmas`` or
    ``unlink_file_vma_batch_process``), its main thread long a zombie and its code done.
    """
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
    except OSError:
        return True
    state = stat[stat.rindex(b")") + 2:stat.rindex(b")") + 3]
    return state in (b"Z", b"X")


def rss_bytes(pid: int) -> int | None:
    """The resident set size of a live process [bytes] (Linux ``/proc``), None once it is gone."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def cpu_seconds(pid: int) -> float | None:
    """The CPU time a live process has used, user + system [s] (Linux ``/proc``), None once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()  # after the command name, which may hold spaces
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class CpuLoad:
    """``n`` busy processes competing for the cores while the context is open (tests and benchmarks)."""

    def __init__(self, n: int = 2) -> None:
        self.n = n
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> "CpuLoad":
        self.procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(self.n)]
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            p.kill()
            p.wait()


def start(name: str, argv: list[str], env: dict, log_dir: Path) -> Proc:
    """Start one process; stdout and stderr go to ``<log_dir>/<name>.log``."""
    Path(log_dir).mkdir(parents=True, exist_ok=True)
    log = Path(log_dir) / f"{name}.log"
    fh = open(log, "wb")
    popen = subprocess.Popen(argv, env=env, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    fh.close()
    return Proc(name, popen, log)
