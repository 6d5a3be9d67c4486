"""Kill tests: a process writing a bag is SIGTERMed (nothing lost) or SIGKILLed (readable, only the tail lost)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.records import Message
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from sdfric_ros.bags import decode_joint_state, read_bag
from sdfric_ros.cli.main import main

FLUSHED = 2000

CHILD = r'''
import sys, signal, time, threading
from sdfric_ros.bags import BagWriter, JointStateSample, encode_joint_state, JOINT_STATE
bag_dir, mode = sys.argv[1], sys.argv[2]
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *a: stop.set())
w = BagWriter(bag_dir, name="run", flush_period=0.2)
w.add_topic("/joint_states", JOINT_STATE)
print("bag", w.path, flush=True)
def put(k):
    t = k * 0.001
    msg = JointStateSample(t, ("disk_joint",), (0.4 * 0.999 ** k,), (0.0,), (float(k),))
    w.write("/joint_states", encode_joint_state(msg), int(k * 1e6))
k = 0
if mode == "term":
    while not stop.is_set():
        put(k); k += 1
        if k % 100 == 0:
            print("written", k, flush=True)
            time.sleep(0.005)
    w.close()
    print("closed", k, w.error, flush=True)
else:
    for k in range(FLUSHED):
        put(k)
    import yaml
    while True:  # until metadata.yaml says all of them are on disk (flushed within a flush period or two)
        try:
            info = yaml.safe_load(open(f"{w.path}/metadata.yaml"))["rosbag2_bagfile_information"]
            if info["message_count"] >= FLUSHED:
                break
        except (OSError, TypeError, KeyError):
            pass
        time.sleep(0.01)
    print("flushed", flush=True)
    k = FLUSHED
    while True:  # keep writing until killed
        put(k); k += 1
        if k % 500 == 0:
            time.sleep(0.001)
'''.replace("FLUSHED", str(FLUSHED))


def _start(tmp_path, mode):
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path), mode], stdout=subprocess.PIPE, text=True)
    first = p.stdout.readline().split()
    assert first[0] == "bag", first
    return p, first[1]


def _efforts(messages):
    return [int(decode_joint_state(d).effort[0]) for _, d in messages]


def test_sigterm_loses_nothing(tmp_path):
    p, path = _start(tmp_path, "term")
    for line in p.stdout:
        if line.startswith("written") and int(line.split()[1]) >= 1500:
            break
    p.send_signal(signal.SIGTERM)
    lines = p.stdout.read().splitlines()
    assert p.wait(timeout=60) == 0
    closed = [ln for ln in lines if ln.startswith("closed")][-1].split()
    n, error = int(closed[1]), closed[2]
    assert error == "None" and n >= 1500
    bag = read_bag(path)
    assert not bag.truncated
    assert _efforts(bag.messages["/joint_states"]) == list(range(n))
    info = yaml.safe_load(open(f"{path}/metadata.yaml"))["rosbag2_bagfile_information"]
    assert info["message_count"] == n == info["topics_with_message_count"][0]["message_count"]
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        assert sum(1 for _ in r.messages()) == n


def test_sigkill_keeps_everything_flushed_and_analyze_says_truncated(tmp_path, capsys):
    p, path = _start(tmp_path, "kill")
    assert p.stdout.readline().strip() == "flushed"
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=60)
    p.stdout.close()
    bag = read_bag(path)
    assert bag.truncated
    efforts = _efforts(bag.messages["/joint_states"])
    # a prefix: nothing in the middle is lost, and everything older than flush_period is there
    assert efforts == list(range(len(efforts))) and len(efforts) >= FLUSHED
    # the metadata written at the last flush describes (at most) what the MCAP holds
    info = yaml.safe_load(open(f"{path}/metadata.yaml"))["rosbag2_bagfile_information"]
    assert FLUSHED <= info["message_count"] <= len(efforts)
    # the mcap library reads the same messages up to the cut
    n = 0
    with open(next(Path(path).glob("*.mcap")), "rb") as fh:
        try:
            for rec in StreamReader(fh, skip_magic=False).records:
                n += isinstance(rec, Message)
        except (McapError, EOFError, ValueError):
            pass
    assert n == len(efforts)
    rc = main(["analyze", path, "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and d["truncated"] is True and d["n_messages"] == len(efforts)
