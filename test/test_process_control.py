"""The nodes run by hand: Ctrl-C/SIGTERM always stop them (under load), --help, misplaced arguments, bad
params files, run-time parameters without the ros2 CLI (``sdfric param``)."""

from __future__ import annotations

import os
import signal
import statistics
import subprocess
import sys
import time

import pytest

from sdfric_ros.ros import harness
from sdfric_ros.ros.params import CONTROLLER, PLANT

from conftest import CONFIG

pytestmark = pytest.mark.timeout(600)


def _status(collector: harness.Collector, prefix: str) -> dict:
    return next((v for k, v in collector.status.items() if k.startswith(prefix)), {})


def _wait_for_process(collector: harness.Collector, proc: harness.Proc, timeout: float = 120) -> bool:
    """Until a status published by this very process (its pid) has arrived."""
    pid = proc.popen.pid
    return collector.spin_until(lambda: any(st.get("pid") == pid for st in collector.status.values()), timeout,
                                [proc])


def test_sigint_and_sigterm_stop_every_node_within_a_second_under_load(tmp_path):
    """Each node, SIGINT and SIGTERM twice each, while the loop runs and two busy processes load the 2 cores
    (sim mode; realtime below).  ``sdfric bench signals`` does 20 of each."""
    with harness.CpuLoad(2):
        stops = harness.signal_stops([CONFIG / "sdfric.yaml"], 2, log_dir=tmp_path)
    assert len(stops) == 12 and {s.node for s in stops} == {"plant", "controller", "monitor"}
    _check_stops(stops)


#: The process itself must be gone within this [s]: the kernel's teardown of its address space comes after
#: the node's own end and has taken up to 4.2 s under load (below), which no code of the node can shorten.
GONE_WITHIN = 10.0


def _check_stops(stops) -> None:
    """Every node's own code ended within 1 s of the signal (issue 9), and the process was gone within
    :data:`GONE_WITHIN`; clean, with status 0; the median well under a second.

    Measured through a pidfd (the exit itself, not a polling sleep): with two more busy processes outside the
    test, 24 traced stops took 41-165 ms (``sdfric bench signals`` runs 120 of them).  Traced under two busy
    processes (458 realtime controller stops in 4 runs; ``harness.leader_exited``): the code always ended
    within 0.24 s, but 7 times the process was gone only after 0.67-2.05 s -- its main thread a zombie, its
    last thread in uninterruptible sleep in the kernel's teardown of the address space (a lock wait in
    ``unlink_anon_vmas`` / ``unlink_file_vma_batch_process``; kcompactd was running in the one case watched);
    once (a sim-mode monitor, ``sdfric bench signals``, 2026-12-14) gone after 4.23 s, its own end 0.05 s.
    """
    for s in stops:
        assert s.exit_seconds < 1.0, (s.node, s.signal, s.time_mode, s.exit_seconds)
        assert s.seconds < GONE_WITHIN, (s.node, s.signal, s.time_mode, s.exit_seconds, s.seconds)
        assert s.returncode == 0, (s.node, s.signal, s.log[-1000:])
        assert s.clean, (s.node, s.signal, s.log[-1000:])
    assert statistics.median(s.seconds for s in stops) < 0.5, sorted(round(s.seconds, 3) for s in stops)


def test_signals_stop_every_node_in_realtime_mode(tmp_path):
    """Realtime: each node's own code ends within 1 s too (see :func:`_check_stops`)."""
    with harness.CpuLoad(2):
        stops = harness.signal_stops([CONFIG / "sdfric.yaml"], 1, log_dir=tmp_path, time_mode="realtime")
    assert len(stops) == 6
    _check_stops(stops)


def _run(*argv: str, env: dict | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(list(argv), capture_output=True, text=True, timeout=timeout, env=env)


EXE = os.path.join(os.path.dirname(sys.executable), "{}")


@pytest.mark.parametrize("how", ["stop", "shutdown"])
def test_spin_ends_on_a_stop_request_and_on_the_contexts_shutdown(domain, how):
    """The one spin loop: a stop request (what SIGINT/SIGTERM set) or rclpy's shutdown ends it, with callbacks
    run meanwhile; nothing else does."""
    import threading

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from sdfric_ros.ros.runtime import make_executor, spin
    from sdfric_ros.ros.signals import StopRequest
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("sdfric_spin_test", context=context)
    ticks: list[float] = []
    node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    executor = make_executor(context)
    executor.add_node(node)
    stop = StopRequest()

    def end() -> None:
        while len(ticks) < 20:
            time.sleep(0.01)
        stop.set() if how == "stop" else context.shutdown()
    ender = threading.Thread(target=end)
    ender.start()
    t0 = time.monotonic()
    try:
        spin(executor, stop, context=context)
        ended = time.monotonic()
        ender.join()
        assert len(ticks) >= 20
        assert ended - t0 < 60.0
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def test_help_lists_the_parameters_and_exits_before_ros_starts():
    out = _run(EXE.format("plant"), "--help")
    assert out.returncode == 0 and out.stderr == ""
    for name in PLANT:
        assert f"\n  {name} (" in out.stdout, name
    assert "wait_for_nodes (string, default controller, monitor, read-only)" in out.stdout
    out = _run(EXE.format("controller"), "-h")
    assert out.returncode == 0 and all(f"\n  {name} (" in out.stdout for name in CONTROLLER)
    assert "allowed 0 <= kp <= 1e+06 (finite)" in out.stdout


@pytest.mark.parametrize("argv, words", [
    (["--params-file", "config/point_D.yaml"], ["'--params-file' is a ROS argument and must follow --ros-args",
                                                "controller --ros-args --params-file config/point_D.yaml"]),
    (["-p", "kp:=0.3"], ["'-p' is a ROS argument", "controller --ros-args -p kp:=0.3"]),
    (["kp:=0.3"], ["'kp:=0.3' is a ROS argument"]),
    (["run"], ["unexpected argument 'run'", "controller --help"]),
])
def test_an_argument_outside_ros_args_is_refused_with_the_right_form(argv, words):
    out = _run(EXE.format("controller"), *argv)
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.count("\n") == 1 and out.stderr.startswith("controller: error: "), out.stderr
    for w in words:
        assert w in out.stderr


@pytest.mark.parametrize("text, words", [
    ("/**:\n  kp: 0.5\n", ["/** has no ros__parameters section"]),
    ("- 1\n- 2\n", ["must map node names to sections"]),
    ("/**:\n  ros__parameters:\n    record_topics: [/joint_states, 3]\n", ["record_topics", "one type"]),
    ("/**:\n  ros__parameters:\n    kp:\n", ["/**.ros__parameters.kp has no value"]),
    ("/**:\n  ros__parameters:\n    kp: [1,\n", ["not valid YAML", "line"]),
])
def test_a_params_file_rcl_cannot_read_is_one_line(tmp_path, text, words):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    out = _run(EXE.format("monitor"), "--ros-args", "--params-file", str(bad))
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and out.stderr.startswith("monitor: error: ")
    assert "RCLError" not in out.stderr and "[rcl]" not in out.stderr, out.stderr
    for w in words:
        assert w in out.stderr, out.stderr


def test_sdfric_param_sets_and_gets_a_running_nodes_parameter(domain, tmp_path):
    env = harness.ros_env(domain)
    collector = harness.Collector(domain, states=False)
    ctrl = harness.start("controller", harness.node_command("controller", [CONFIG / "sdfric.yaml"]), env, tmp_path)
    sdfric = [sys.executable, "-m", "sdfric_ros", "param"]
    try:
        assert _wait_for_process(collector, ctrl)
        out = _run(*sdfric, "set", "/controller", "kp", "0.3", env=env)
        assert out.returncode == 0 and out.stdout.strip() == "set kp = 0.3 on /controller", out.stderr
        assert collector.spin_until(lambda: _status(collector, "controller:").get("kp") == 0.3, 60)
        out = _run(*sdfric, "set", "/controller", "kp", "1", env=env)  # an integer for a double: taken as 1.0
        assert out.returncode == 0, out.stderr
        out = _run(*sdfric, "get", "/controller", "kp", "sample_period", env=env)
        assert out.stdout.splitlines() == ["kp: 1.0", "sample_period: 0.002"]
        out = _run(*sdfric, "set", "/controller", "kp", "-2.0", env=env)
        assert out.returncode == 2 and out.stderr.count("\n") == 1
        assert "refused kp = -2.0: Parameter kp out of range Min: 0.0, Max: 1000000.0" in out.stderr
        out = _run(*sdfric, "set", "/controller", "sample_period", "0.001", env=env)
        assert out.returncode == 2 and "Trying to set a read-only parameter: sample_period" in out.stderr
        names = _run(*sdfric, "list", "/controller", env=env).stdout.split()
        assert set(CONTROLLER) <= set(names)
        out = _run(*sdfric, "get", "/nobody", "kp", "--timeout", "1", env=env)
        assert out.returncode == 1 and out.stderr.count("\n") == 1 and "no service /nobody/get_parameters" in \
            out.stderr
    finally:
        ctrl.terminate()
        collector.close()
    assert ctrl.popen.returncode == 0


def test_terminate_times_the_process_own_end_apart_from_its_disappearance(tmp_path):
    """A process whose main thread ends (``pthread_exit``: a zombie leader) while another thread runs on for
    0.5 s: its own end is seen at the first, the process gone only after the second."""
    code = ("import ctypes, signal, threading, time\n"
            "stop = threading.Event()\n"
            "signal.signal(signal.SIGTERM, lambda *a: stop.set())\n"
            "threading.Thread(target=lambda: (stop.wait(), time.sleep(0.5))).start()\n"
            "print('up', flush=True)\n"
            "while not stop.wait(0.01):\n"
            "    pass\n"
            "ctypes.CDLL(None).pthread_exit(None)  # the main thread ends; the other one 0.5 s later\n")
    proc = _started_python("thread", code, tmp_path)
    gone = proc.terminate(signal.SIGTERM, timeout=30.0)
    assert proc.exit_seconds < 0.3 and gone > 0.45 and gone - proc.exit_seconds > 0.3, (proc.exit_seconds, gone)
    assert proc.popen.returncode == 0 and "Traceback" not in proc.output()


def test_terminate_of_a_plain_exit_sees_both_at_once(tmp_path):
    proc = _started_python("sleeper", "import time; print('up', flush=True); time.sleep(60)", tmp_path)
    gone = proc.terminate(signal.SIGTERM, timeout=30.0)
    assert proc.popen.returncode == -signal.SIGTERM and 0.0 <= gone - proc.exit_seconds <= 0.05, \
        (proc.exit_seconds, gone)


def _started_python(name: str, code: str, log_dir) -> harness.Proc:
    """``python -c code`` started by the harness, once it has printed 'up' (at most 10 s)."""
    proc = harness.start(name, [sys.executable, "-c", code], dict(os.environ), log_dir)
    deadline = time.monotonic() + 10.0
    while "up" not in proc.output() and time.monotonic() < deadline:
        time.sleep(0.005)
    return proc


def test_cpu_seconds_and_rss_of_a_process_and_of_one_that_is_gone():
    """What the soak benchmark samples from /proc: a busy child's CPU time grows, a reaped pid reads None."""
    child = subprocess.Popen([sys.executable, "-c", "import time\nend = time.process_time() + 0.3\n"
                              "while time.process_time() < end: pass\nimport sys; sys.stdin.read()"],
                             stdin=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while (harness.cpu_seconds(child.pid) or 0.0) < 0.25:  # the child's own busy 0.3 s of CPU
            assert time.monotonic() < deadline and child.poll() is None
            time.sleep(0.01)
        assert harness.rss_bytes(child.pid) > 1_000_000
    finally:
        child.communicate(b"")
    assert harness.cpu_seconds(child.pid) is None and harness.rss_bytes(child.pid) is None
