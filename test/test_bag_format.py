"""Bag format round trips: our writer against rosbags and mcap + mcap_ros2; the CDR codecs against rosbags."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from sdfric_ros.bags import (DIAGNOSTIC_ARRAY, JOINT_STATE, BagError, BagWriter, JointStateSample,
                            decode_diagnostic_array, decode_joint_state, encode_diagnostic_array,
                            encode_joint_state, joint_state_encoder, message_definition, read_bag,
                            type_description_hash)

TS = get_typestore(Stores.ROS2_JAZZY)
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"


def _float_array(values: list[float]) -> bytes:
    M = TS.types[FLOAT64_MULTI_ARRAY]
    L = TS.types["std_msgs/msg/MultiArrayLayout"]
    return bytes(TS.serialize_cdr(M(layout=L(dim=[], data_offset=0), data=np.array(values)), FLOAT64_MULTI_ARRAY))


def _random_joint_state(rng: random.Random) -> JointStateSample:
    n = rng.randint(0, 4)
    names = tuple(rng.choice(["disk_joint", "j", "joint_with_a_long_name", ""]) + str(i) for i in range(n))
    arr = lambda: tuple(rng.uniform(-10, 10) for _ in range(n)) if rng.random() < 0.8 else ()  # noqa: E731
    return JointStateSample(rng.randint(0, 10**6) + rng.randint(0, 999_999_999) * 1e-9, names, arr(), arr(), arr(),
                            frame_id=rng.choice(["", "base", "a_frame"]))


def test_joint_state_codec_matches_rosbags_both_ways():
    rng = random.Random(1)
    for _ in range(300):
        msg = _random_joint_state(rng)
        cdr = encode_joint_state(msg)
        ref = TS.deserialize_cdr(cdr, JOINT_STATE)
        assert bytes(TS.serialize_cdr(ref, JOINT_STATE)) == cdr
        for data in (cdr, bytes(TS.serialize_cdr(ref, JOINT_STATE, little_endian=False))):
            dec = decode_joint_state(data)
            assert dec.name == tuple(ref.name)
            assert dec.frame_id == ref.header.frame_id
            assert dec.position == tuple(ref.position.tolist())
            assert dec.velocity == tuple(ref.velocity.tolist())
            assert dec.effort == tuple(ref.effort.tolist())
            assert dec.stamp == ref.header.stamp.sec + ref.header.stamp.nanosec * 1e-9


def test_fast_joint_state_encoder_is_byte_identical():
    rng = random.Random(2)
    for names in [(), ("disk_joint",), ("a", "bb", "ccc")]:
        enc = joint_state_encoder(names, frame_id="f")
        for _ in range(50):
            vals = [tuple(rng.uniform(-5, 5) for _ in names) for _ in range(3)]
            t = rng.uniform(0, 1e5)
            assert enc(t, *vals) == encode_joint_state(JointStateSample(t, names, *vals, frame_id="f"))


def test_read_many_is_read_one_by_one_and_refuses_another_layout():
    from sdfric_ros.bags.joint_reader import JointReader
    enc = joint_state_encoder(("a", "disk_joint"), nanoseconds=True)
    msgs = [enc(10**9 * k + 7, (0.1 * k, -0.5 * k), (1.0, 2.0 * k), (3.0, -k)) for k in range(300)]
    reader = JointReader("disk_joint")
    assert reader.read_many(msgs) is None  # no layout read yet
    reader.read(msgs[0])
    batch = reader.read_many(msgs[1:])
    one = [JointReader("disk_joint").read(m) for m in msgs[1:]]
    assert batch.stamps_ns == [r.stamp_ns for r in one] and batch.position == [r.position for r in one]
    assert batch.velocity == [r.velocity for r in one] and batch.effort == [r.effort for r in one]
    renamed = joint_state_encoder(("b", "disk_joint"), nanoseconds=True)(5, (0.0, 1.0), (0.0, 0.0), (0.0, 0.0))
    framed = joint_state_encoder(("a", "disk_joint"), "f", nanoseconds=True)(5, (0.0, 1.0), (0.0, 0.0), (0.0, 0.0))
    fewer = encode_joint_state(JointStateSample(1.0, ("a", "disk_joint"), (0.0, 1.0), (0.0, 0.0), ()))
    short = encode_joint_state(JointStateSample(1.0, ("a", "disk_joint"), (0.0,), (0.0, 0.0), (0.0, 0.0)))
    for odd in (renamed, framed, fewer, short, msgs[3][:-8], b"\x00\x00" + msgs[3][2:]):
        assert reader.read_many([msgs[2], odd, msgs[3]]) is None, odd
    plain = [encode_joint_state(JointStateSample(k, ("disk_joint",), (float(k),), (), (2.0,))) for k in range(3)]
    r2 = JointReader("disk_joint")
    r2.read(plain[0])
    assert r2.read_many(plain[1:]) == ([1_000_000_000, 2_000_000_000], [1.0, 2.0], None, [2.0, 2.0])  # no velocity


def test_diagnostic_array_codec_matches_rosbags():
    statuses = [{"level": 0, "name": "monitor: envelope", "message": "concave", "hardware_id": "disk",
                 "values": {"kp": "0.5", "sample_period": "0.002", "envelope": "concave"}},
                {"level": 2, "name": "x", "message": "", "hardware_id": "", "values": {}}]
    cdr = encode_diagnostic_array(12.25, statuses)
    ref = TS.deserialize_cdr(cdr, DIAGNOSTIC_ARRAY)
    assert bytes(TS.serialize_cdr(ref, DIAGNOSTIC_ARRAY)) == cdr
    assert [s.name for s in ref.status] == ["monitor: envelope", "x"]
    assert {kv.key: kv.value for kv in ref.status[0].values}["kp"] == "0.5"
    assert decode_diagnostic_array(bytes(TS.serialize_cdr(ref, DIAGNOSTIC_ARRAY, little_endian=False))) == statuses


def test_decoder_rejects_garbage():
    with pytest.raises(ValueError):
        decode_joint_state(b"\x07\x07\x00\x00abc")
    with pytest.raises(ValueError):
        decode_joint_state(encode_joint_state(JointStateSample(1.0, ("a",), (1.0,), (), ()))[:-5])


def test_message_definitions_are_rosbag2_concatenations_of_installed_msg_files():
    text = message_definition(JOINT_STATE)
    parts = text.split("\n" + "=" * 80 + "\n")
    assert [p.splitlines()[0] for p in parts[1:]] == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert "float64[] position" in parts[0] and "std_msgs/Header header" in parts[0]
    diag = message_definition(DIAGNOSTIC_ARRAY)
    assert [ln for ln in diag.splitlines() if ln.startswith("MSG: ")] == [
        "MSG: diagnostic_msgs/DiagnosticStatus", "MSG: diagnostic_msgs/KeyValue", "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time"]
    assert type_description_hash(JOINT_STATE) == TS.hash_rihs01(JOINT_STATE)
    with pytest.raises(BagError, match="not installed"):
        message_definition("no_such_msgs/msg/Nothing")


def _write_sample_bag(tmp_path, compression: str, n: int = 5000):
    js = [encode_joint_state(JointStateSample(k * 0.002, ("disk_joint",), (math.cos(k * 0.01),), (float(k),), (0.5,)))
          for k in range(n)]
    cmds = [_float_array([0.01 * k]) for k in range(n // 2)]
    diag = [encode_diagnostic_array(k * 1.0, [{"name": "m", "values": {"kp": "0.5"}}]) for k in range(3)]
    with BagWriter(tmp_path, compression=compression, chunk_size=64 * 1024) as w:
        w.add_topic("/joint_states", JOINT_STATE)
        w.add_topic("/effort_controller/commands", FLOAT64_MULTI_ARRAY)
        w.add_topic("/diagnostics", DIAGNOSTIC_ARRAY)
        for k, d in enumerate(js):
            w.write("/joint_states", d, 10**9 + k * 2_000_000, 10**9 + k * 2_000_000 - 5)
            if k % 2 == 0:
                w.write("/effort_controller/commands", cmds[k // 2], 10**9 + k * 2_000_000 + 1000)
            if k % 2000 == 0:
                w.write("/diagnostics", diag[k // 2000], 10**9 + k * 2_000_000 + 2000)
    assert w.error is None
    expected = {"/joint_states": js, "/effort_controller/commands": cmds, "/diagnostics": diag}
    return w, expected


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_our_bag_reads_with_rosbags_message_for_message(tmp_path, compression):
    w, expected = _write_sample_bag(tmp_path, compression)
    got: dict[str, list[bytes]] = {t: [] for t in expected}
    with AnyReader([w.path], default_typestore=TS) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            "/joint_states": JOINT_STATE, "/effort_controller/commands": FLOAT64_MULTI_ARRAY,
            "/diagnostics": DIAGNOSTIC_ARRAY}
        assert {c.topic: c.msgcount for c in reader.connections} == {t: len(v) for t, v in expected.items()}
        for conn, _t, raw in reader.messages():
            got[conn.topic].append(bytes(raw))
            if conn.topic == "/joint_states" and len(got[conn.topic]) == 7:
                msg = reader.deserialize(raw, conn.msgtype)
                assert msg.name == ["disk_joint"] and msg.velocity[0] == 6.0
        qos = reader.connections[0].ext.offered_qos_profiles
        assert qos and qos[0].reliability.name.lower() == "reliable"
    assert got == expected


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_our_bag_reads_with_mcap_ros2_and_metadata_counts_match(tmp_path, compression):
    w, expected = _write_sample_bag(tmp_path, compression)
    with open(w.mcap_path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        for c in summary.channels.values():
            qos = yaml.safe_load(c.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] == "reliable" and qos[0]["history"] == "keep_last"
            assert c.metadata["topic_type_hash"] == TS.hash_rihs01(summary.schemas[c.schema_id].name)
        positions, raws = [], {t: [] for t in expected}
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            raws[channel.topic].append(message.data)
            if channel.topic == "/joint_states":
                positions.append(decoded.position[0])
                assert message.publish_time == message.log_time - 5
        assert raws == expected
        assert positions == [decode_joint_state(d).position[0] for d in expected["/joint_states"]]
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert yaml.safe_load(meta["rosbag2"]["serialized_metadata"])["message_count"] == \
            sum(len(v) for v in expected.values())
    info = yaml.safe_load((w.path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [w.mcap_path.name] and w.mcap_path.name == f"{w.path.name}_0.mcap"
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {t: len(v) for t, v in expected.items()}
    assert info["message_count"] == sum(counts.values()) == info["files"][0]["message_count"]
    assert info["starting_time"]["nanoseconds_since_epoch"] == 10**9
    last = 10**9 + (len(expected["/joint_states"]) - 1) * 2_000_000
    assert info["starting_time"]["nanoseconds_since_epoch"] + info["duration"]["nanoseconds"] == last
    qos = info["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"]
    assert isinstance(qos, list) and qos[0]["durability"] == "volatile"
    # our own reader agrees
    bag = read_bag(w.path)
    assert not bag.truncated
    assert {t: [d for _, d in v] for t, v in bag.messages.items()} == expected


def test_each_run_gets_a_new_bag_directory(tmp_path):
    paths = []
    for _ in range(3):
        with BagWriter(tmp_path, name="run") as w:
            w.add_topic("/joint_states", JOINT_STATE)
        paths.append(w.path)
    assert [p.name for p in paths] == ["run", "run_1", "run_2"]
    with BagWriter(tmp_path / "nested" / "dir") as w:  # parents are created; default name is timestamped
        pass
    assert w.path.name.startswith("rosbag2_") and (w.path / "metadata.yaml").is_file()


def test_unwritable_bag_dir_is_a_clear_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(BagError, match="cannot be written"):
        BagWriter(blocker)
    with pytest.raises(BagError, match="compression"):
        BagWriter(tmp_path, compression="lz5")


DISK_FULL = r"""
import json, resource, signal, sys, threading
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))  # no file of this process may exceed 20 kB
from sdfric_ros.bags import JOINT_STATE, BagWriter, JointStateSample, encode_joint_state
errors, done = [], threading.Event()
w = BagWriter(sys.argv[1], compression="none", chunk_size=4096,
              on_error=lambda e: (errors.append(f"{type(e).__name__}: {e}"), done.set()))
w.add_topic("/joint_states", JOINT_STATE)
cdr = encode_joint_state(JointStateSample(0.0, ("disk_joint",), (0.1,), (0.0,), (0.0,)))
refused = sum(not w.write("/joint_states", cdr, k) for k in range(5000))  # never raises
done.wait(30)
refused += not w.write("/joint_states", cdr, 10**6)
w.close()
print(json.dumps({"errors": errors, "dropped": w.dropped, "refused": refused, "path": str(w.path)}))
"""


def test_a_full_disk_is_reported_not_raised(tmp_path):
    """A real write failure (the file size limit of the process: EFBIG), not a patched one."""
    import json
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-c", DISK_FULL, str(tmp_path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    (error,) = res["errors"]  # reported once, from the writer thread
    assert error.startswith("BagWriteError: bag ") and "cannot be written: File too large" in error
    assert res["refused"] >= 1 and res["dropped"] == res["refused"]  # every refused write is counted
    bag = read_bag(res["path"])  # what reached the disk before the failure reads back, in order
    assert bag.truncated
    names = [decode_joint_state(d).name for _, d in bag.messages["/joint_states"]]
    assert 0 < len(names) < 5000 and set(names) == {("disk_joint",)}


def test_write_to_unknown_topic_is_rejected(tmp_path):
    with BagWriter(tmp_path) as w:
        with pytest.raises(BagError, match="add_topic"):
            w.write("/nope", b"\x00\x01\x00\x00", 0)


def test_split_bag_is_read_file_after_file(tmp_path):
    enc = joint_state_encoder(("disk_joint",))
    parts = []
    for part in range(2):
        with BagWriter(tmp_path / "parts", name=f"p{part}") as w:
            w.add_topic("/joint_states", JOINT_STATE)
            for k in range(part * 1000, part * 1000 + 1000):
                w.write("/joint_states", enc(k * 1e-3, (0.0,), (0.0,), (float(k),)), k * 10**6)
        parts.append(w)
    split = tmp_path / "split"
    split.mkdir()
    (split / "split_0.mcap").write_bytes(parts[0].mcap_path.read_bytes())
    (split / "split_1.mcap").write_bytes(parts[1].mcap_path.read_bytes())
    bag = read_bag(split)  # without metadata.yaml: the files in numeric order
    assert [int(decode_joint_state(d).effort[0]) for _, d in bag.messages["/joint_states"]] == list(range(2000))
    assert bag.topics["/joint_states"].count == 2000 and not bag.truncated
    info = yaml.safe_load((parts[0].path / "metadata.yaml").read_text())
    info["rosbag2_bagfile_information"]["relative_file_paths"] = ["split_1.mcap", "split_0.mcap"]
    (split / "metadata.yaml").write_text(yaml.safe_dump(info))
    first = decode_joint_state(read_bag(split).messages["/joint_states"][0][1])
    assert first.effort[0] == 1000.0  # metadata.yaml's order wins
