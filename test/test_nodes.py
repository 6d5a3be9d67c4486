"""Integration: the nodes as separate processes on an isolated ROS domain (sdfric_ros.ros.harness).

No assertion depends on wall-clock speed except the functional requirement
that SIGTERM/SIGINT end a node within 1 s.
"""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from sdfric_ros.ros import harness
from sdfric_ros.core.config import load_config
from sdfric_ros.core.envelope import estimate_envelope
from sdfric_ros.ros.logic import PlantModel, stamp_ns
from sdfric_ros.core.simulator import simulate

from conftest import CONFIG

pytestmark = pytest.mark.timeout(240)


def _status(collector: harness.Collector, prefix: str) -> dict:
    return next((v for k, v in collector.status.items() if k.startswith(prefix)), {})


def _lockstep_check(run: harness.LoopRun, point: str, duration: float,
                    processes: tuple[str, ...] = ("plant", "controller", "monitor")) -> np.ndarray:
    config = load_config(CONFIG / f"point_{point}.yaml")
    (p,) = config.points.values()
    ref = simulate(config.disk, config.control(p), config.initial, duration)
    s = run.samples
    # what the collector and the nodes last reported, then the logs (a truncated repr would hide the counts)
    assert run.completed, (len(s.stamps), {k: {n: v.get(n) for n in ('sample', 'finished', 'n_samples',
                                                               'samples_missed', 'commands')}
                                          for k, v in run.status.items()}, run.outputs)
    assert len(s.x) == ref.n_samples  # every sample from 0 on, none lost
    assert s.stamps == [stamp_ns(j * p.sample_period) for j in range(ref.n_samples)]  # in order, no gap
    dx = np.abs(np.asarray(s.x) - ref.x)
    assert float(dx.max()) <= 1e-12
    assert len(run.commands) == ref.n_samples  # exactly one command per sample, none stale
    assert np.array_equal(np.array([c[0] for c in run.commands]), ref.u)
    assert run.returncodes == {name: 0 for name in processes}
    assert run.monitor["samples_missed"] == 0 and run.monitor["n_samples"] == ref.n_samples
    return dx


def test_lockstep_reproduces_offline_simulation_at_A_and_monitor_says_concave(tmp_path):
    run = harness.run_loop([CONFIG / "point_A.yaml"], 4.2, log_dir=tmp_path)  # 2101 samples
    dx = _lockstep_check(run, "A", 4.2)
    assert dx.size >= 2000
    mon = run.monitor
    assert mon["envelope"] == "concave" and mon["theory_envelope"] == "concave" and mon["agree"] is True
    assert mon["n_samples"] == dx.size and mon["theory_coulomb_stable"] is True
    assert mon["fc_identified"] == pytest.approx(1.05e-2, rel=0.01)
    plant = run.status["plant: disk_joint"]
    assert plant["finished"] is True and plant["dropped_non_finite"] == 0
    ctrl = run.status["controller: disk_joint"]
    assert ctrl["stale_states"] == 0 and ctrl["missed_ticks"] == 0 and ctrl["off_grid_states"] == 0
    assert ctrl["period_max"] == pytest.approx(2e-3, rel=1e-6)  # sim-time ticks: exactly tau


def test_lockstep_reproduces_offline_simulation_at_unstable_B(tmp_path):
    # rho > 1 and x0 > x0_cr: any lost or stale step would be amplified
    run = harness.run_loop([CONFIG / "point_B.yaml"], 2.0, log_dir=tmp_path)
    _lockstep_check(run, "B", 2.0)
    assert run.monitor["envelope"] == "growing" and run.monitor["agree"] is True


def test_lockstep_is_exact_under_cpu_load(tmp_path):
    """Two busy processes compete for the 2 cores: slower, but the same trajectory (point E)."""
    with harness.CpuLoad(2):
        run = harness.run_loop([CONFIG / "point_E.yaml"], 1.5, log_dir=tmp_path)
    _lockstep_check(run, "E", 1.5)


def test_a_monitor_stopped_for_the_whole_run_still_sees_every_sample(tmp_path):
    """SIGSTOP the monitor after sample 0, SIGCONT once the plant has finished 4,001 samples and the collector
    has them all: the plant's writer still holds what the monitor did not get (keeping 1000 lost 2,531)."""
    stopped: dict[str, int] = {}
    samples = 4001

    def watch(procs, collector):
        monitor = next(p for p in procs if p.name == "monitor")
        seen = len(collector.samples.stamps)
        if "at" not in stopped and seen:
            monitor.popen.send_signal(signal.SIGSTOP)
            stopped["at"] = seen
        elif "at" in stopped and "resumed" not in stopped and seen >= samples \
                and _status(collector, "plant:").get("finished"):
            stopped["resumed"] = seen
            monitor.popen.send_signal(signal.SIGCONT)

    run = harness.run_loop([CONFIG / "point_E.yaml"], 6.0, log_dir=tmp_path, watch=watch)
    assert stopped["resumed"] - stopped["at"] > 2 * 1000  # the collector saw most of the run during the stop
    _lockstep_check(run, "E", 6.0)


def test_composed_process_is_the_same_loop_exactly(tmp_path):
    """The three nodes in one process (``composed``) give the same samples, commands and verdict (point C).

    Its monitor takes the plant's states in process (batched, no subscription): its estimate is the offline
    estimator's over the states every other reader received, to the last digit of the status."""
    run = harness.run_loop([CONFIG / "point_C.yaml"], 1.2, log_dir=tmp_path, composed=True)
    _lockstep_check(run, "C", 1.2, processes=("composed",))
    mon = run.monitor
    assert mon["agree"] is True
    s = run.samples
    offline = estimate_envelope((np.asarray(s.stamps) - s.stamps[0]) * 1e-9, np.asarray(s.x))
    assert mon["envelope"] == offline.envelope and mon["n_amplitudes"] == len(offline.amplitudes) >= 3
    assert mon["r"] == pytest.approx(offline.r, rel=1e-9) and mon["c"] == pytest.approx(offline.c, rel=1e-9)
    assert mon["joint_state_readers"] == 0  # no /joint_states subscription of its own
    assert run.status["plant: disk_joint"]["node"] == "/plant"
    assert {k.split(":")[0] for k in run.status} >= {"plant", "controller", "monitor"}
    pids = {v["pid"] for k, v in run.status.items() if k.split(":")[0] in ("plant", "controller", "monitor")}
    assert len(pids) == 1  # really one process


def test_monitor_says_linear_at_D(tmp_path):
    run = harness.run_loop([CONFIG / "point_D.yaml"], 0.8, log_dir=tmp_path)
    _lockstep_check(run, "D", 0.8)
    assert run.monitor["envelope"] == "linear" and run.monitor["theory_envelope"] == "linear"
    assert run.monitor["agree"] is True


def test_sdfric_loop_prints_the_verdict_next_to_the_theory():
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-m", "sdfric_ros", "loop", "--point", "D", "--duration", "0.5"],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert "max |dx| = 0 rad" in lines[1]
    envelope = next(line for line in lines if line.startswith("envelope"))
    assert envelope.split()[1:] == ["linear", "linear"]
    assert "agree = yes" in lines[-1]
    bad = subprocess.run([sys.executable, "-m", "sdfric_ros", "loop", "--point", "Z"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "point" in bad.stderr


# --- parameters -----------------------------------------------------------------------------------

@pytest.mark.parametrize("exe, override, words", [
    ("plant", "inertia:=-1.0", ["inertia", "1e-12 <= inertia <= 1000"]),
    ("plant", "time_mode:=fast", ["time_mode", "sim, realtime"]),
    ("controller", "kp:=-0.5", ["kp", "0 <= kp <= 1e+06"]),
    ("controller", "sample_period:=2", ["sample_period", "integer", "2.0"]),
    ("monitor", "kp:=abc", ["kp", "wrong type"]),
])
def test_bad_parameter_at_start_is_one_line_and_exit_2(domain, tmp_path, exe, override, words):
    # (rcl itself keeps the first type when a later source retypes a value: no params file for "abc")
    files = [] if "abc" in override else [CONFIG / "sdfric.yaml"]
    argv = harness.node_command(exe, files) + ["-p", override]
    proc = harness.start(exe, argv, harness.ros_env(domain), tmp_path)
    try:
        assert proc.popen.wait(60) == 2
    finally:
        proc.terminate(signal.SIGKILL)
    out = proc.output().strip()
    assert "Traceback" not in out
    assert len(out.splitlines()) == 1 and out.startswith(f"{exe}: error: parameter ")
    for w in words:
        assert w in out


@pytest.mark.parametrize("text, words", [
    ("/**:\n  ros__parameters:\n    coulomb_friction: -0.01\n", ["coulomb_friction", "0 <= coulomb_friction"]),
    ("/**:\n  ros__parameters:\n    kp: [1,\n", ["bad.yaml", "not valid YAML"]),
])
def test_bad_params_file_at_start_is_one_line(domain, tmp_path, text, words):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    proc = harness.start("plant", harness.node_command("plant", [CONFIG / "sdfric.yaml", bad]),
                         harness.ros_env(domain), tmp_path)
    try:
        assert proc.popen.wait(60) == 2
    finally:
        proc.terminate(signal.SIGKILL)
    out = proc.output().strip()
    assert out.splitlines() == [out] and out.startswith("plant: error: ")
    for w in words:
        assert w in out


def _set_parameters(collector: harness.Collector, node: str, params: dict) -> list:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    # setting a parameter twice is harmless: an unanswered request is re-sent
    return collector.call(SetParameters, f"/{node}/set_parameters", SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in params.items()])).results


def test_runtime_parameter_changes_are_validated_with_a_reason(domain, tmp_path):
    collector = harness.Collector(domain)
    proc = harness.start("controller", harness.node_command("controller", [CONFIG / "sdfric.yaml"]),
                         harness.ros_env(domain), tmp_path)
    try:
        (r,) = _set_parameters(collector, "controller", {"kp": -1.0})
        assert not r.successful and "kp" in r.reason and "range" in r.reason
        (r,) = _set_parameters(collector, "controller", {"sample_period": 1e-3})
        assert not r.successful and "sample_period" in r.reason and "read-only" in r.reason
        (r,) = _set_parameters(collector, "controller", {"kp": 0.7})
        assert r.successful
        assert collector.spin_until(lambda: _status(collector, "controller:").get("kp") == 0.7, 30)
    finally:
        proc.terminate()
        collector.close()


# --- robustness -----------------------------------------------------------------------------------

BAD_STATES = {
    "non_finite": (["disk_joint"], [float("nan")], [0.0], [0.0]),
    "empty": ([], [], [], []),
    "missing_joint": (["other_joint"], [0.1], [0.0], [0.0]),
    "length_mismatch": (["disk_joint", "other_joint"], [0.1], [0.0, 0.0], [0.0, 0.0]),
}
BAD_COMMANDS = {"non_finite": [float("inf")], "empty": [], "length_mismatch": [1.0, 2.0]}


def test_each_bad_message_kind_is_survived_and_counted(domain, tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from sdfric_ros.ros.runtime import RELIABLE
    collector = harness.Collector(domain)
    env = harness.ros_env(domain)
    over = {"time_mode": "realtime"}
    procs = [harness.start(n, harness.node_command(n, [CONFIG / "sdfric.yaml"], over), env, tmp_path)
             for n in ("controller", "monitor")]
    # a plant in realtime mode receives the bad commands; it publishes on another topic here
    procs.append(harness.start("plant", harness.node_command("plant", [CONFIG / "sdfric.yaml"], over) +
                               ["-r", "/joint_states:=/plant_states"], env, tmp_path))
    try:
        node = collector.node
        pub_state = node.create_publisher(JointState, "/joint_states", RELIABLE)
        pub_cmd = node.create_publisher(Float64MultiArray, "/effort_controller/commands", RELIABLE)
        assert collector.spin_until(lambda: pub_state.get_subscription_count() >= 2 and
                                    pub_cmd.get_subscription_count() >= 2, 60, procs)
        # handshake: good messages until every reader has received one (writer-side matching is not enough)
        # positions only (a driver without velocity and effort): the monitor then listens to the commands too
        good = JointState(name=["other_joint", "disk_joint"], position=[5.0, 0.2])

        def received() -> bool:
            c, m, p = (_status(collector, s) for s in ("controller:", "monitor:", "plant:"))
            return (c.get("commands") or 0) > 0 and (m.get("n_samples") or 0) > 0 and \
                (p.get("commands") or 0) > 0 and (m.get("n_commands") or 0) > 0

        deadline = time.monotonic() + 60
        while not received():
            good.header.stamp = node.get_clock().now().to_msg()
            pub_state.publish(good)
            pub_cmd.publish(Float64MultiArray(data=[0.0]))
            collector.spin_until(received, 0.3, procs)
            assert time.monotonic() < deadline, collector.status
        for kind, (names, pos, vel, eff) in BAD_STATES.items():
            for _ in range(3):
                msg = JointState(name=names, position=pos, velocity=vel, effort=eff)
                msg.header.stamp = node.get_clock().now().to_msg()
                pub_state.publish(msg)
        for kind, data in BAD_COMMANDS.items():
            for _ in range(2):
                pub_cmd.publish(Float64MultiArray(data=data))
        for _ in range(3):  # bytes that are no JointState / no Float64MultiArray at all
            pub_state.publish(b"\x00\x01\x00\x00\x07")
        for _ in range(2):
            pub_cmd.publish(b"\x00\x01\x00\x00\x07")

        def counted() -> bool:
            c, m, p = (_status(collector, s) for s in ("controller:", "monitor:", "plant:"))
            return all(c.get(f"dropped_{k}") == 3 and m.get(f"dropped_{k}") == 3 for k in (*BAD_STATES, "malformed")) \
                and all(p.get(f"dropped_{k}") == 2 and m.get(f"dropped_command_{k}") == 2
                        for k in (*BAD_COMMANDS, "malformed"))

        assert collector.spin_until(counted, 60, procs), {k: {n: v for n, v in st.items() if "dropped" in n}
                                                          for k, st in collector.status.items()}
        # still alive and working: a good state is answered with a command
        n0 = len(collector.commands)
        for _ in range(5):
            good.header.stamp = node.get_clock().now().to_msg()
            pub_state.publish(good)
            collector.spin_until(lambda: False, 0.05)
        assert collector.spin_until(lambda: any(c == [pytest.approx(-0.1)] for c in collector.commands[n0:]), 30)
        assert all(p.popen.poll() is None for p in procs)
    finally:
        for p in procs:
            p.terminate()
        collector.close()
    assert all(p.popen.returncode == 0 for p in procs), [p.output()[-500:] for p in procs]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_each_node_within_one_second(domain, tmp_path, sig):
    collector = harness.Collector(domain, states=False)
    env = harness.ros_env(domain)
    procs = [harness.start(n, harness.node_command(n, [CONFIG / "sdfric.yaml"]), env,
                           tmp_path) for n in ("plant", "controller", "monitor")]
    try:
        assert collector.spin_until(lambda: (_status(collector, "monitor:").get("n_samples") or 0) > 100, 60, procs)
        for p in procs:  # one after the other, while the loop is running
            seconds = p.terminate(sig)
            assert seconds < 1.0, (p.name, seconds)
            assert p.popen.returncode == 0, p.output()[-500:]
            assert "Traceback" not in p.output()
    finally:
        for p in procs:
            p.terminate(signal.SIGKILL)
        collector.close()


def test_watchdog_degrades_and_resumes_when_the_controller_is_killed_realtime(domain, tmp_path):
    collector = harness.Collector(domain)
    env = harness.ros_env(domain)
    over = {"command_timeout": 0.25}
    params = [CONFIG / "realtime_A.yaml"]  # point A itself grows in realtime mode (its loop delay)
    plant = harness.start("plant", harness.node_command("plant", params, over), env, tmp_path)
    ctrl = harness.start("controller", harness.node_command("controller", params, over), env, tmp_path)
    try:
        # a starved controller may legitimately trip the watchdog for a moment under load: wait for
        # the condition "commanding and ok" rather than asserting it at one instant
        assert collector.spin_until(lambda: (_status(collector, "plant:").get("commands") or 0) > 50
                                    and _status(collector, "plant:").get("watchdog") == "ok", 60)
        ctrl.terminate(signal.SIGKILL)  # lost peer, no goodbye
        assert collector.spin_until(lambda: _status(collector, "plant:").get("watchdog") == "timeout", 30)
        st = _status(collector, "plant:")
        assert st["torque"] == 0.0 and st["level"] == 2 and "watchdog" in st["message"]
        # the states still in flight when the status arrived may carry the last torque (the collector may lag
        # behind the plant by more than a few samples under load); once the torque is 0 it stays 0
        n = len(collector.samples.effort)
        assert collector.spin_until(lambda: collector.samples.effort[n:].count(0.0) > 20, 30)
        tail = collector.samples.effort[n:]
        assert all(e == 0.0 for e in tail[tail.index(0.0):])  # the drive applies no torque
        ctrl = harness.start("controller", harness.node_command("controller", params, over), env, tmp_path)
        assert collector.spin_until(lambda: _status(collector, "plant:").get("watchdog") == "ok", 60)
        # commanding again: the plant's own status says it applies a torque (the collector's copy of the 2 kHz
        # states may lag behind by seconds under load -- rclpy message objects -- and still show the zeros)
        assert collector.spin_until(lambda: (_status(collector, "plant:").get("torque") or 0.0) != 0.0, 30)
    finally:
        for p in (plant, ctrl):
            p.terminate()
        collector.close()


def test_lockstep_pauses_without_controller_and_continues_exactly(domain, tmp_path):
    """Sim mode: kill the controller mid-run; the plant pauses (watchdog), a new controller resumes exactly."""
    collector = harness.Collector(domain)
    env = harness.ros_env(domain)
    files = [CONFIG / "point_A.yaml"]
    plant = harness.start("plant", harness.node_command("plant", files, {"wait_for_nodes": "controller", "min_subscribers": 1,
                                                                "sim_duration": 3.0}),
                          env, tmp_path)
    ctrl = harness.start("controller", harness.node_command("controller", files), env, tmp_path)
    try:
        assert collector.spin_until(lambda: len(collector.samples.x) > 200, 60)
        ctrl.terminate(signal.SIGKILL)
        assert collector.spin_until(lambda: _status(collector, "plant:").get("watchdog") == "timeout", 30)
        assert "paused" in _status(collector, "plant:")["message"]
        paused_at = len(collector.samples.x)
        assert paused_at < 1501
        ctrl = harness.start("controller", harness.node_command("controller", files), env, tmp_path)
        assert collector.spin_until(lambda: _status(collector, "plant:").get("finished") is True, 120)
        assert collector.spin_until(lambda: len(collector.samples.x) == 1501, 10)
    finally:
        for p in (plant, ctrl):
            p.terminate()
        collector.close()
    config = load_config(files[0])
    ref = simulate(config.disk, config.control(config.point("point_A")), config.initial, 3.0)
    assert np.max(np.abs(np.asarray(collector.samples.x) - ref.x)) <= 1e-12


def test_reset_service_puts_the_disk_back(domain, tmp_path):
    """Sim mode: ~/reset restarts the disk from the initial state at the next sample; then exact again."""
    from std_srvs.srv import Trigger
    collector = harness.Collector(domain)
    env = harness.ros_env(domain)
    files = [CONFIG / "point_A.yaml"]
    # the controller's reader and the collector's; 5001 samples: the reset comes long before the end
    over = {"wait_for_nodes": "controller", "min_subscribers": 1, "sim_duration": 10.0}
    procs = [harness.start(n, harness.node_command(n, files, over), env, tmp_path) for n in ("plant", "controller")]
    try:
        assert collector.spin_until(lambda: len(collector.samples.x) > 20, 60, procs)

        def reset_anyway():  # an unanswered reset is re-sent only if the plant's status shows none
            reset = collector.spin_until(lambda: bool(_status(collector, "plant:").get("resets")), 5.0)
            return Trigger.Response(success=True) if reset else None
        assert collector.call(Trigger, "/plant/reset", Trigger.Request(), unanswered=reset_anyway).success
        assert collector.spin_until(lambda: _status(collector, "plant:").get("finished") is True and
                                    len(collector.samples.x) == 5001, 120, procs)
        assert _status(collector, "plant:")["resets"] == 1
    finally:
        for p in procs:
            p.terminate()
        collector.close()
    x, v = np.asarray(collector.samples.x), np.asarray(collector.samples.v)
    starts = [j for j in range(1, x.size) if x[j] == 0.4 and v[j] == 0.0]
    assert len(starts) == 1
    j = starts[0]
    config = load_config(files[0])
    ref = simulate(config.disk, config.control(config.point("point_A")), config.initial, 10.0)
    assert np.array_equal(x[:j], ref.x[:j]) and np.array_equal(x[j:], ref.x[:x.size - j])


# --- a stand-in driver with two joints replaces the plant --------------------------------------------

def test_two_joint_stand_in_driver_replaces_the_plant(domain, tmp_path):
    """A driver in this process publishes two joints and integrates disk_joint itself (not the plant node)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from sdfric_ros.ros.runtime import RELIABLE
    config = load_config(CONFIG / "point_A.yaml")
    control = config.control(config.point("point_A"))
    collector = harness.Collector(domain, states=False)
    node = collector.node
    env = harness.ros_env(domain)
    # the monitor first, until it has sample 0: a reader matched on our side may not have matched us yet
    # (discovery is two-sided; the plant's start-up rule holds 0.2 s for it, this stand-in re-sends instead)
    procs = [harness.start("monitor", harness.node_command("monitor", [CONFIG / "point_A.yaml"]), env, tmp_path)]
    disk = PlantModel(config.disk, config.initial, control.sample_period)
    other = 1.5
    pub = node.create_publisher(JointState, "/joint_states", RELIABLE)
    xs: list[float] = []
    n_samples = 1001

    def publish() -> None:
        msg = JointState(name=["wrist_joint", "disk_joint"], position=[other, disk.x], velocity=[0.0, disk.v],
                         effort=[0.0, disk.applied])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns(disk.t), 1_000_000_000)
        pub.publish(msg)

    def on_command(msg) -> None:
        if len(xs) == disk.j:  # the command for the current sample
            xs.append(disk.x)
            if disk.j + 1 < n_samples:
                disk.step(msg.data[0])
                publish()

    node.create_subscription(Float64MultiArray, "/effort_controller/commands", on_command, RELIABLE)
    try:
        assert collector.spin_until(lambda: pub.get_subscription_count() >= 1, 60, procs)
        sent = [0.0]

        def monitor_has_sample_0() -> bool:
            if (_status(collector, "monitor:").get("n_samples") or 0) >= 1:
                return True
            if time.monotonic() - sent[0] > 0.2:  # the monitor ignores the repeated stamp
                sent[0] = time.monotonic()
                publish()
            return False

        assert collector.spin_until(monitor_has_sample_0, 60, procs)
        procs.append(harness.start("controller", harness.node_command("controller", [CONFIG / "point_A.yaml"]),
                                   env, tmp_path))
        assert collector.spin_until(lambda: pub.get_subscription_count() >= 2, 60, procs)
        deadline = time.monotonic() + 120
        publish()
        while len(xs) < n_samples:
            before = len(xs)
            collector.spin_until(lambda: len(xs) > before, 0.2, procs)
            if len(xs) == before:  # no answer within 0.2 s (discovery race): re-send, like the plant
                publish()
            assert time.monotonic() < deadline and all(p.popen.poll() is None for p in procs)
        assert collector.spin_until(lambda: (_status(collector, "monitor:").get("n_samples") or 0) >= n_samples, 30)
    finally:
        for p in procs:
            p.terminate()
        collector.close()
    ref = simulate(config.disk, control, config.initial, 2.0)
    assert np.max(np.abs(np.asarray(xs) - ref.x)) <= 1e-12
    mon = collector.status["monitor: disk_joint"]
    assert mon["envelope"] == "concave" and mon["agree"] is True


def test_lockstep_reproduces_simulate_with_every_extension(tmp_path):
    """Static friction, PD, input delay (not a whole number of samples), encoder quantum and noise: the nodes'
    loop is ``simulate()`` with the same parameters, sample for sample (published = what the controller saw)."""
    import math
    from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
    q = 2 * math.pi / 2**16
    ext = {"static_friction": 1.4e-2, "kd": 5e-5, "input_delay": 6.5e-4, "position_quantum": q,
           "position_noise": 2e-6, "noise_seed": 11, "sample_period": 1e-3, "kp": 0.25}
    run = harness.run_loop([CONFIG / "point_A.yaml"], 2.2, overrides=ext, log_dir=tmp_path)
    disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2, 1.4e-2)
    control = ControlParameters(1e-3, 0.25, kd=5e-5, input_delay=6.5e-4, position_quantum=q)
    ref = simulate(disk, control, InitialState(0.4), 2.2, position_noise=2e-6, noise_seed=11)
    # what the collector and the nodes last reported, then the logs (a truncated repr would hide the counts)
    assert run.completed, (len(s.stamps), {k: {n: v.get(n) for n in ('sample', 'finished', 'n_samples',
                                                               'samples_missed', 'commands')}
                                          for k, v in run.status.items()}, run.outputs)
    s = run.samples
    assert len(s.x) == ref.n_samples >= 2000
    assert float(np.max(np.abs(np.asarray(s.x) - ref.measured))) <= 1e-12
    assert np.array_equal(np.array([c[0] for c in run.commands]), ref.u)
    assert ref.n_reversals >= 2  # it moved and reversed: the extensions were exercised
    mon = run.monitor
    assert mon["theory_kp_cr_method"] == "simulated" and mon["theory_delay_source"] == "configured"
    assert mon["theory_delay"] == pytest.approx(6.5e-4)
    plant = run.status["plant: disk_joint"]
    assert plant["input_delay"] == pytest.approx(6.5e-4) and plant["guard"] == "ok"
