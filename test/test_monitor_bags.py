"""The monitor records the loop: bag = offline simulation, analyze = monitor, replay = analyze, kill safety.

Nodes run as separate processes on an isolated domain (sdfric_ros.ros.harness).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sdfric_ros.ros import harness
from sdfric_ros.bags import decode_diagnostic_array, decode_joint_state, read_bag
from sdfric_ros.core.config import load_config
from sdfric_ros.core.simulator import simulate

from conftest import CONFIG

pytestmark = pytest.mark.timeout(240)


def _bag(bag_dir: Path) -> Path:
    (bag,) = sorted(bag_dir.iterdir())
    return bag


def _analyze_json(bag: Path) -> dict:
    proc = subprocess.run([sys.executable, "-m", "sdfric_ros", "analyze", str(bag), "--json"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_recorded_lockstep_equals_simulation_and_analyze_equals_monitor(tmp_path):
    bag_dir = tmp_path / "bags"
    # recorded the rosbag2 way, split into files of at least 86016 bytes
    split = {"record": True, "bag_dir": str(bag_dir), "compression": "none", "chunk_size": 16384,
             "max_bag_size": 86016}
    run = harness.run_loop([CONFIG / "point_A.yaml"], 2.0, overrides=split,
                           log_dir=tmp_path / "logs")
    assert run.completed, run.outputs
    assert run.returncodes["monitor"] == 0  # SIGTERM: clean exit, bag finalized
    bag = _bag(bag_dir)
    contents = read_bag(bag)
    assert not contents.truncated
    states = [decode_joint_state(d) for _, d in contents.messages["/joint_states"]]
    config = load_config(CONFIG / "point_A.yaml")
    (p,) = config.points.values()
    ref = simulate(config.disk, config.control(p), config.initial, 2.0)
    x_by_stamp = {round(s.stamp / p.sample_period): s.position[s.name.index("disk_joint")] for s in states}
    assert sorted(x_by_stamp) == list(range(ref.n_samples))  # every state published is in the bag
    assert np.max(np.abs(np.array([x_by_stamp[j] for j in range(ref.n_samples)]) - ref.x)) <= 1e-12
    counts = {topic: len(msgs) for topic, msgs in contents.messages.items()}
    assert counts["/effort_controller/commands"] == len(run.commands) == ref.n_samples
    plant = run.status["plant: disk_joint"]
    assert counts["/joint_states"] == ref.n_samples + plant["resends"]  # a re-sent waiting state is recorded too
    # the last message is the monitor's final status, written after it counted everything received before it
    last = decode_diagnostic_array(contents.messages["/diagnostics"][-1][1])
    (final,) = [st for st in last if st["name"] == "monitor: disk_joint"]
    assert int(final["values"]["bag_messages_received"]) == sum(counts.values()) - 1
    # metadata.yaml counts match the MCAP files, which are several
    meta = contents.metadata
    assert len(meta["files"]) == len(contents.files) >= 2
    assert sum(f["message_count"] for f in meta["files"]) == meta["message_count"]
    assert meta["message_count"] == sum(counts.values())
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]} == counts
    # sdfric analyze reads the loop parameters from the recorded diagnostics and gives the monitor's verdict
    res = _analyze_json(bag)
    mon = run.monitor
    assert res["envelope"] == mon["envelope"] == "concave"
    assert res["r"] == pytest.approx(mon["r"], rel=1e-12) and res["c"] == pytest.approx(mon["c"], rel=1e-12)
    assert res["parameters_source"] == "diagnostics" and res["agrees"] is True


def test_replayed_bag_gives_the_monitor_the_analyze_verdict(tmp_path):
    # record point D, then replay its states and commands into a fresh monitor
    bag_dir = tmp_path / "bags"
    run = harness.run_loop([CONFIG / "point_D.yaml"], 1.0, overrides={"record": True, "bag_dir": str(bag_dir)},
                           log_dir=tmp_path / "logs")
    assert run.completed, run.outputs
    bag = _bag(bag_dir)
    expected = _analyze_json(bag)
    with harness.allocate_domain() as domain:
        env = harness.ros_env(domain.id)
        collector = harness.Collector(domain.id, states=False)
        monitor = harness.start("monitor", harness.node_command("monitor", [CONFIG / "point_D.yaml"],
                                                                {"time_mode": "realtime"}), env, tmp_path)
        replay = None
        try:
            collector.spin_until(lambda: collector.node.count_subscribers("/joint_states") >= 1, 60, [monitor])
            replay = harness.start("replay", [sys.executable, "-m", "sdfric_ros.ros.replay", str(bag), "--rate", "0",
                                              "--topics", "/joint_states", "/effort_controller/commands",
                                              "--wait-subscribers", "1"], env, tmp_path)
            n = expected["sampling"]["n_samples"]

            def seen() -> bool:
                mon = next((v for k, v in collector.status.items() if k.startswith("monitor:")), {})
                return mon.get("n_samples", 0) >= n
            assert collector.spin_until(seen, 120, [monitor]), monitor.output() + replay.output()
            mon = next(v for k, v in collector.status.items() if k.startswith("monitor:"))
        finally:
            for proc in (replay, monitor):
                if proc is not None:
                    proc.terminate()
            collector.close()
    assert mon["envelope"] == expected["envelope"] == "linear"
    assert mon["r"] == pytest.approx(expected["r"], rel=1e-12)
    assert mon["c"] == pytest.approx(expected["c"], rel=1e-12)


def _flushed_states(bag_dir: Path) -> int:
    """/joint_states messages the (only) bag's metadata.yaml lists as written; 0 before there is one."""
    import yaml
    files = list(bag_dir.glob("*/metadata.yaml")) if bag_dir.exists() else []
    if not files:
        return 0
    info = yaml.safe_load(files[0].read_text())["rosbag2_bagfile_information"]
    return sum(t["message_count"] for t in info["topics_with_message_count"]
               if t["topic_metadata"]["name"] == "/joint_states")


def test_sigkill_of_recording_monitor_keeps_flushed_data(tmp_path):
    bag_dir = tmp_path / "bags"
    with harness.allocate_domain() as domain:
        env = harness.ros_env(domain.id)
        over = {"time_mode": "sim", "record": True, "bag_dir": str(bag_dir), "flush_period": 0.2}
        mon = harness.start("monitor", harness.node_command("monitor", [CONFIG / "point_A.yaml"], over), env, tmp_path)
        ctrl = harness.start("controller", harness.node_command("controller", [CONFIG / "point_A.yaml"], over),
                             env, tmp_path)
        plant = harness.start("plant", harness.node_command("plant", [CONFIG / "point_A.yaml"],
                                                            {**over, "sim_duration": 1000.0}),
                              env, tmp_path)
        try:
            flushed = 0  # the states metadata.yaml says are on disk: wait for a few flushes of a running loop
            deadline = time.monotonic() + 120
            while flushed < 500:
                assert time.monotonic() < deadline and mon.popen.poll() is None, mon.output()[-2000:]
                flushed = _flushed_states(bag_dir)
                time.sleep(0.05)
            mon.popen.send_signal(signal.SIGKILL)
            mon.popen.wait(10)
        finally:
            for proc in (plant, ctrl, mon):
                proc.terminate()
    bag = _bag(bag_dir)
    contents = read_bag(bag)
    assert len(contents.messages["/joint_states"]) >= flushed  # everything flushed survived the kill
    proc = subprocess.run([sys.executable, "-m", "sdfric_ros", "analyze", str(bag)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "TRUNCATED" in proc.stdout and "Traceback" not in proc.stderr


def test_unwritable_bag_dir_is_a_diagnostic_not_a_crash(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with harness.allocate_domain() as domain:
        env = harness.ros_env(domain.id)
        collector = harness.Collector(domain.id, states=False)
        mon = harness.start("monitor", harness.node_command(
            "monitor", [CONFIG / "point_A.yaml"], {"record": True, "bag_dir": str(blocker / "bags")}), env, tmp_path)
        try:
            def reported() -> bool:
                st = next((v for k, v in collector.status.items() if k.startswith("monitor:")), {})
                return bool(st.get("bag_error"))
            assert collector.spin_until(reported, 60, [mon]), mon.output()
            st = next(v for k, v in collector.status.items() if k.startswith("monitor:"))
            assert st["level"] == 2 and "recording failed" in st["message"]
            assert mon.popen.poll() is None  # still running
        finally:
            assert mon.terminate() < 5.0
            collector.close()
    assert mon.popen.returncode == 0
    assert "Traceback" not in mon.output()
