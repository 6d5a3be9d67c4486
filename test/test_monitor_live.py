"""The live side of issue 10: the monitor follows the controller's gains; replay delivers every message."""

from __future__ import annotations

import subprocess
import sys

import pytest

from sdfric_ros.ros import harness

from conftest import CONFIG
from drive_bags import drive, loop_parameters, write_bag

pytestmark = pytest.mark.timeout(600)


def _status(collector: harness.Collector, prefix: str) -> dict:
    return next((v for k, v in collector.status.items() if k.startswith(prefix)), {})


def test_the_monitor_theory_follows_the_controllers_kp(domain, tmp_path):
    env = harness.ros_env(domain)
    collector = harness.Collector(domain, states=False)
    procs = [harness.start(n, harness.node_command(n, [CONFIG / "sdfric.yaml"], {"time_mode": "realtime"}), env,
                           tmp_path) for n in ("plant", "controller", "monitor")]
    try:
        def settled() -> bool:  # realtime: the theory uses the measured delay; an extended one is simulated first
            st = _status(collector, "monitor:")
            return (st.get("n_samples") or 0) > 10 and st.get("theory_pending") is False
        assert collector.spin_until(settled, 120, procs)
        before = _status(collector, "monitor:")
        assert before["kp"] == 0.5
        out = subprocess.run([sys.executable, "-m", "sdfric_ros", "param", "set", "/controller", "kp", "0.3"],
                             env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        assert collector.spin_until(lambda: _status(collector, "monitor:").get("kp") == 0.3 and settled(), 60, procs)
        after = _status(collector, "monitor:")
        assert after["theory_p"] == pytest.approx(before["theory_p"] * 0.3 / 0.5, rel=1e-9)  # p = m kp / b^2
        own = subprocess.run([sys.executable, "-m", "sdfric_ros", "param", "get", "/monitor", "kp"], env=env,
                             capture_output=True, text=True, timeout=120)
        assert own.stdout.strip() == "kp: 0.5"  # its own value stays the fallback
    finally:
        for p in procs:
            p.terminate()
        collector.close()


def test_replay_at_full_speed_delivers_every_message(domain, tmp_path):
    bag = write_bag(tmp_path / "bag", drive("A", duration=3.0), parameters=loop_parameters("A"))
    env = harness.ros_env(domain)
    for k in range(10):
        collector = harness.Collector(domain)
        try:
            rep = harness.start(f"replay{k}", [sys.executable, "-m", "sdfric_ros.ros.replay", str(bag), "--rate", "0",
                                               "--ros-args"], env, tmp_path)
            assert collector.spin_until(lambda: rep.popen.poll() is not None, 120), rep.output()
            assert collector.spin_until(lambda: len(collector.samples.stamps) >= 3000, 30), \
                (len(collector.samples.stamps), rep.output())
            assert rep.popen.returncode == 0 and "published 3001 messages" in rep.output()
            assert "every one acknowledged by every reader" in rep.output()
            assert len(collector.samples.stamps) == 3000
        finally:
            collector.close()


def test_replay_stopped_by_sigint_reports_what_it_published(domain, tmp_path):
    import re
    import signal
    bag = write_bag(tmp_path / "bag", drive("A", duration=3.0), parameters=loop_parameters("A"))
    collector = harness.Collector(domain)
    try:
        rep = harness.start("replay", [sys.executable, "-m", "sdfric_ros.ros.replay", str(bag), "--ros-args"],
                            harness.ros_env(domain), tmp_path)
        assert collector.spin_until(lambda: len(collector.samples.stamps) >= 100, 120, [rep]), rep.output()
        rep.terminate(signal.SIGINT, timeout=30.0)
        out = rep.output()
        assert rep.popen.returncode == 130 and "Traceback" not in out, out
        (line,) = [ln for ln in out.splitlines() if "published" in ln]
        sent = int(re.search(r"published (\d+) messages", line).group(1))
        assert len(collector.samples.stamps) <= sent < 3001, line
        assert "stopped before every reader acknowledged" in line or "every one acknowledged" in line, line
    finally:
        collector.close()
