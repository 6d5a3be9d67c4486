"""The controller as a managed lifecycle node: every transition, zero torque on deactivate and shutdown,
invalid transitions refused with the node still running (driven with ``sdfric lifecycle``)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from sdfric_ros.ros import harness, remote

from conftest import CONFIG

pytestmark = pytest.mark.timeout(300)


def _lifecycle(env: dict, node: str, transition: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sdfric_ros", "lifecycle", node, transition], capture_output=True,
                          text=True, timeout=120, env=env)


def test_every_transition_with_zero_torque_on_deactivate_and_shutdown(domain, tmp_path, monkeypatch):
    env = harness.ros_env(domain)
    for key, value in env.items():
        monkeypatch.setenv(key, value)  # remote.* run in this process, on the test's domain
    collector = harness.Collector(domain)
    over = {"time_mode": "realtime", "autostart": False}
    plant = harness.start("plant", harness.node_command("plant", [CONFIG / "sdfric.yaml"], over), env, tmp_path)
    ctrl = harness.start("controller", harness.node_command("controller", [CONFIG / "sdfric.yaml"], over), env,
                         tmp_path)

    def controller() -> dict:
        return next((v for k, v in collector.status.items() if k.startswith("controller:")), {})

    def statuses() -> int:
        return collector.status_count.get("controller: disk_joint", 0)

    def commands_flow() -> bool:
        n = len(collector.commands)
        return collector.spin_until(lambda: len(collector.commands) > n + 20, 30, [ctrl])

    def commands_stopped() -> bool:
        """No command across three more statuses of the controller (0.75 s of its diagnostics)."""
        n, k = len(collector.commands), statuses()
        collector.spin_until(lambda: statuses() >= k + 3, 30, [ctrl])
        return len(collector.commands) == n

    try:
        assert collector.spin_until(lambda: controller().get("lifecycle_state") == "unconfigured", 60, [ctrl])
        assert _lifecycle(env, "/controller", "get").stdout.strip() == "unconfigured"
        assert commands_stopped() and collector.commands == []  # unconfigured: never commands
        refused = _lifecycle(env, "/controller", "activate")  # not from unconfigured
        assert refused.returncode == 1 and "refused the transition activate (state unconfigured)" in refused.stderr
        assert ctrl.popen.poll() is None
        out = _lifecycle(env, "/controller", "configure")
        assert out.returncode == 0 and out.stdout.strip() == "/controller: configure -> inactive"
        assert commands_stopped() and collector.commands == []  # inactive: no command either
        assert remote.change_state("/controller", "activate") == (True, "active")
        assert commands_flow()
        assert remote.change_state("/controller", "deactivate") == (True, "inactive")
        assert collector.spin_until(lambda: collector.commands[-1] == [0.0], 30)  # zero torque, once
        assert commands_stopped()
        assert remote.change_state("/controller", "deactivate") == (False, "inactive")  # refused: still inactive
        assert remote.change_state("/controller", "cleanup") == (True, "unconfigured")
        assert remote.change_state("/controller", "configure") == (True, "inactive")
        assert remote.change_state("/controller", "activate") == (True, "active")
        assert commands_flow()
        assert collector.spin_until(lambda: controller().get("lifecycle_state") == "active", 30)
        transitions = controller()["transitions"]
        assert remote.change_state("/controller", "shutdown") == (True, "finalized")
        assert collector.spin_until(lambda: collector.commands[-1] == [0.0], 30)
        assert commands_stopped()
        assert collector.spin_until(lambda: controller().get("lifecycle_state") == "finalized", 30)
        assert controller()["transitions"] == transitions + 1 == 7
        assert ctrl.popen.poll() is None  # a finalized node keeps running until stopped
    finally:
        for p in (ctrl, plant):
            p.terminate()
        collector.close()
    assert ctrl.popen.returncode == 0 and "Traceback" not in ctrl.output()


def test_autostart_is_the_plain_controller(domain, tmp_path):
    """The default: configured and active at start, commanding at once (the shipped params files)."""
    env = harness.ros_env(domain)
    collector = harness.Collector(domain)
    over = {"time_mode": "realtime"}
    procs = [harness.start(n, harness.node_command(n, [CONFIG / "sdfric.yaml"], over), env, tmp_path)
             for n in ("plant", "controller")]
    try:
        assert collector.spin_until(lambda: len(collector.commands) > 20 and "controller: disk_joint" in
                                    collector.status, 60, procs)
        st = collector.status["controller: disk_joint"]
        assert st["lifecycle_state"] == "active" and st["transitions"] == 2
        procs[1].terminate()  # SIGTERM: the shutdown transition commands zero torque
        assert collector.spin_until(lambda: collector.commands[-1] == [0.0], 30)
    finally:
        for p in procs:
            p.terminate()
        collector.close()
