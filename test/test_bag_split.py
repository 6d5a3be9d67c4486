"""rosbag2-style splitting (max_bag_size, max_bag_duration) and the bounded writer cache (max_cache_size)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from sdfric_ros.bags import (JOINT_STATE, BagError, BagWriter, decode_joint_state, joint_state_encoder, read_bag,
                             write_trajectory_bag)
from sdfric_ros.bags.analysis import analyze_bag
from sdfric_ros.bags.writer import MESSAGES_LOST, MIN_SPLIT_SIZE
from sdfric_ros.cli.main import main
from sdfric_ros.core.config import load_config
from sdfric_ros.core.simulator import simulate

TS = get_typestore(Stores.ROS2_JAZZY)
ENCODE = joint_state_encoder(("disk_joint",))


def _metadata(bag: Path) -> dict:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def _write(tmp_path: Path, n: int, **options) -> BagWriter:
    with BagWriter(tmp_path, compression="none", chunk_size=8192, **options) as w:
        w.add_topic("/joint_states", JOINT_STATE)
        for k in range(n):
            assert w.write("/joint_states", ENCODE(k * 1e-3, (float(k),), (0.0,), (0.0,)), 10**9 + k * 10**6)
    assert w.error is None
    return w


def test_split_by_size_every_file_complete_and_counted(tmp_path):
    w = _write(tmp_path, 6000, max_bag_size=MIN_SPLIT_SIZE)
    info = _metadata(w.path)
    files = [w.path / f for f in info["relative_file_paths"]]
    assert [f.name for f in files] == [f"{w.path.name}_{k}.mcap" for k in range(len(files))] and len(files) >= 5
    assert info["message_count"] == 6000 == sum(f["message_count"] for f in info["files"])
    for f, entry in zip(files, info["files"]):
        with open(f, "rb") as fh:  # each file is a whole MCAP, read on its own by mcap + mcap_ros2
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            decoded = [m.position[0] for *_, m in reader.iter_decoded_messages()]
        assert len(decoded) == entry["message_count"]
        assert f.stat().st_size >= MIN_SPLIT_SIZE or f == files[-1]  # split once the size was reached
    with AnyReader([w.path], default_typestore=TS) as r:  # rosbags reads them as one bag, in order
        positions = [r.deserialize(raw, c.msgtype).position[0] for c, _, raw in r.messages()]
    assert positions == [float(k) for k in range(6000)]
    bag = read_bag(w.path)
    assert [decode_joint_state(d).position[0] for _, d in bag.messages["/joint_states"]] == positions
    assert len(bag.files) == len(files) and not bag.truncated


def test_split_by_duration(tmp_path):
    w = _write(tmp_path, 10_000, max_bag_duration=2.0)  # 10 s of receive time at 1 kHz
    info = _metadata(w.path)
    assert len(info["files"]) == 5  # [0, 2.001) s, ... : a file spans at most 2 s
    for entry in info["files"]:
        assert entry["duration"]["nanoseconds"] <= 2 * 10**9 and entry["message_count"] == 2001 or \
            entry is info["files"][-1]
    assert sum(e["message_count"] for e in info["files"]) == 10_000


def test_whichever_comes_first(tmp_path):
    by_size = _metadata(_write(tmp_path / "a", 6000, max_bag_size=MIN_SPLIT_SIZE, max_bag_duration=1000.0).path)
    by_time = _metadata(_write(tmp_path / "b", 6000, max_bag_size=10**9, max_bag_duration=1.0).path)
    assert len(by_size["files"]) == len(_metadata(_write(tmp_path / "c", 6000, max_bag_size=MIN_SPLIT_SIZE).path)
                                         ["files"])
    assert len(by_time["files"]) == 6  # 6 s of receive time, a file a second


@pytest.mark.parametrize("options, needle", [({"max_bag_size": 1000}, "max_bag_size = 1000"),
                                             ({"max_bag_duration": -1.0}, "max_bag_duration"),
                                             ({"max_cache_size": 0}, "max_cache_size")])
def test_bad_split_and_cache_settings(tmp_path, options, needle):
    with pytest.raises(BagError, match=needle):
        BagWriter(tmp_path, **options)


def test_a_split_recording_analyses_like_the_unsplit_one(tmp_path, capsys):
    cfg = load_config()
    run = simulate(cfg.disk, cfg.control(cfg.point("A")), cfg.initial, cfg.duration)
    params = {"kp": 0.5, "sample_period": 2e-3, "inertia": cfg.disk.inertia,
              "viscous_damping": cfg.disk.viscous_damping, "coulomb_friction": cfg.disk.coulomb_friction}
    whole = write_trajectory_bag(tmp_path, run.t, run.x, run.v, run.u, parameters=params, name="whole")
    split = write_trajectory_bag(tmp_path, run.t, run.x, run.v, run.u, parameters=params, name="split",
                                 compression="none", chunk_size=4096, max_bag_size=MIN_SPLIT_SIZE)
    assert len(_metadata(split)["files"]) > 1 and len(_metadata(whole)["files"]) == 1
    a, b = analyze_bag(whole).as_dict(), analyze_bag(split).as_dict()
    assert b["files"] > 1 and a["files"] == 1
    for d in (a, b):
        d.pop("path"), d.pop("files")
    assert a == b  # the same verdict, amplitudes, theory: split files read as one
    assert main(["analyze", str(split)]) == 0
    assert f"split bag: {len(_metadata(split)['files'])} MCAP files read as one" in capsys.readouterr().out


CHILD = r'''
import signal, sys, threading
from sdfric_ros.bags import BagWriter, JOINT_STATE, joint_state_encoder
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *a: stop.set())
enc = joint_state_encoder(("disk_joint",))
w = BagWriter(sys.argv[1], name="run", compression="none", chunk_size=4096, max_bag_size=86016, flush_period=0.05)
w.add_topic("/joint_states", JOINT_STATE)
print("started", flush=True)
k = 0
while not stop.is_set():
    if w.write("/joint_states", enc(k * 1e-3, (float(k),), (0.0,), (0.0,)), k * 10**6):
        k += 1
    if k % 1000 == 0:
        print("written", k, flush=True)
w.close()
print("closed", k, w.error, sum(w.messages_lost.values()), flush=True)
'''


def test_sigterm_while_splitting_loses_nothing(tmp_path):
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "started"
    for line in p.stdout:  # until a few files were split off
        if line.startswith("written") and int(line.split()[1]) >= 20_000:
            break
    p.send_signal(signal.SIGTERM)
    rest = p.stdout.read().splitlines()
    assert p.wait(60) == 0
    closed = [ln for ln in rest if ln.startswith("closed")][-1].split()
    n, error, lost = int(closed[1]), closed[2], int(closed[3])
    assert error == "None" and lost == 0 and n >= 20_000
    bag = read_bag(tmp_path / "run")
    assert [decode_joint_state(d).position[0] for _, d in bag.messages["/joint_states"]] == [float(k) for k in
                                                                                           range(n)]
    info = _metadata(tmp_path / "run")
    assert info["message_count"] == n and len(info["files"]) > 3


def test_a_full_cache_drops_and_counts_never_grows(tmp_path):
    """The producer outruns the writer thread (no compression work needed: a 16 kB cache of ~140-byte messages)."""
    limit = 16 * 1024
    w = BagWriter(tmp_path, compression="zstd", chunk_size=4096, max_cache_size=limit)
    w.add_topic("/joint_states", JOINT_STATE)
    accepted, peak = [], 0
    for k in range(200_000):
        if w.write("/joint_states", ENCODE(k * 1e-3, (float(k),), (0.0,), (0.0,)), k * 10**6):
            accepted.append(float(k))
        peak = max(peak, w.cached_bytes)
    w.close()
    lost = w.messages_lost["/joint_states"]
    assert lost > 0 and lost + len(accepted) == 200_000
    assert peak <= limit  # bounded: what waits never exceeds max_cache_size
    bag = read_bag(w.path)
    assert [decode_joint_state(d).position[0] for _, d in bag.messages["/joint_states"]] == accepted
    info = _metadata(w.path)
    assert json.loads(info["custom_data"][MESSAGES_LOST]) == {"/joint_states": lost}
    assert info["message_count"] == len(accepted)
    assert analyze_bag(w.path).messages_lost == lost
