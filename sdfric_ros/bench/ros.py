"""``sdfric bench ros``: the lockstep (three processes, and composed in one) beside raw rclpy ping-pongs.

Every rate of a row is measured back to back in one run (the machine is shared):
the three-process lockstep against a two-process ping-pong with the loop's
message types (JointState -> Float64MultiArray), the composed lockstep against the
same ping-pong in one process; then the realtime timer periods at 1 and 4 ms.
"""

from __future__ import annotations

import statistics
import tempfile

from sdfric_ros.bench.common import machine_line, package_version
from sdfric_ros.core.config import package_config_dir
from sdfric_ros.ros import harness
from sdfric_ros.ros.echo import ping_pong

__all__ = ["bench_ros", "lockstep_rate"]

DURATION = 6.0  # point A: 3001 samples
#: The columns: the lockstep (three processes), the raw two-process ping-pongs (bytes, objects), the serialized one
#: with a third process reading every ping, the composed lockstep, the raw in-process ping-pongs.
KEYS = ("three", "raw2", "raw2_objects", "raw3", "composed", "raw1", "raw1_objects")


def lockstep_rate(tmp: str, *, composed: bool) -> float:
    """The plant's samples/s over a sim-mode run of point A (no collector reading the loop's topics)."""
    params = [package_config_dir() / "sdfric.yaml"]
    run = harness.run_loop(params, DURATION, log_dir=tmp, collect_states=False, composed=composed)
    plant = next((v for k, v in run.status.items() if k.startswith("plant:")), {})
    if not run.completed or run.monitor.get("n_samples") != plant.get("sample", -2) + 1:
        raise RuntimeError(f"the lockstep run did not complete: {run.outputs}")
    return float(plant["samples_per_second"])


def _rows(repeat: int, tmp: str) -> dict[str, list[float]]:
    rows: dict[str, list[float]] = {k: [] for k in KEYS}
    for _ in range(max(1, repeat)):
        rows["raw2"].append(ping_pong(3000, log_dir=tmp))
        rows["raw2_objects"].append(ping_pong(3000, objects=True, log_dir=tmp))
        rows["raw3"].append(ping_pong(3000, listener=True, log_dir=tmp))
        rows["three"].append(lockstep_rate(tmp, composed=False))
        rows["raw1"].append(ping_pong(10000, in_process=True, log_dir=tmp))
        rows["raw1_objects"].append(ping_pong(10000, in_process=True, objects=True, log_dir=tmp))
        rows["composed"].append(lockstep_rate(tmp, composed=True))
    return rows


def _ratio_range(num: list[float], den: list[float]) -> str:
    """The per-run ratios num/den: their median and range, in %."""
    ratios = [100.0 * a / b for a, b in zip(num, den)]
    return f"median {statistics.median(ratios):.0f} % (range {min(ratios):.0f}-{max(ratios):.0f} %)"


def _lockstep_lines(rows: dict[str, list[float]], med: dict[str, float]) -> list[str]:
    """The lockstep table and its ratios."""
    lines = ["| run | three processes | raw 2-process, bytes | raw 2-process, objects | raw 3-process, bytes | "
             "composed | raw in-process, bytes | raw in-process, objects |",
             "|---|---|---|---|---|---|---|---|"]
    for i in range(len(rows["three"])):
        lines.append(f"| {i + 1} | " + " | ".join(f"{rows[k][i]:.0f}" for k in KEYS) + " |")
    lines.append("| median | " + " | ".join(f"{med[k]:.0f}" for k in KEYS) + " |")
    return lines + [
        "",
        "Ratios of the medians (targets of issue 9: three processes >= 75 % of the raw two-process "
        "ping-pong; composed >= 2x the three processes and >= 60 % of the raw in-process ping-pong):",
        "",
        f"- three processes / raw 2-process: {100 * med['three'] / med['raw2_objects']:.0f} % of the rclpy-object "
        f"ping-pong, {100 * med['three'] / med['raw2']:.0f} % of the serialized one;",
        f"- per run (the rates of a run are measured back to back, so the host's drift cancels in part): three "
        f"processes / raw 2-process serialized {_ratio_range(rows['three'], rows['raw2'])}, rclpy objects "
        f"{_ratio_range(rows['three'], rows['raw2_objects'])};",
        f"- a third process reading the pings: raw 3-process / raw 2-process serialized "
        f"{_ratio_range(rows['raw3'], rows['raw2'])}; three processes / raw 3-process "
        f"{_ratio_range(rows['three'], rows['raw3'])};",
        f"- composed / three processes: {med['composed'] / med['three']:.2f}x;",
        f"- composed / raw in-process: {100 * med['composed'] / med['raw1_objects']:.0f} % of the rclpy-object "
        f"ping-pong, {100 * med['composed'] / med['raw1']:.0f} % of the serialized one; per run: serialized "
        f"{_ratio_range(rows['composed'], rows['raw1'])}, rclpy objects "
        f"{_ratio_range(rows['composed'], rows['raw1_objects'])}."]


def bench_ros(repeat: int) -> str:
    """The lockstep rates beside raw ping-pongs, measured side by side; realtime timer periods at 1 and 4 ms."""
    params = [package_config_dir() / "sdfric.yaml"]
    with tempfile.TemporaryDirectory(prefix="sdfric_bench_") as tmp:
        rows = _rows(repeat, tmp)
        realtime = []
        for tau in (1e-3, 4e-3):
            st = harness.run_realtime(params, 3.0, overrides={"sample_period": tau}, log_dir=tmp)
            realtime.append((tau, next(v for k, v in st.items() if k.startswith("controller:"))))
    med = {k: statistics.median(v) for k, v in rows.items()}
    lines = [
        f"Machine: {machine_line()}; rclpy {package_version('ros-jazzy-rclpy')} + Fast DDS, EventsExecutor in "
        "spin_until_future_complete (nodes and raw ping-pongs alike), reliable QoS, "
        "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. Shared 2-core VM: rates vary from run to run; the rates of a row "
        "are measured back to back.",
        "",
        f"Lockstep: plant, controller and monitor in sim mode at point A, {DURATION:g} s simulated = "
        f"{int(DURATION / 2e-3) + 1} samples; the plant's samples/s from sample 0 to the last; the monitor saw "
        "every sample. *Three processes*: the executables; *composed*: the three nodes in one process on one "
        "executor. Raw: a ping node publishes a JointState, an echo answers with a Float64MultiArray, the pong's "
        "callback sends the next ping (the floor of one lockstep step) -- with serialized bytes, as the nodes "
        "send them, and with rclpy message objects, as a plain rclpy node does; in two processes, or both nodes "
        "on one executor in one process. *Raw 3-process*: the serialized two-process ping-pong with a third "
        "process reading every ping (polled, as the monitor reads the states): what one more reader of the "
        "states costs a round trip on two cores.",
        "",
        *_lockstep_lines(rows, med),
        "",
              "Realtime mode (plant + controller + monitor; the controller's last status after 3 s of wall time "
              "from its first command; wall-clock timer at tau; plant publish_period 0.5 ms; late = period > "
              "1.5 tau; missed = ticks that should have happened in late periods; stale = the state used was "
              "older than tau):",
              "",
              "| tau [ms] | ticks | period mean [ms] | p99 [ms] | max [ms] | late ticks | missed ticks | "
              "stale states |",
              "|---|---|---|---|---|---|---|---|"]
    for tau, c in realtime:
        def ms(key: str) -> str:
            value = c.get(key)
            return "-" if value is None else f"{1e3 * float(value):.3f}"
        lines.append(f"| {tau * 1e3:g} | {c.get('ticks')} | {ms('period_mean')} | {ms('period_p99')} | "
                     f"{ms('period_max')} | {c.get('late_ticks')} | {c.get('missed_ticks')} | "
                     f"{c.get('stale_states')} |")
    return "\n".join(lines)
