"""Start the nodes as separate processes on an isolated ROS domain and collect what they publish.

Used by the integration tests, ``sdfric loop`` (``make demo``) and ``sdfric bench ros``.  Each node runs as
``python -m sdfric_ros.ros.entry <exe> --ros-args ...`` (what the installed executables run) with
``ROS_DOMAIN_ID`` from :func:`allocate_domain` (10..39, locked with a file so concurrent runs of this module
never share one) and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.  A :class:`Collector` node in this process
records /joint_states, /effort_controller/commands and /diagnostics; rclpy is imported only when one is made.
"""

from __future__ import annotations

import fcntl
import os
import random
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

from sdfric_ros.core.diagnostics import from_text, to_text
from sdfric_ros.core.errors import RuntimeFailure
from sdfric_ros.ros.processes import EXIT_POLL, CpuLoad, Proc, cpu_seconds, leader_exited, rss_bytes, start

__all__ = ["Domain", "allocate_domain", "ros_env", "node_command", "Stop", "signal_stops", "Samples", "Collector",
           "LoopRun", "run_loop", "run_realtime", "Proc", "EXIT_POLL", "leader_exited", "rss_bytes", "cpu_seconds", "CpuLoad",
           "start"]  # the process helpers live in sdfric_ros.ros.processes

DOMAIN_RANGE = range(10, 40)
LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp"))


class Domain:
    """A ROS_DOMAIN_ID held (file lock) for the lifetime of this object."""

    def __init__(self, domain_id: int, fh) -> None:
        self.id, self._fh = domain_id, fh

    def release(self) -> None:
        if self._fh is not None:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    def __enter__(self) -> "Domain":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def allocate_domain(candidates: Sequence[int] = DOMAIN_RANGE) -> Domain:
    """Lock a free domain id from ``candidates`` (random order); RuntimeError if all are taken."""
    ids = list(candidates)
    random.shuffle(ids)
    for domain_id in ids:
        fh = open(LOCK_DIR / f"sdfric_ros_domain_{domain_id}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        return Domain(domain_id, fh)
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {ids}")


def ros_env(domain_id: int, base: dict | None = None) -> dict:
    """Environment for a node process: isolated domain, localhost discovery, ament index of the venv."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    prefix = sys.prefix
    paths = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if prefix not in paths:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([prefix, *paths])
    return env


def node_command(exe: str, params_files: Iterable[str | Path] = (), overrides: dict | None = None,
                 executable: str | None = None) -> list[str]:
    """The argv that runs one node (``python -m sdfric_ros.ros.entry <exe>``, or an installed ``executable``)."""
    argv = [executable] if executable else [sys.executable, "-m", "sdfric_ros.ros.entry", exe]
    argv.append("--ros-args")
    for f in params_files:
        argv += ["--params-file", str(f)]
    for k, v in (overrides or {}).items():
        argv += ["-p", f"{k}:={to_text(v) or repr('')}"]  # an empty string is '' for rcl
    return argv


@dataclass
class Stop:
    """One signal sent to one running node and how it ended."""

    node: str
    signal: str
    time_mode: str
    seconds: float  # from the signal until the process was gone
    returncode: int | None
    clean: bool  # no traceback, no FATAL in its log
    log: str
    exit_seconds: float = 0.0  # from the signal to the process's own end (:meth:`Proc.terminate`)

    @property
    def ok(self) -> bool:
        return self.seconds < 1.0 and self.returncode == 0 and self.clean


def signal_stops(params_files: Sequence[str | Path], rounds: int, *, log_dir: str | Path,
                 time_mode: str = "sim", nodes: Sequence[str] = ("controller", "plant", "monitor"),
                 signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM), timeout: float = 120.0) -> list[Stop]:
    """Stop each running node ``rounds`` times with each of ``signals`` while the loop runs; every stop.

    The three nodes run (sim mode with an endless ``sim_duration``, or realtime); each signal goes
    to one node once the monitor has seen 50 samples (or, for a restarted node, once a status from
    its new pid arrived), and the node is started again for the next one.
    """
    log_dir = Path(log_dir)
    stops: list[Stop] = []
    with allocate_domain() as domain:
        env = ros_env(domain.id)
        collector = Collector(domain.id, states=False)
        over = {"time_mode": time_mode, **({"sim_duration": 0.0} if time_mode == "sim" else {})}
        argv = {n: node_command(n, params_files, over) for n in ("plant", "controller", "monitor")}
        procs = {n: start(n, argv[n], env, log_dir) for n in argv}

        def status(prefix: str) -> dict:
            return next((v for k, v in collector.status.items() if k.startswith(prefix)), {})

        try:
            if not collector.spin_until(lambda: (status("monitor:").get("n_samples") or 0) > 50, timeout,
                                        list(procs.values())):
                raise RuntimeError("the loop did not start: " + " | ".join(p.output()[-300:]
                                                                          for p in procs.values()))
            for k in range(rounds):
                for name in nodes:
                    for sig in signals:
                        proc = procs[name]
                        seconds = proc.terminate(sig, timeout=10.0)
                        out = proc.output()
                        stops.append(Stop(name, signal.Signals(sig).name, time_mode, seconds, proc.popen.returncode,
                                          "Traceback" not in out and "FATAL" not in out, out, proc.exit_seconds))
                        new = start(name, argv[name], env, log_dir / f"{name}_{k}_{signal.Signals(sig).name}")
                        procs[name] = new
                        pid = new.popen.pid
                        if not collector.spin_until(lambda: any(st.get("pid") == pid
                                                                for st in collector.status.values()),
                                                    timeout, [new]):
                            raise RuntimeError(f"{name} did not start again: {new.output()[-300:]}")
        finally:
            for p in procs.values():
                p.terminate(signal.SIGKILL)
            collector.close()
    return stops


@dataclass
class Samples:
    """Joint states of one joint as received: header stamps [ns] and values."""

    stamps: list[int] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    v: list[float] = field(default_factory=list)
    effort: list[float] = field(default_factory=list)
    arrivals: list[float] = field(default_factory=list)  # time.monotonic() at reception (rates only)


class Collector:
    """An rclpy node in this process on its own context: records what the loop publishes."""

    def __init__(self, domain_id: int, joint: str = "disk_joint", name: str = "collector",
                 states: bool = True) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from sdfric_ros.ros.runtime import RELIABLE, RELIABLE_ALL, make_executor
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.joint = joint
        self.samples = Samples()
        self.stamps_seen: set[int] = set()
        self.duplicates = 0
        self.commands: list[list[float]] = []
        self.status: dict[str, dict] = {}  # last status per name: {"level", "message", **values}
        self.status_count: dict[str, int] = {}
        if states:
            self.node.create_subscription(JointState, "/joint_states", self._on_state, RELIABLE_ALL)
            self.node.create_subscription(Float64MultiArray, "/effort_controller/commands",
                                          lambda m: self.commands.append(list(m.data)), RELIABLE_ALL)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, RELIABLE)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)

    def _on_state(self, msg) -> None:
        if self.joint not in msg.name:
            return
        i = list(msg.name).index(self.joint)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp in self.stamps_seen:
            self.duplicates += 1
            return
        self.stamps_seen.add(stamp)
        s = self.samples
        s.stamps.append(stamp)
        s.x.append(msg.position[i])
        s.v.append(msg.velocity[i] if len(msg.velocity) > i else float("nan"))
        s.effort.append(msg.effort[i] if len(msg.effort) > i else float("nan"))
        s.arrivals.append(time.monotonic())

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            d = {kv.key: from_text(kv.value) for kv in st.values}
            d["level"] = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)
            d["message"] = st.message
            self.status[st.name] = d
            self.status_count[st.name] = self.status_count.get(st.name, 0) + 1

    def spin_until(self, condition: Callable[[], bool], timeout: float, procs: Sequence[Proc] = ()) -> bool:
        """Spin until ``condition()`` (True) or ``timeout`` seconds or a process died (False)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
            if condition():
                return True
            if any(p.popen.poll() is not None for p in procs):
                self.executor.spin_once(timeout_sec=0.05)
                return condition()
        return False

    def call(self, srv_type, name: str, request, timeout: float = 60.0, unanswered=None):
        """A service's answer, an unanswered request re-sent (:func:`sdfric_ros.ros.remote.call_until_answered`)."""
        from sdfric_ros.ros.remote import call_until_answered
        client = self.node.create_client(srv_type, name)
        try:
            if not self.spin_until(client.service_is_ready, timeout):
                raise RuntimeFailure(f"no service {name} within {timeout:g} s")
            return call_until_answered(client, request, lambda: self.executor.spin_once(timeout_sec=0.02),
                                       timeout=timeout, unanswered=unanswered)
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


@dataclass
class LoopRun:
    """A sim-mode run of the three processes and what was collected."""

    samples: Samples
    commands: list[list[float]]
    status: dict[str, dict]
    outputs: dict[str, str]
    returncodes: dict[str, int | None]
    stop_seconds: dict[str, float]
    wall_seconds: float  # from sample 0 to the last sample (collector arrival times)
    completed: bool
    early_exits: dict[str, int] = field(default_factory=dict)  # processes that ended before they were stopped

    @property
    def monitor(self) -> dict:
        return next((v for k, v in self.status.items() if k.startswith("monitor:")), {})


def _until_finished(collector: "Collector", procs: Sequence[Proc], watch, collect_states: bool,
                    timeout: float) -> bool:
    """Spin until the plant has finished and the monitor (and the collector) saw every sample; then let the
    collector's command reader catch up with the commands the plant received (under load it can lag the
    state reader by dozens)."""
    expected: list[int] = []

    def plant() -> dict:
        return next((v for k, v in collector.status.items() if k.startswith("plant:")), {})

    def done() -> bool:
        if watch is not None:
            watch(procs, collector)
        status = plant()
        if status.get("finished") and not expected:
            expected.append(int(status["sample"]) + 1)
        mon = next((v for k, v in collector.status.items() if k.startswith("monitor:")), {})
        return bool(expected) and (len(collector.samples.stamps) >= expected[0] or not collect_states) and \
            mon.get("n_samples", -1) >= expected[0]

    ok = collector.spin_until(done, timeout, procs)
    if ok and collect_states:
        received = int(plant().get("commands") or 0)
        collector.spin_until(lambda: len(collector.commands) >= received, min(timeout, 30.0), procs)
    return ok


def run_loop(params_files: Sequence[str | Path], duration: float, *, overrides: dict | None = None,
             log_dir: str | Path, timeout: float = 120.0, executables: dict[str, str] | None = None,
             domain_id: int | None = None, collect_states: bool = True, composed: bool = False,
             watch: Callable[[Sequence[Proc], "Collector"], None] | None = None) -> LoopRun:
    """Plant, controller and monitor in sim mode for ``duration`` simulated seconds; collect everything.

    The plant waits for the readers of controller and monitor (``wait_for_nodes``) and the
    collector's before sample 0, so every sample from 0 on is seen.  With
    ``collect_states=False`` (the benchmark) the collector only listens to
    /diagnostics and is not a reader of the loop's topics.  With ``composed`` the three
    nodes run in one process (the ``composed`` executable).  ``watch(procs, collector)`` is called
    about every 20 ms while the loop runs (the soak benchmark samples memory there).  Returns once
    the plant has finished and the monitor has reported on every sample.
    """
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    domain = allocate_domain() if domain_id is None else Domain(domain_id, None)
    procs: list[Proc] = []
    collector = None
    try:
        env = ros_env(domain.id)
        common = {"time_mode": "sim", **(overrides or {})}
        plant_over = {**common, "sim_duration": float(duration), "wait_for_nodes": "controller, monitor",
                      "min_subscribers": 1 if collect_states else 0}
        collector = Collector(domain.id, joint=str(common.get("joint_name", "disk_joint")), states=collect_states)
        exes = executables or {}
        if composed:  # one process: the plant's start-up rule waits for the others and the collector
            procs.append(start("composed", node_command("composed", params_files, plant_over, exes.get("composed")),
                               env, log_dir))
        for name, over in () if composed else (("controller", common), ("monitor", common)):
            procs.append(start(name, node_command(name, params_files, over, exes.get(name)), env, log_dir))
        # the plant last, once the collector sees the controller's command publisher (so it records
        # every command from the first one)
        node = collector.node
        if not collector.spin_until(lambda: node.count_publishers("/effort_controller/commands") >= 1, timeout,
                                    procs):
            early = {p.name: p.popen.returncode for p in procs if p.popen.poll() is not None}
            return LoopRun(collector.samples, [], dict(collector.status), {p.name: p.output() for p in procs},
                           {p.name: p.popen.returncode for p in procs}, {}, 0.0, False, early)
        if not composed:
            procs.insert(0, start("plant", node_command("plant", params_files, plant_over, exes.get("plant")), env,
                                  log_dir))
        ok = _until_finished(collector, procs, watch, collect_states, timeout)
        early = {p.name: p.popen.returncode for p in procs if p.popen.poll() is not None}
        arrivals = collector.samples.arrivals
        wall = arrivals[-1] - arrivals[0] if len(arrivals) > 1 else 0.0
        # the monitor first (a recording one finalizes its bag), then the controller (whose shutdown
        # commands zero torque: a finished plant ignores it), the plant last
        stop = {p.name: p.terminate() for p in sorted(procs, key=lambda p: ("monitor", "controller").index(p.name)
                                                      if p.name in ("monitor", "controller") else 2)}
        return LoopRun(collector.samples, collector.commands, dict(collector.status),
                       {p.name: p.output() for p in procs}, {p.name: p.popen.returncode for p in procs}, stop,
                       wall, ok, early)
    finally:
        for p in procs:
            if p.popen.poll() is None:
                p.popen.kill()
                p.popen.wait()
        if collector is not None:
            collector.close()
        domain.release()


def run_realtime(params_files: Sequence[str | Path], seconds: float, *, overrides: dict | None = None,
                 log_dir: str | Path, nodes: Sequence[str] = ("plant", "controller", "monitor"),
                 timeout: float = 60.0,
                 watch: Callable[[Sequence[Proc], "Collector"], None] | None = None) -> dict[str, dict]:
    """The nodes in realtime mode for ``seconds`` of wall time after the first command.

    ``watch(procs, collector)`` is called about every 20 ms meanwhile.  Returns the last status of
    every node received while all of them were running.
    """
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    procs: list[Proc] = []
    with allocate_domain() as domain:
        collector = Collector(domain.id, states=False)
        try:
            env = ros_env(domain.id)
            over = {"time_mode": "realtime", **(overrides or {})}
            for name in nodes:
                procs.append(start(name, node_command(name, params_files, over), env, log_dir))

            def commands() -> int:
                c = next((v for k, v in collector.status.items() if k.startswith("controller:")), {})
                return int(c.get("commands") or 0)

            if not collector.spin_until(lambda: commands() > 0, timeout, procs):
                raise RuntimeError("realtime loop did not start: " + " | ".join(p.output()[-300:] for p in procs))
            t_end = time.monotonic() + seconds

            def over() -> bool:
                if watch is not None:
                    watch(procs, collector)
                return time.monotonic() >= t_end
            collector.spin_until(over, seconds + 5, procs)
            snapshot = dict(collector.status)  # before any node stops (a stopped plant makes states stale)
            for p in procs:
                p.terminate()
            return snapshot
        finally:
            for p in procs:
                if p.popen.poll() is None:
                    p.popen.kill()
                    p.popen.wait()
            collector.close()
