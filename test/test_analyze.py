"""``sdfric analyze``: same verdict as the estimator on the arrays, foreign bags, theory, bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from sdfric_ros.bags.analysis import analyze_bag
from sdfric_ros.bags import JOINT_STATE, BagWriter, write_trajectory_bag
from sdfric_ros.cli.main import main
from sdfric_ros.core.config import load_config
from sdfric_ros.core.envelope import estimate_envelope
from sdfric_ros.core.simulator import simulate

TS = get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope="module")
def point_a():
    cfg = load_config()
    pt = cfg.point("A")
    run = simulate(cfg.disk, cfg.control(pt), cfg.initial, cfg.duration)
    params = {"kp": pt.kp, "sample_period": pt.sample_period, "inertia": cfg.disk.inertia,
              "viscous_damping": cfg.disk.viscous_damping, "coulomb_friction": cfg.disk.coulomb_friction,
              "setpoint": cfg.setpoint, "initial_position": cfg.initial.position, "joint_name": "disk_joint"}
    return cfg, pt, run, params


@pytest.fixture(scope="module")
def bag_a(point_a, tmp_path_factory):
    _, _, run, params = point_a
    return write_trajectory_bag(tmp_path_factory.mktemp("bags"), run.t, run.x, run.v, run.u, parameters=params,
                                name="point_A", t0_ns=1_700_000_000 * 10**9)


def _cli(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_recorded_point_a_gives_the_estimator_verdict_on_the_arrays(point_a, bag_a, capsys):
    _, _, run, _ = point_a
    ref = estimate_envelope(run.t, run.x)
    a = analyze_bag(bag_a)
    assert a.estimate.envelope == ref.envelope == "concave"
    assert a.estimate.amplitudes == pytest.approx(ref.amplitudes, abs=1e-9)  # ns-rounded stamps vs run.t
    assert a.estimate.r == pytest.approx(ref.r, rel=1e-9) and a.estimate.c == pytest.approx(ref.c, rel=1e-9)
    assert a.estimate.t_rest == pytest.approx(ref.t_rest, abs=1e-9)
    assert a.sampling["n_samples"] == run.n_samples and a.sampling["dt_mean"] == pytest.approx(0.002)
    assert a.sampling["dt_jitter"] < 1e-9 and not a.truncated
    rc, out, err = _cli(capsys, "analyze", str(bag_a), "--json")
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert d["envelope"] == "concave" and d["r"] == pytest.approx(ref.r, rel=1e-9)
    assert d["delta"] == pytest.approx(ref.delta, rel=1e-9)
    assert d["fc"] == pytest.approx(0.5 * ref.delta, rel=1e-9)
    assert d["limit_cycle_amplitude"] == pytest.approx(ref.limit_cycle_amplitude, rel=1e-9)


def test_theory_from_the_recorded_diagnostics_agrees(bag_a, point_a, capsys):
    cfg, pt, _, _ = point_a
    rc, out, _ = _cli(capsys, "analyze", str(bag_a))
    assert rc == 0
    assert "theory (diagnostics)" in out and "agrees with theory: yes" in out
    assert "envelope: concave" in out and "fC = kp Delta" in out and "jitter" in out
    d = json.loads(_cli(capsys, "analyze", str(bag_a), "--json")[1])
    assert d["theory"]["envelope"] == "concave" and d["agrees"] is True
    assert d["theory"]["delta"] == pytest.approx(cfg.disk.coulomb_friction / pt.kp)
    # identified friction close to the true fC (the point of the exercise)
    assert d["fc"] == pytest.approx(cfg.disk.coulomb_friction, rel=0.02)


def test_diagnostics_are_read_tolerantly(tmp_path):
    from sdfric_ros.bags.analysis import diagnostics_parameters
    from sdfric_ros.bags import DIAGNOSTIC_ARRAY, encode_diagnostic_array, read_bag
    with BagWriter(tmp_path, name="diag") as w:
        w.add_topic("/diagnostics", DIAGNOSTIC_ARRAY)
        w.write("/diagnostics", encode_diagnostic_array(0.0, [
            {"name": "controller", "values": {"kp": "0.3 N m/rad", "theory.sample_period": "1.5e-3",
                                              "envelope": "concave", "coulomb_friction": "n/a"}},
            {"name": "monitor", "values": {"monitor/inertia": "7.58e-5", "joint_name": "disk_joint"}}]), 1)
        w.write("/diagnostics", encode_diagnostic_array(1.0, [{"name": "c", "values": {"kp": "0.5"}}]), 2)
        w.write("/diagnostics", b"\x00\x01\x00\x00garbage", 3)  # a malformed message is skipped
    p = diagnostics_parameters(read_bag(w.path))
    assert p == {"kp": 0.5, "sample_period": 1.5e-3, "inertia": 7.58e-5, "joint_name": "disk_joint"}


def test_recorded_estimator_settings_are_used(tmp_path, point_a):
    _, _, run, _ = point_a
    coarse = write_trajectory_bag(tmp_path, run.t, run.x, run.v, name="coarse", parameters={"hysteresis_setting": 0.05})
    ref = estimate_envelope(run.t, run.x, hysteresis=0.05)
    a = analyze_bag(coarse)
    assert len(ref.amplitudes) != len(estimate_envelope(run.t, run.x).amplitudes)
    assert a.estimate.amplitudes == pytest.approx(ref.amplitudes, abs=1e-9)  # ns-rounded stamps vs run.t


def test_theory_from_config(tmp_path, point_a, capsys):
    cfg, pt, run, _ = point_a
    bare = write_trajectory_bag(tmp_path, run.t, run.x, run.v, run.u, name="no_diagnostics")
    rc, out, _ = _cli(capsys, "analyze", str(bare))
    assert rc == 0 and "theory: not computed" in out
    rc, out, _ = _cli(capsys, "analyze", str(bare), "--config", cfg.source, "--point", "A", "--json")
    d = json.loads(out)
    assert rc == 0 and d["agrees"] is True and d["kp"] == pt.kp and d["parameters_source"].startswith("config")
    rc, _, err = _cli(capsys, "analyze", str(bare), "--config", cfg.source)
    assert rc == 2 and err.count("\n") == 1 and "--point" in err
    params = tmp_path / "params.yaml"
    params.write_text("/**:\n  ros__parameters:\n    inertia: 7.58e-5\n    viscous_damping: 1.0e-4\n"
                      "    coulomb_friction: 1.05e-2\n    sample_period: 2.0e-3\n    kp: 0.5\n")
    d = json.loads(_cli(capsys, "analyze", str(bare), "--config", str(params), "--json")[1])
    assert d["agrees"] is True and d["theory"]["tau"] == 2.0e-3


def test_bag_written_by_rosbags_analyses_like_the_arrays(tmp_path, point_a):
    _, _, run, _ = point_a
    JointState = TS.types[JOINT_STATE]
    Header, Time = TS.types["std_msgs/msg/Header"], TS.types["builtin_interfaces/msg/Time"]
    path = tmp_path / "by_rosbags"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/robot/joint_states", JOINT_STATE, typestore=TS)
        for t, x, v in zip(run.t.tolist(), run.x.tolist(), run.v.tolist()):
            sec = int(t)
            msg = JointState(header=Header(stamp=Time(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id=""),
                             name=["other_joint", "disk_joint"], position=np.array([1.0, x]),
                             velocity=np.array([0.0, v]), effort=np.array([0.0, 0.0]))
            writer.write(conn, int(round(t * 1e9)) + 5, TS.serialize_cdr(msg, JOINT_STATE))
    assert list(path.glob("*.mcap"))
    a = analyze_bag(path, joint="disk_joint")
    ref = estimate_envelope(run.t, run.x)
    assert a.topic == "/robot/joint_states" and a.estimate.envelope == ref.envelope
    assert a.estimate.r == pytest.approx(ref.r, rel=1e-9) and a.estimate.c == pytest.approx(ref.c, rel=1e-9)
    b = analyze_bag(path, joint="other_joint")
    assert b.estimate.envelope == "rest"


def test_plot_is_written(bag_a, tmp_path, capsys):
    png = tmp_path / "a.png"
    rc, out, _ = _cli(capsys, "analyze", str(bag_a), "--plot", str(png))
    assert rc == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"wrote {png}" in out
    rc, _, err = _cli(capsys, "analyze", str(bag_a), "--plot", str(tmp_path / "no" / "dir" / "a.png"))
    assert rc == 2 and err.startswith("sdfric: error: --plot") and err.count("\n") == 1


def test_truncated_bag_analyses_the_readable_part(point_a, tmp_path, capsys):
    _, _, run, _ = point_a
    bag = write_trajectory_bag(tmp_path, run.t, run.x, run.v, run.u, name="chunked", chunk_size=16 * 1024)
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    rc, out, err = _cli(capsys, "analyze", str(cut), "--json")
    d = json.loads(out)
    assert rc == 0 and d["truncated"] is True and 0 < d["n_messages"] < 2501
    rc, out, _ = _cli(capsys, "analyze", str(cut))
    assert "TRUNCATED" in out


def _bad(tmp_path: Path) -> dict[str, list[str]]:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    rnd = tmp_path / "random.mcap"
    rnd.write_bytes(os.urandom(4096))
    no_js_dir = tmp_path / "nojs"
    with BagWriter(no_js_dir, name="bag") as w:
        w.add_topic("/effort_controller/commands", "std_msgs/msg/Float64MultiArray")
        w.write("/effort_controller/commands", bytes(TS.serialize_cdr(
            TS.types["std_msgs/msg/Float64MultiArray"](layout=TS.types["std_msgs/msg/MultiArrayLayout"](
                dim=[], data_offset=0), data=np.array([0.1])), "std_msgs/msg/Float64MultiArray")), 1)
    t = np.arange(200) * 0.002
    good = write_trajectory_bag(tmp_path, t, 0.4 * np.cos(40 * t), 0 * t, name="good")
    head = tmp_path / "head.mcap"
    head.write_bytes(next(good.glob("*.mcap")).read_bytes()[:60])
    empty_dir = tmp_path / "emptydir"
    empty_dir.mkdir()
    from mcap.writer import Writer as McapWriter
    ros1 = tmp_path / "ros1.mcap"
    with open(ros1, "wb") as fh:
        mw = McapWriter(fh)
        mw.start(profile="ros1", library="test")
        mw.finish()
    return {
        "missing path": [str(tmp_path / "nope")],
        "empty file": [str(empty)],
        "random bytes": [str(rnd)],
        "truncated MCAP": [str(head)],
        "bag without JointState": [str(no_js_dir / "bag")],
        "joint name absent": [str(good), "--joint", "elbow"],
        "topic absent": [str(good), "--topic", "/nope"],
        "directory without mcap": [str(empty_dir)],
        "wrong profile": [str(ros1)],
    }


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    expected_words = {"missing path": "does not exist", "empty file": "empty", "random bytes": "not an MCAP",
                      "truncated MCAP": "truncated", "bag without JointState": "no sensor_msgs/msg/JointState",
                      "joint name absent": "'elbow' is not in", "topic absent": "not in the bag",
                      "directory without mcap": "no .mcap", "wrong profile": "profile 'ros1'"}
    for case, argv in _bad(tmp_path).items():
        rc, out, err = _cli(capsys, "analyze", *argv)
        assert rc == 2, case
        assert out == "", case
        assert err.startswith("sdfric: error: ") and err.count("\n") == 1, (case, err)
        assert expected_words[case] in err, (case, err)
        assert "Traceback" not in err


def test_analyze_runs_without_rclpy(bag_a):
    """The analyze path must not import rclpy (it runs on machines without ROS)."""
    code = ("import sys; sys.modules['rclpy'] = None\n"
            "from sdfric_ros.cli.main import main\n"
            f"sys.exit(main(['analyze', {str(bag_a)!r}, '--json']))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["envelope"] == "concave"
