"""Pure logic of the nodes (sdfric_ros.ros.logic, sdfric_ros.ros.params) and the YAML files -- no ROS graph."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import yaml

from sdfric_ros.core.config import load_config
from sdfric_ros.core.envelope import estimate_envelope
from sdfric_ros.ros.logic import (ControllerLogic, DelayStats, DropCounter, Dropped, PeriodStats, PlantModel,
                             SlidingWindow, check_command, pick_joint, stamp_ns)
from sdfric_ros.ros.monitor_logic import MonitorLogic, theory
from sdfric_ros.ros.params import CONTROLLER, MONITOR, PLANT, SPECS, validate
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.simulator import simulate

from conftest import CONFIG

DISK = DiskParameters(7.58e-5, 1e-4, 1.05e-2)


@pytest.mark.parametrize("args, kind", [
    (([], [], [], []), "empty"),
    ((["disk_joint"], [], [], []), "empty"),
    ((["a", "disk_joint"], [1.0], [], []), "length_mismatch"),
    ((["disk_joint"], [1.0], [1.0, 2.0], []), "length_mismatch"),
    ((["disk_joint"], [1.0], [], [1.0, 2.0]), "length_mismatch"),
    ((["a", "b"], [1.0, 2.0], [], []), "missing_joint"),
    ((["disk_joint"], [math.nan], [], []), "non_finite"),
    ((["disk_joint"], [1.0], [math.inf], []), "non_finite"),
    ((["disk_joint"], [1.0], [0.0], [-math.inf]), "non_finite"),
])
def test_pick_joint_drops_each_bad_kind(args, kind):
    with pytest.raises(Dropped) as info:
        pick_joint(*args, "disk_joint")
    assert info.value.kind == kind


def test_pick_joint_from_multi_joint_state():
    assert pick_joint(["x", "disk_joint", "y"], [1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [], "disk_joint") == (2.0, 5.0, None)
    # a NaN in another joint does not matter
    assert pick_joint(["x", "disk_joint"], [math.nan, 2.0], [], [], "disk_joint")[0] == 2.0


@pytest.mark.parametrize("data, kind", [([], "empty"), ([1.0, 2.0], "length_mismatch"), ([math.nan], "non_finite"),
                                        ([math.inf], "non_finite")])
def test_check_command(data, kind):
    with pytest.raises(Dropped) as info:
        check_command(data)
    assert info.value.kind == kind
    assert check_command([0.25]) == 0.25


def test_drop_counter_reports_every_kind():
    c = DropCounter()
    c.add("non_finite")
    c.add("non_finite")
    items = dict(c.items())
    assert items == {"dropped_empty": "0", "dropped_missing_joint": "0", "dropped_length_mismatch": "0",
                     "dropped_non_finite": "2", "dropped_malformed": "0"} and c.total == 2


@pytest.mark.parametrize("point", ["A", "B", "D"])
def test_plant_model_steps_reproduce_simulate_exactly(point):
    config = load_config()
    control = config.control(config.point(point))
    ref = simulate(config.disk, control, config.initial, 1.0, stop_at_rest=False)
    plant = PlantModel(config.disk, config.initial, control.sample_period)
    logic = ControllerLogic(control)
    xs = []
    for j in range(ref.n_samples):
        xs.append(plant.x)
        u = logic.sim_tick(stamp_ns(plant.t), plant.x)
        assert u is not None
        plant.step(u)
    assert np.array_equal(np.array(xs), ref.x)
    assert logic.off_grid == 0


def test_plant_realtime_advance_is_exact_over_any_split():
    a, b = PlantModel(DISK, InitialState(0.4), 1e-3), PlantModel(DISK, InitialState(0.4), 1e-3)
    a.hold(-0.2)
    b.hold(-0.2)
    a.advance_to(0.05)
    for t in np.linspace(0.0, 0.05, 37)[1:]:
        b.advance_to(float(t))
    assert a.x == pytest.approx(b.x, abs=1e-12) and a.v == pytest.approx(b.v, abs=1e-9)
    a.advance_to(0.01)  # time never goes back
    assert a.t == 0.05


def test_controller_answers_each_stamp_once_and_counts_off_grid():
    logic = ControllerLogic(ControlParameters(2e-3, 0.5, 0.1, max_effort=0.1))
    assert logic.sim_tick(0, 0.4) == pytest.approx(-0.1)  # clamped
    assert logic.sim_tick(0, 0.4) is None  # re-sent state: no second command
    assert logic.sim_tick(2_000_000, 0.2) == pytest.approx(-0.05)
    assert logic.off_grid == 0
    logic.sim_tick(5_000_000, 0.2)
    assert logic.off_grid == 1
    logic.sim_tick(0, 0.4)  # the plant restarted
    assert logic.time_jumps == 1


def test_period_stats():
    s = PeriodStats(1e-3)
    for t in [0.0, 1e-3, 2e-3, 5e-3, 6e-3]:
        s.tick(t)
    summary = s.summary()
    assert s.late == 1 and s.missed == 2
    assert summary["period_max"] == pytest.approx(3e-3) and summary["period_mean"] == pytest.approx(1.5e-3)


@pytest.mark.parametrize("capacity, n", [(1, 5), (2, 1), (5, 3), (7, 7), (64, 1000), (20000, 30017)])
def test_sliding_window_is_the_last_values_summarised_as_numpy_does(capacity, n):
    """Mean, max and percentiles of the last ``capacity`` values, wrapped or not, against numpy on a copy."""
    values = np.random.default_rng(capacity + n).lognormal(-7.0, 1.0, n)
    w = SlidingWindow(capacity)
    for v in values:
        w.add(v)
    last = values[-capacity:]
    percents = (0.0, 1.0, 37.3, 50.0, 99.0, 100.0)
    assert len(w) == last.size
    assert w.mean() == pytest.approx(last.mean(), rel=1e-12) and w.max() == last.max()
    assert w.quantiles(*percents) == pytest.approx(list(np.percentile(last, percents)), rel=1e-12)


def test_delay_stats_median_is_the_typical_delay_despite_a_stall():
    """One command held back 0.3 s among 300 of about 1 ms (a controller stall under load, as measured)."""
    s = DelayStats()
    for k in range(300):
        s.add(1e-3 + 1e-5 * (k % 7))
    s.add(0.3)
    summary = s.summary()
    assert summary["delay_median"] == pytest.approx(1.03e-3, abs=1e-5)
    assert summary["delay_mean"] > 1.9e-3 and summary["delay_max"] == 0.3 and s.count == 301
    assert DelayStats().summary() == dict.fromkeys(("delay_mean", "delay_median", "delay_p99", "delay_max"))


@pytest.mark.parametrize("point, expected", [("A", "concave"), ("D", "linear"), ("F", "convex"), ("B", "growing")])
def test_monitor_logic_on_stamps_matches_batch_estimate_and_theory(point, expected):
    config = load_config()
    control = config.control(config.point(point))
    run = simulate(config.disk, control, config.initial, 2.0)
    mon = MonitorLogic(config.disk, control, 0.4, 32.4593, noise=0.0)  # exact data (F has three amplitudes)
    for t, x in zip(run.t, run.x):
        mon.update(stamp_ns(float(t)) + 17_000_000_000, float(x))  # absolute stamps: only differences count
        mon.update(stamp_ns(float(t)) + 17_000_000_000, float(x))  # a re-sent sample is ignored
    report, agree = mon.report()
    stamps = np.array([stamp_ns(float(t)) for t in run.t], dtype=np.int64)
    # the times the monitor computes (and analyze)
    batch = estimate_envelope((stamps - stamps[0]) * 1e-9, run.x, noise=0.0)
    assert report["envelope"] == batch.envelope == expected
    assert report["r"] == pytest.approx(batch.r, rel=1e-9)
    assert report["theory_envelope"] == expected and agree is True
    assert report["repeated_stamps"] == run.n_samples


def test_monitor_update_many_is_update_one_by_one():
    """The composed monitor's batches give the report of the same samples fed one at a time, byte for byte."""
    config = load_config()
    control = config.control(config.point("A"))
    run = simulate(config.disk, control, config.initial, 3.0)
    rng = np.random.default_rng(3)
    stamps = [stamp_ns(float(t)) for t in run.t]
    stamps[100] = stamps[99]  # a repeated stamp (sample 100 never arrives) and, below, sample 200 lost
    del stamps[200]
    x = (run.x + 1e-5 * rng.standard_normal(run.x.size)).tolist()[:len(stamps)]
    v, u = run.v.tolist()[:len(stamps)], run.u.tolist()[:len(stamps)]
    one = MonitorLogic(config.disk, control, 0.4, 32.4593, on_grid=True)
    for k in range(len(stamps)):
        one.update(stamps[k], x[k], v[k], u[k])
    many = MonitorLogic(config.disk, control, 0.4, 32.4593, on_grid=True)
    for k in range(0, len(stamps), 256):
        many.update_many(stamps[k:k + 256], x[k:k + 256], v[k:k + 256], u[k:k + 256])
    a, b = one.report()[0], many.report()[0]
    assert a == b and a["repeated_stamps"] == 1 and a["samples_missed"] == 2 and a["n_samples"] == len(stamps) - 1


@pytest.mark.parametrize("tau", [2e-3, 1e-3 / 3, 7.3e-4])
def test_monitor_counts_samples_that_never_arrived_on_the_sim_grid(tau):
    config = load_config()
    control = ControlParameters(tau, 0.5)
    mon = MonitorLogic(config.disk, control, 0.4, 32.4593, on_grid=True)
    rng = np.random.default_rng(7)
    j = np.arange(200_000, 205_000)  # far from t = 0: rounding of the stamps must not create gaps
    keep = np.sort(rng.choice(j, size=4000, replace=False))
    for k in keep:
        mon.update(stamp_ns(k * tau), 0.0)
    mon.update(stamp_ns(keep[-1] * tau), 0.0)  # a re-sent one is not a gap
    report, _ = mon.report()
    assert report["samples_missed"] == int(keep[-1] - keep[0] + 1 - keep.size)
    assert report["repeated_stamps"] == 1
    off = MonitorLogic(config.disk, control, 0.4, 32.4593)  # realtime: no grid, not counted
    off.update(0, 0.0)
    off.update(10**9, 0.0)
    assert off.report()[0]["samples_missed"] is None


def test_monitor_identifies_friction_at_A():
    config = load_config()
    control = config.control(config.point("A"))
    run = simulate(config.disk, control, config.initial, 2.0)
    mon = MonitorLogic(config.disk, control, 0.4, 32.4593)
    for t, x in zip(run.t, run.x):
        mon.update(stamp_ns(float(t)), float(x))
    report, _ = mon.report()
    assert report["fc_identified"] == pytest.approx(1.05e-2, rel=0.01)
    assert report["limit_cycle_amplitude"] == pytest.approx(report["theory_x0_cr"], rel=0.01)
    assert report["t_rest"] == pytest.approx(run.t_rest, abs=2e-3)


def test_theory_keys_are_the_analytic_contract():
    th = theory(DISK, ControlParameters(2e-3, 0.5), 0.4, 32.4593)
    assert th.keys["coulomb_stable"] is True and th.keys["frictionless_stable"] is False
    assert th.envelope == "concave"


# --- parameter specs ------------------------------------------------------------------------------

def test_every_default_is_valid_and_every_node_parameter_is_specified():
    for name in set(PLANT) | set(CONTROLLER) | set(MONITOR):
        assert validate(SPECS[name], SPECS[name].default) is None, name


@pytest.mark.parametrize("name, value, words", [
    ("kp", -0.1, ["kp", "out of range", "0 <= kp"]),
    ("sample_period", 0.0, ["sample_period", "1e-07 <= sample_period <= 10"]),
    ("inertia", math.inf, ["inertia", "not finite"]),
    ("max_effort", 0.0, ["max_effort"]),
    ("time_mode", "fast", ["time_mode", "sim, realtime"]),
    ("kp", "abc", ["kp", "wrong type"]),
    ("min_subscribers", 1.5, ["min_subscribers", "integer"]),
    ("joint_name", " ", ["joint_name", "empty"]),
])
def test_validate_names_parameter_and_range(name, value, words):
    reason = validate(SPECS[name], value)
    assert reason is not None and "\n" not in reason
    for w in words:
        assert w in reason


def test_max_effort_inf_is_allowed():
    assert validate(SPECS["max_effort"], math.inf) is None


# --- YAML files -------------------------------------------------------------------------------------

def test_sdfric_yaml_holds_the_spec_defaults_point_A():
    params = yaml.safe_load((CONFIG / "sdfric.yaml").read_text())["/**"]["ros__parameters"]
    for name, value in params.items():
        assert name in SPECS, name
        assert value == SPECS[name].default, name
    assert set(PLANT) | set(CONTROLLER) | set(MONITOR) <= set(params)


@pytest.mark.parametrize("point", list("ABCDEF"))
def test_point_files_match_table_2_and_load_in_the_cli_config(point):
    paper = load_config()
    cfg = load_config(CONFIG / f"point_{point}.yaml")
    (p,) = cfg.points.values()
    assert (p.sample_period, p.kp) == (paper.point(point).sample_period, paper.point(point).kp)
    assert cfg.disk == paper.disk and cfg.initial == paper.initial
    base = yaml.safe_load((CONFIG / "sdfric.yaml").read_text())["/**"]["ros__parameters"]
    mine = yaml.safe_load((CONFIG / f"point_{point}.yaml").read_text())["/**"]["ros__parameters"]
    assert {k: v for k, v in mine.items() if k not in ("sample_period", "kp")} == \
        {k: v for k, v in base.items() if k not in ("sample_period", "kp")}


class _Recorded:
    """Stands in for a launch / launch_ros class: records how the launch file constructed it."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


def _launch_description(monkeypatch):
    """Run launch/sdfric.launch.py against recording stand-ins of launch and launch_ros (not on this machine)."""
    import runpy
    import types

    from conftest import REPO
    names = {"launch": ["LaunchDescription"], "launch.actions": ["DeclareLaunchArgument"],
             "launch.conditions": ["IfCondition"],
             "launch.substitutions": ["LaunchConfiguration", "PathJoinSubstitution", "PythonExpression"],
             "launch_ros": [], "launch_ros.actions": ["Node"], "launch_ros.substitutions": ["FindPackageShare"]}
    for module, classes in names.items():
        fake = types.ModuleType(module)
        for cls in classes:
            setattr(fake, cls, type(cls, (_Recorded,), {}))
        monkeypatch.setitem(sys.modules, module, fake)
    return runpy.run_path(str(REPO / "launch" / "sdfric.launch.py"))["generate_launch_description"]()


def test_launch_file_starts_the_three_installed_executables_with_one_params_file(monkeypatch):
    description = _launch_description(monkeypatch)
    actions = description.args[0]
    declared = {a.args[0]: a.kwargs["default_value"] for a in actions if type(a).__name__ == "DeclareLaunchArgument"}
    assert set(declared) == {"params_file", "time_mode", "plant"} and declared["time_mode"] == "sim"
    default_file = declared["params_file"].args[0]  # share/sdfric_ros/config/sdfric.yaml
    assert default_file[0].args == ("sdfric_ros",) and default_file[1:] == ["config", "sdfric.yaml"]
    nodes = {a.kwargs["executable"]: a.kwargs for a in actions if type(a).__name__ == "Node"}
    assert set(nodes) == {"plant", "controller", "monitor"}
    from importlib.metadata import distribution
    scripts = {e.name: e.value for e in distribution("sdfric_ros").entry_points if e.group == "console_scripts"}
    assert set(nodes) <= set(scripts)  # each launched executable is an installed console script
    assert all(scripts[exe] == f"sdfric_ros.ros.entry:{exe}" for exe in nodes)
    for exe, kw in nodes.items():
        assert kw["package"] == "sdfric_ros" and kw["name"] == exe
        params_file, overrides = kw["parameters"][0], kw["parameters"][1]
        assert params_file.args == ("params_file",)  # the same file for all three
        assert overrides["time_mode"].args == ("time_mode",)
    assert nodes["plant"]["condition"].args[0].args == ("plant",)
    assert len(nodes["plant"]["parameters"]) == 2  # start-up as the params file says (wait_for_nodes)


def test_monitor_logic_computes_an_extended_theory_off_the_caller_and_reports_a_failure(monkeypatch):
    """A delayed loop's theory is simulated on the worker thread: pending first, then the simulated keys; an
    exception there is reported (theory_error), never raised into the caller."""
    from sdfric_ros.core.parameters import ControlParameters, DiskParameters
    from sdfric_ros.ros import monitor_logic
    disk = DiskParameters(7.58e-5, 1e-4, 1.05e-2)
    control = ControlParameters(2e-3, 0.25, input_delay=1e-3)
    logic = monitor_logic.MonitorLogic(disk, control, 0.4, 32.4593)
    first, _ = logic.report()
    key = ("theory", disk, control, 0.4, 32.4593)
    logic.background.wait(key, timeout=120)
    done, _ = logic.report()
    assert done["theory_pending"] is False and done["theory_kp_cr_method"] == "simulated"
    assert done["theory_kp_cr"] is not None and done["theory_x0_cr"] is None
    assert first["theory_pending"] in (True, False)  # the first report never waits for it
    def boom(*args):
        raise RuntimeError("no luck")
    monkeypatch.setattr(monitor_logic, "theory", boom)
    other = ControlParameters(2e-3, 0.2, input_delay=1e-3)
    logic.set_parameters(disk, other, 0.4, 32.4593)
    logic.background.wait(("theory", disk, other, 0.4, 32.4593), timeout=60)
    out, _ = logic.report()
    assert out["theory_error"] == "theory failed: RuntimeError: no luck" and out["theory_pending"] is False
    logic.background.close()
