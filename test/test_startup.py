"""Start-up cannot lose the beginning: in any start order, a recording monitor's bag starts at sample 0
and equals ``sdfric simulate`` (the plant waits for the readers the other nodes announce)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sdfric_ros.bags import decode_joint_state, read_bag
from sdfric_ros.core.config import load_config
from sdfric_ros.core.simulator import simulate
from sdfric_ros.ros import harness

from conftest import CONFIG

pytestmark = pytest.mark.timeout(300)
NODES = ("plant", "controller", "monitor")


@pytest.mark.parametrize("order", list(itertools.permutations(NODES)), ids="-".join)
def test_any_start_order_records_every_sample_from_0(order, domain, tmp_path):
    env = harness.ros_env(domain)
    collector = harness.Collector(domain, states=False)
    bag_dir = tmp_path / "bags"
    duration = 0.8  # point D: 2425 samples
    over = {"record": True, "bag_dir": str(bag_dir), "flush_period": 0.2}
    files = [CONFIG / "point_D.yaml"]
    procs = {}
    try:
        for name in order:  # each one up (its first status out) before the next one starts
            extra = {"sim_duration": duration} if name == "plant" else {}
            procs[name] = proc = harness.start(name, harness.node_command(name, files, {**over, **extra}), env,
                                               tmp_path)
            pid = proc.popen.pid
            assert collector.spin_until(lambda: any(s.get("pid") == pid for s in collector.status.values()), 120,
                                        [proc]), proc.output()[-1000:]
        config = load_config(files[0])
        (point,) = config.points.values()
        ref = simulate(config.disk, config.control(point), config.initial, duration)

        def monitor_saw_all() -> bool:
            mon = next((v for k, v in collector.status.items() if k.startswith("monitor:")), {})
            return mon.get("n_samples") == ref.n_samples
        assert collector.spin_until(monitor_saw_all, 180, list(procs.values()))
        monitor = procs.pop("monitor")
        assert monitor.terminate() < 5.0 and monitor.popen.returncode == 0  # the bag is finalized
    finally:
        for p in procs.values():
            p.terminate()
        collector.close()
    (bag,) = bag_dir.iterdir()
    contents = read_bag(bag)
    assert not contents.truncated
    states = [decode_joint_state(d) for _, d in contents.messages["/joint_states"]]
    first = {}
    for s in states:  # a re-sent waiting state is recorded twice: the first copy of each stamp
        first.setdefault(round(s.stamp / point.sample_period), s.position[0])
    assert sorted(first) == list(range(ref.n_samples))  # from sample 0, none missing
    assert np.max(np.abs(np.array([first[j] for j in range(ref.n_samples)]) - ref.x)) <= 1e-12
    assert len(contents.messages["/effort_controller/commands"]) == ref.n_samples
