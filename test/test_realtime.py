"""Realtime mode honest about its delay (issue 11): the loop measures its delay, the monitor's theory uses it."""

from __future__ import annotations

import pytest

from sdfric_ros.ros import harness

from conftest import CONFIG

pytestmark = pytest.mark.timeout(300)


def _status(collector: harness.Collector, prefix: str) -> dict:
    return next((v for k, v in collector.status.items() if k.startswith(prefix)), {})


def _run(domain, tmp_path, params: str, condition, timeout: float = 120.0, overrides: dict | None = None) -> dict:
    env = harness.ros_env(domain)
    collector = harness.Collector(domain, states=False)
    procs = [harness.start(n, harness.node_command(n, [CONFIG / params], overrides), env, tmp_path)
             for n in ("plant", "controller", "monitor")]
    try:
        ok = collector.spin_until(lambda: condition(_status(collector, "plant:"), _status(collector, "monitor:")),
                                  timeout, procs)
        snapshot = {k: dict(v) for k, v in collector.status.items()}
        assert ok, {k: {n: v.get(n) for n in ("message", "delay_mean", "theory_delay", "theory_pending", "envelope",
                                              "t_rest", "guard")} for k, v in snapshot.items()}
        return snapshot
    finally:
        for p in procs:
            p.terminate()
        collector.close()


def _measured_theory(mon: dict) -> bool:
    return mon.get("theory_delay_source") == "measured" and mon.get("theory_pending") is False


def test_shipped_realtime_point_rests_as_its_delay_aware_theory_says(domain, tmp_path):
    def done(plant: dict, mon: dict) -> bool:
        return _measured_theory(mon) and mon.get("t_rest") is not None and (plant.get("delay_samples") or 0) > 100
    st = _run(domain, tmp_path, "realtime_A.yaml", done)
    plant, mon = _status_of(st, "plant:"), _status_of(st, "monitor:")
    seen = (plant, mon)  # printed by a failing assertion: what the plant measured, what the monitor concluded
    assert plant["guard"] == "ok" and plant["delay_mean"] > 0.0, seen
    assert 0.0 < mon["theory_delay"] <= plant["delay_max"], seen  # the plant's measurement (a mean, rounded)
    assert mon["theory_coulomb_stable"] is True, seen  # with the measured delay the theory says: it comes to rest
    assert mon["agree"] is not False and mon["level"] < 2, seen
    assert abs(mon["x_rest"]) <= mon["theory_rest_band"] * 1.01, seen


def test_point_A_grows_in_realtime_as_the_measured_delay_predicts(domain, tmp_path):
    """Table 2 point A has no margin for a loop delay: with the delay the plant measures, the theory says
    it grows, and it does (the divergence guard turns the torque off)."""
    def done(plant: dict, mon: dict) -> bool:
        return _measured_theory(mon) and (plant.get("delay_samples") or 0) > 0 and \
            (plant.get("guard") not in (None, "ok") or mon.get("envelope") == "growing")
    st = _run(domain, tmp_path, "point_A.yaml", done, overrides={"time_mode": "realtime"})
    plant, mon = _status_of(st, "plant:"), _status_of(st, "monitor:")
    assert mon["theory_coulomb_stable"] is False and mon["theory_kp_cr"] < mon["kp"]
    assert mon["theory_kp_cr_method"] == "simulated" and mon["theory_delay"] > 0.0
    assert plant["delay_mean"] > 0.0 and plant["delay_samples"] > 0  # the plant measured the delay it used


def _status_of(st: dict, prefix: str) -> dict:
    return next((v for k, v in st.items() if k.startswith(prefix)), {})
