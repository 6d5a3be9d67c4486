"""ROS integration: the recorder on a live graph counts every message; replay publishes a bag faithfully.

Each graph runs on its own ROS_DOMAIN_ID (the locking ``domain`` fixture) with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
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

from ros_helpers import PUBLISHER, SUBSCRIBER, rclpy_available
from sdfric_ros.ros.harness import ros_env
from sdfric_ros.bags.analysis import analyze_bag
from sdfric_ros.bags import decode_joint_state, read_bag, write_trajectory_bag
from sdfric_ros.core.config import load_config
from sdfric_ros.core.envelope import estimate_envelope
from sdfric_ros.core.simulator import simulate

pytestmark = pytest.mark.skipif(not rclpy_available(), reason="rclpy and the message packages are not installed")


def test_recorder_records_every_message_of_a_publisher_in_another_process(tmp_path, domain):
    env = ros_env(domain)
    n = 3000
    rec = subprocess.Popen([sys.executable, "-m", "sdfric_ros.ros.recorder", "--ros-args", "-p", f"bag_dir:={tmp_path}",
                            "-p", "record_topics:=['/joint_states', '/diagnostics']", "-p", "flush_period:=0.25"],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pub = subprocess.run([sys.executable, "-c", PUBLISHER, str(n), "0.002"], env=env, capture_output=True,
                             text=True, timeout=180)
        assert pub.returncode == 0, pub.stderr
        assert pub.stdout.split() == ["published", str(n), "acked", "True"]
    finally:
        rec.send_signal(signal.SIGTERM)
        out, err = rec.communicate(timeout=60)
    assert rec.returncode == 0, err
    path = Path(out.split("bag: ", 1)[1].split()[0])
    bag = read_bag(path)
    assert not bag.truncated
    msgs = bag.messages["/joint_states"]
    assert [int(decode_joint_state(d).effort[0]) for _, d in msgs] == list(range(n))
    assert bag.topics["/diagnostics"].count == 0
    stamps = [decode_joint_state(d).stamp for _, d in msgs]
    assert np.allclose(np.diff(stamps), 0.002)
    assert all(a <= b for a, b in zip([t for t, _ in msgs], [t for t, _ in msgs][1:]))  # receive times
    a = analyze_bag(path)
    assert a.n_messages == n and a.sampling["dt_mean"] == pytest.approx(0.002)


def test_recorder_parameters_and_unwritable_bag_dir_in_a_node(tmp_path, monkeypatch, domain):
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from sdfric_ros.ros.node import ParameterizedNode
    from sdfric_ros.ros.params import RECORDING, SPECS
    from sdfric_ros.ros.recorder import BagRecorder

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    nodes = []

    def node(name: str, **overrides):
        n = ParameterizedNode(name, RECORDING, context=ctx,
                              parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        nodes.append(n)
        return n
    try:
        plain = node("plain_monitor")
        assert {n: plain.get_parameter(n).value for n in RECORDING} == {n: SPECS[n].default for n in RECORDING}
        assert all(plain.describe_parameter(n).read_only for n in RECORDING)
        assert BagRecorder.from_parameters(plain) is None  # record defaults to false
        errors = []
        rec = BagRecorder.from_parameters(node("monitor", record=True, bag_dir=str(blocker)), on_error=errors.append)
        assert rec is not None and rec.writer is None and len(errors) == 1
        status = rec.status()
        assert status["recording"] == "false" and "cannot be written" in status["bag_error"]
        rec.close()  # harmless
        ok = node("monitor2", record=True, bag_dir=str(tmp_path / "bags"), compression="none")
        ok.create_publisher(JointState, "/joint_states", QoSProfile(depth=7, reliability=ReliabilityPolicy.BEST_EFFORT))
        rec2 = BagRecorder.from_parameters(ok)
        assert rec2.error is None and rec2.status()["recording"] == "true"
        rec2.close()
        bag = read_bag(rec2.bag_path)
        assert set(bag.topics) == {"/joint_states", "/effort_controller/commands", "/diagnostics"}
        meta = bag.metadata["topics_with_message_count"]
        offered = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"] for t in meta}
        # the publisher's QoS as the graph reports it (DDS does not carry history/depth), as rosbag2 records it
        assert offered["/joint_states"][0]["reliability"] == "best_effort"
        assert offered["/diagnostics"][0]["reliability"] == "reliable"  # no publisher: the default
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.shutdown(context=ctx)


def test_replay_publishes_every_message_and_a_subscriber_gets_the_analyze_verdict(tmp_path, domain):
    cfg = load_config()
    pt = cfg.point("A")
    run = simulate(cfg.disk, cfg.control(pt), cfg.initial, cfg.duration)
    bag = write_trajectory_bag(tmp_path, run.t, run.x, run.v, run.u, name="a", compression="none",
                               chunk_size=8192, max_bag_size=86016,  # a split bag, replayed as one
                               parameters={"kp": pt.kp, "sample_period": pt.sample_period})
    env = ros_env(domain)
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, str(run.n_samples)], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        assert sub.stdout.readline().strip() == "ready"
        rep = subprocess.run([sys.executable, "-m", "sdfric_ros.ros.replay", str(bag), "--rate", "10", "--clock",
                              "--wait-subscribers", "1", "--wait-timeout", "120"], env=env, capture_output=True,
                             text=True, timeout=300)
        assert rep.returncode == 0, rep.stderr
        assert f"published {run.n_samples + 1} messages" in rep.stderr  # joint states + one diagnostics
        out, err = sub.communicate(timeout=120)
    finally:
        if sub.poll() is None:
            sub.kill()
            sub.wait()
    got = json.loads(out.strip().splitlines()[-1])
    assert len(read_bag(bag).files) >= 3
    assert got["count"] == run.n_samples
    assert got["stamps"] == [int(round(t * 1e9)) for t in run.t.tolist()]
    assert got["clocks"] > 0 and got["clock_monotonic"]
    live = estimate_envelope(np.asarray(got["stamps"]) * 1e-9, np.asarray(got["positions"]))
    offline = analyze_bag(bag).estimate
    assert live.envelope == offline.envelope == "concave"
    assert live.r == pytest.approx(offline.r, rel=1e-12) and live.c == pytest.approx(offline.c, rel=1e-12)


def test_replay_bad_input_is_one_line(tmp_path, domain):
    env = ros_env(domain)
    for argv, words in ((["/no/such/bag"], "does not exist"), ([str(tmp_path), "--rate", "-2"], "--rate"),
                        ([str(tmp_path), "--ack-timeout", "nan"], "--ack-timeout = nan must be in [0, 86400] s"),
                        ([str(tmp_path), "--ack-timeout=-1"], "--ack-timeout")):
        r = subprocess.run([sys.executable, "-m", "sdfric_ros.ros.replay", *argv], env=env, capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 2 and r.stderr.startswith("replay: error: ") and r.stderr.count("\n") == 1, r.stderr
        assert words in r.stderr


def _metadata_count(bag: Path) -> int:
    import yaml
    try:
        return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["message_count"]
    except (OSError, TypeError, KeyError):
        return 0


def test_sigkilled_recorder_keeps_everything_older_than_flush_period(tmp_path, domain):
    env = ros_env(domain)
    n = 1500
    rec = subprocess.Popen([sys.executable, "-m", "sdfric_ros.ros.recorder", "--ros-args", "-p", f"bag_dir:={tmp_path}",
                            "-p", "record_topics:=['/joint_states']", "-p", "flush_period:=0.1"],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = Path(rec.stdout.readline().split("bag: ", 1)[1].strip())
        pub = subprocess.run([sys.executable, "-c", PUBLISHER, str(n), "0.002"], env=env, capture_output=True,
                             text=True, timeout=180)
        assert pub.returncode == 0, pub.stderr
        # every message was acknowledged by the recorder's reader: wait until metadata.yaml has them all
        deadline = time.monotonic() + 60
        while _metadata_count(path) < n:
            assert time.monotonic() < deadline and rec.poll() is None
            time.sleep(0.02)
    finally:
        rec.kill()
        rec.communicate(timeout=60)
    bag = read_bag(path)
    assert bag.truncated  # no summary: the process never closed the file
    assert [int(decode_joint_state(d).effort[0]) for _, d in bag.messages["/joint_states"]] == list(range(n))
    a = analyze_bag(path)
    assert a.truncated and a.n_messages == n
