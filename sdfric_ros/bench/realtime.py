"""``sdfric bench realtime``: the loop in realtime mode for 10 minutes at tau = 1 ms.

Plant, controller and monitor as three processes (``config/realtime_A.yaml``: the Table 1 disk, kp =
0.12 N m/rad, stable with the loop's own delay; the controller's wall-clock timer at 1 ms, the plant
publishing every 0.5 ms); the controller's period statistics after 10 minutes, the loop delay the plant
measured, and the memory of each process at the start and the end.
"""

from __future__ import annotations

import tempfile

from sdfric_ros.bench.common import machine_line, package_version
from sdfric_ros.bench.soak import Watcher
from sdfric_ros.core.config import package_config_dir

__all__ = ["bench_realtime"]


def _ms(value: object) -> str:
    return "-" if not isinstance(value, (int, float)) else f"{1e3 * float(value):.3f}"

SECONDS = 600.0
SAMPLE_PERIOD = 1e-3


def bench_realtime(repeat: int) -> str:
    """One 10-minute run (``repeat`` is not used)."""
    from sdfric_ros.ros import harness
    watcher = Watcher(every=10.0)
    with tempfile.TemporaryDirectory(prefix="sdfric_bench_") as tmp:
        status = harness.run_realtime([package_config_dir() / "realtime_A.yaml"], SECONDS,
                                      overrides={"sample_period": SAMPLE_PERIOD}, log_dir=tmp, watch=watcher)
    c = next(v for k, v in status.items() if k.startswith("controller:"))
    p = next(v for k, v in status.items() if k.startswith("plant:"))
    m = next(v for k, v in status.items() if k.startswith("monitor:"))

    def ms(key: str) -> str:
        value = c.get(key)
        return "-" if value is None else f"{1e3 * float(value):.3f}"
    ticks = int(c.get("ticks") or 0)
    lines = [f"Machine: {machine_line()}; rclpy {package_version('ros-jazzy-rclpy')}. Three processes in realtime "
             f"mode, tau = {SAMPLE_PERIOD * 1e3:g} ms, {SECONDS / 60:g} minutes of wall time from the first "
             "command; the controller's last status (late = period > 1.5 tau; missed = ticks that should have "
             "happened in late periods; stale = the state used was older than tau).",
             "",
             "| ticks | period mean [ms] | p99 [ms] | max [ms] | late ticks | missed ticks | stale states |",
             "|---|---|---|---|---|---|---|",
             f"| {ticks} | {ms('period_mean')} | {ms('period_p99')} | {ms('period_max')} | {c.get('late_ticks')} | "
             f"{c.get('missed_ticks')} | {c.get('stale_states')} |",
             "",
             f"Late ticks: {100 * int(c.get('late_ticks') or 0) / max(ticks, 1):.2f} % of all; the plant "
             f"received {p.get('commands', '?')} commands over t = {float(p.get('t') or 0):.1f} s, watchdog "
             f"{p.get('watchdog', '?')}, divergence guard {p.get('guard', '?')}; the loop delay it measured (state "
             f"sample -> torque at the disk): mean {_ms(p.get('delay_mean'))} ms, p99 {_ms(p.get('delay_p99'))} ms, "
             f"max {_ms(p.get('delay_max'))} ms; the monitor took {m.get('n_samples', '?')} states and says "
             f"{m.get('envelope', '?')} (theory {m.get('theory_envelope', '?')}, with the measured delay "
             f"{_ms(m.get('theory_delay'))} ms: kp_cr = {m.get('theory_kp_cr')}).",
             "",
             "| process | RSS at 10 s [MB] | RSS at the end [MB] |",
             "|---|---|---|"]
    rows = watcher.rows
    for name in ("plant", "controller", "monitor"):
        series = [r[2].get(name) for r in rows if r[2].get(name)]
        if len(series) > 1:
            lines.append(f"| {name} | {series[1] / 1e6:.1f} | {series[-1] / 1e6:.1f} |")
    return "\n".join(lines)
