"""``sdfric bench disk``: the recorder at 10x the loop's message rate onto a throttled disk.

The loop in realtime at tau = 1 ms sends about 3,000 messages/s (JointState every
0.5 ms, a command every 1 ms, diagnostics); here a publisher process sends
JointStates at 10x that, 30,000/s, for 20 s to a standalone recorder process
(:class:`sdfric_ros.ros.recorder.RecorderNode`, ``max_cache_size`` 4 MiB so that the
bound is reached within the run).
Side by side: the recorder writing to the plain disk, and writing through a
file whose ``write`` blocks to hold 64 KiB/s (a :class:`ThrottledFile` given to
the writer as its ``opener``: what a slow disk does to the writer thread).
Measured: the recorder's RSS over the run, messages published, received,
written and lost (``received = written + lost`` must hold), and the bag read
back by rosbags.

``python -m sdfric_ros.bench.disk recorder BYTES_PER_S --ros-args ...`` and
``python -m sdfric_ros.bench.disk publish RATE SECONDS --ros-args ...`` are the two processes.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path
from typing import BinaryIO, Sequence

from sdfric_ros.bench.common import machine_line, package_version

__all__ = ["bench_disk", "ThrottledFile"]

LOOP_RATE = 3000  # messages/s of the realtime loop at tau = 1 ms
RATE = 10 * LOOP_RATE
SECONDS = 20.0
DISK_RATE = 64 * 1024  # bytes/s of the throttled disk
CACHE = 4 * 1024 * 1024  # max_cache_size of the recorder: small, so that the bound is reached within the run


class ThrottledFile:
    """A new binary file whose ``write`` blocks so that at most ``rate`` bytes/s reach it."""

    def __init__(self, path: Path, rate: float) -> None:
        self._fh: BinaryIO = open(path, "xb")
        self.rate = float(rate)
        self.written = 0
        self._t0 = time.monotonic()

    def write(self, data: bytes) -> int:
        self.written += len(data)
        lag = self.written / self.rate - (time.monotonic() - self._t0)
        if lag > 0:
            time.sleep(lag)
        return self._fh.write(data)

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def _recorder(rate: float, argv: Sequence[str]) -> int:
    from sdfric_ros.ros.recorder import RecorderNode
    from sdfric_ros.ros.runtime import run

    class Node(RecorderNode):
        def close(self) -> None:
            super().close()
            print("status: " + json.dumps(self.recorder.status()), flush=True)

    opener = (lambda path: ThrottledFile(path, rate)) if rate > 0 else None
    return run("bench_recorder", lambda args: Node(opener), argv)


def _publisher(rate: float, seconds: float, argv: Sequence[str]) -> int:
    """Publish JointStates at ``rate``/s for ``seconds`` once a reader is matched; print the count."""
    from sensor_msgs.msg import JointState

    from sdfric_ros.bags.cdr import joint_state_encoder
    from sdfric_ros.ros.runtime import RELIABLE, run

    def body(node, stop) -> int:
        pub = node.create_publisher(JointState, "/joint_states", RELIABLE)
        encode = joint_state_encoder(("disk_joint",), nanoseconds=True)
        deadline = time.monotonic() + 60
        while pub.get_subscription_count() < 1:
            if stop.is_set() or time.monotonic() > deadline:
                return 1
            time.sleep(0.01)
        sent, t0 = 0, time.monotonic()
        while not stop.is_set():
            elapsed = time.monotonic() - t0
            if elapsed >= seconds:
                break
            due = int(elapsed * rate)
            while sent < due:
                pub.publish(encode(sent * 100_000, (1e-3 * sent,), (0.0,), (0.0,)))
                sent += 1
            time.sleep(5e-4)
        print(f"published: {sent} in {time.monotonic() - t0:.3f} s", flush=True)
        return 0
    import rclpy
    return run("bench_publisher", lambda args: rclpy.create_node("bench_publisher"), argv, body=body)


def _one(tmp: Path, disk_rate: float, label: str) -> dict:
    from sdfric_ros.ros import harness
    with harness.allocate_domain() as domain:
        env = harness.ros_env(domain.id)
        over = {"bag_dir": str(tmp / label), "record_topics": ["/joint_states"], "max_cache_size": CACHE}
        rec = harness.start(f"recorder_{label}", [sys.executable, "-m", "sdfric_ros.bench.disk", "recorder",
                                                  str(disk_rate), *harness.node_command("x", (), over)[1:]],
                            env, tmp)
        pub = harness.start(f"publisher_{label}", [sys.executable, "-m", "sdfric_ros.bench.disk", "publish",
                                                   str(RATE), str(SECONDS), "--ros-args"], env, tmp)
        rss: list[int] = []
        while pub.popen.poll() is None:
            value = harness.rss_bytes(rec.popen.pid)
            if value:
                rss.append(value)
            time.sleep(0.25)
        t_stop = time.monotonic()
        rec.terminate(timeout=120.0)
        close_seconds = time.monotonic() - t_stop
        out = rec.output()
        status = next((json.loads(line[8:]) for line in out.splitlines() if line.startswith("status: ")), None)
        published = next((int(line.split()[1]) for line in pub.output().splitlines()
                          if line.startswith("published: ")), None)
        if status is None or published is None or rec.popen.returncode != 0:
            raise RuntimeError(f"{label}: the recorder or publisher failed: {out[-500:]} {pub.output()[-300:]}")
    from rosbags.highlevel import AnyReader
    with AnyReader([Path(status["bag"])]) as reader:
        read = sum(1 for _ in reader.messages())
    return {"published": published, "received": int(status["bag_messages_received"]),
            "written": int(status["bag_messages_written"]), "lost": int(status["messages_lost"]),
            "read": read, "rss_start": rss[min(3, len(rss) - 1)] if rss else 0, "rss_max": max(rss or [0]),
            "close_seconds": close_seconds, "files": int(status["bag_files"])}


def bench_disk(repeat: int) -> str:
    """The recorder on a plain and a throttled disk, side by side (``repeat`` is not used)."""
    with tempfile.TemporaryDirectory(prefix="sdfric_bench_") as tmp:
        rows = {"plain disk": _one(Path(tmp), 0, "plain"), "throttled, 64 KiB/s": _one(Path(tmp), DISK_RATE,
                                                                                    "throttled")}
    lines = [f"Machine: {machine_line()}; rclpy {package_version('ros-jazzy-rclpy')}. A publisher process sends "
             f"JointStates at {RATE:,}/s (10x the ~{LOOP_RATE:,} messages/s of the realtime loop at tau = 1 ms) "
             f"for {SECONDS:g} s to the standalone recorder (zstd, max_cache_size {CACHE:,} bytes). "
             "The throttled disk: the writer's file blocks in write() to hold 64 KiB/s. *received*: what rclpy "
             "delivered to the recorder (the rest of *published* never reached it: on 2 cores the publisher "
             "and the recorder share the CPU, and the publisher's keep-last history drops what a reader has "
             "not taken; rclpy's EventsExecutor reports no message-lost events). *lost*: dropped by the "
             "recorder because the cache was full, counted in messages_lost. RSS of the recorder process "
             "every 0.25 s; *read back* = messages rosbags reads from the bag.",
             "",
             "| disk | published | received | written | lost (counted) | received = written + lost | read back | "
             "RSS at 1 s [MB] | RSS max [MB] | stop and finalize [s] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for label, r in rows.items():
        lines.append(f"| {label} | {r['published']:,} | {r['received']:,} | {r['written']:,} | {r['lost']:,} | "
                     f"{'yes' if r['received'] == r['written'] + r['lost'] else 'NO'} | {r['read']:,} | "
                     f"{r['rss_start'] / 1e6:.1f} | {r['rss_max'] / 1e6:.1f} | {r['close_seconds']:.2f} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["recorder"]:
        return _recorder(float(args[1]), [sys.argv[0], *args[2:]])
    if args[:1] == ["publish"]:
        return _publisher(float(args[1]), float(args[2]), [sys.argv[0], *args[3:]])
    print("usage: python -m sdfric_ros.bench.disk {recorder BYTES_PER_S | publish RATE SECONDS} --ros-args ...",
          file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
