"""sdfric sweep: specs, blocks, the Zarr store, Dask (LocalCluster and a real scheduler), resume, a killed worker."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

from sdfric_ros.cli.main import main
from sdfric_ros.core.batch import REST, simulate_batch
from sdfric_ros.core.config import load_config
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState
from sdfric_ros.core.simulator import simulate
from sdfric_ros.sweep import load_spec, plan_blocks, spec_from_mapping
from sdfric_ros.sweep.blocks import ENVELOPES, cell_parameters, envelope_classes
from sdfric_ros.sweep.engine import run_in_process, run_sweep
from sdfric_ros.sweep.store import open_result

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SMALL = {"point": "A", "duration": 2.0, "draws": 6, "seed": 4, "block_intervals": 1.5e5,
         "axes": {"sample_period": {"log": [4e-4, 3e-3], "n": 6}, "kp": {"linear": [0.05, 0.9], "n": 5}},
         "random": {"coulomb_friction": {"normal": {"rel_std": 0.2}},
                    "delay_ratio": {"uniform": {"low": 0.0, "high": 0.6}}}}
#: Long enough to be interrupted (about 40 blocks of 0.1-0.3 s on this machine).
LONG = {"point": "A", "duration": 3.0, "draws": 150, "seed": 9, "block_intervals": 1.2e7,
        "axes": {"sample_period": {"log": [3e-4, 3e-3], "n": 40}, "kp": {"linear": [0.05, 0.8], "n": 30}},
        "random": {"coulomb_friction": {"uniform": {"low": 7e-3, "high": 1.4e-2}}}}


def _write(tmp_path: Path, data: dict, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _identical(a: Path, b: Path) -> None:
    xr.testing.assert_identical(open_result(a).load(), open_result(b).load())


def _finished_chunks(store: Path) -> int:
    root = store / "finished" / "c"
    return sum(1 for p in root.rglob("*") if p.is_file()) if root.exists() else 0


def _wait(condition, timeout: float, what: str, procs=()) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return
        for p in procs:
            assert p.poll() is None, f"{what}: a process ended early ({p.args})"
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


# --- specs ---------------------------------------------------------------------------------------

def test_the_shipped_spec_loads():
    spec = load_spec(REPO / "config" / "sweep_robust.yaml")
    assert spec.dims == ("sample_period", "kp") and spec.shape == (60, 60) and spec.draws == 100
    assert [r.name for r in spec.random] == ["coulomb_friction", "delay_ratio"]


BAD = [
    ({"axes": {}}, "axes is empty"),
    ({"axes": {"kq": {"linear": [0, 1], "n": 3}}}, "'kq' is not a sweepable parameter"),
    ({"axes": {"kp": {"linear": [0.1, 1.0]}}}, "axes.kp.n = None is out of range"),
    ({"axes": {"kp": {"linear": [1.0, 0.1], "n": 3}}}, "high must be above low"),
    ({"axes": {"kp": {"log": [0.0, 1.0], "n": 3}}}, "must be > 0 on a log axis"),
    ({"axes": {"kp": {"linear": [-1.0, 1.0], "n": 3}}}, "axes.kp.linear[0] = -1"),
    ({"axes": {"sample_period": {"values": [1e-3, "fast"]}}}, "axes.sample_period.values[1] = 'fast' is not a number"),
    ({"axes": {"kp": {"values": [0.1]}}, "draws": 5}, "draws = 5 without random variables"),
    ({"axes": {"kp": {"values": [0.1]}}, "random": {"kp": {"uniform": {"low": 0.1, "high": 0.2}}}},
     "kp is given more than once"),
    ({"axes": {"kp": {"values": [0.1]}}, "random": {"coulomb_friction": {"gamma": {"k": 2}}}},
     "random.coulomb_friction.gamma is not a known key"),
    ({"axes": {"kp": {"values": [0.1]}}, "random": {"coulomb_friction": {"normal": {"std": 1e-3, "rel_std": 0.1}}}},
     "needs exactly one of std, rel_std"),
    ({"axes": {"kp": {"values": [0.1]}}, "random": {"inertia": {"uniform": {"low": 2e-4, "high": 1e-4}}}},
     "high = 0.0001 is below low = 0.0002"),
    ({"axes": {"kp": {"values": [0.1]}}, "fixed": {"input_delay": 1e-4, "delay_ratio": 0.5}},
     "input_delay and delay_ratio are both given"),
    ({"axes": {"kp": {"values": [0.1]}}, "duration": 0.0}, "duration = 0"),
    ({"axes": {"kp": {"values": [0.1]}}, "seed": -1}, "seed = -1 is out of range"),
    ({"axes": {"kp": {"values": [0.1]}}, "point": "Z"}, "point = 'Z' is not in"),
    ({"axes": {"kp": {"values": [0.1]}}, "worker": 3}, "spec.worker is not a known key"),
]


@pytest.mark.parametrize("data, message", BAD, ids=[m[:30] for _, m in BAD])
def test_a_bad_spec_is_refused_with_one_line(tmp_path, capsys, data, message):
    spec = _write(tmp_path, data)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o.zarr")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("sdfric: error: ") and message in err, err
    assert not (tmp_path / "o.zarr").exists()


def test_unreadable_and_mismatched_stores_are_refused(tmp_path, capsys):
    spec = _write(tmp_path, SMALL)
    (tmp_path / "not.zarr").mkdir()
    (tmp_path / "not.zarr" / "junk").write_text("x")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "not.zarr"), "--in-process"]) == 2
    assert "is not a sweep store" in capsys.readouterr().err
    assert main(["sweep", str(spec), "--out", str(tmp_path / "s.zarr"), "--in-process"]) == 0
    other = _write(tmp_path, {**SMALL, "seed": 5}, "other.yaml")
    assert main(["sweep", str(other), "--out", str(tmp_path / "s.zarr"), "--in-process"]) == 2
    assert "holds another sweep" in capsys.readouterr().err
    assert main(["sweep", str(spec), "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"]) == 2
    assert main(["chart", "--kind", "robust", "--from", str(tmp_path / "nowhere.zarr")]) == 2
    assert "is not a sweep store" in capsys.readouterr().err


# --- blocks and results ----------------------------------------------------------------------------

def test_blocks_cover_the_grid_once_and_are_sized_by_work():
    spec = spec_from_mapping(LONG)
    plan = plan_blocks(spec)
    seen = np.zeros(spec.shape, int)
    for b in plan.blocks():
        seen[plan.region(b)] += 1
    assert np.all(seen == 1)
    cells = plan.chunks[0] * plan.chunks[1]
    per_cell = spec.draws * (int(spec.duration / 3e-4 + 1e-9) + 1)
    assert cells * per_cell <= spec.block_intervals < 2 * cells * per_cell or cells == 1


def test_a_deterministic_sweep_is_the_numpy_reference_cell_for_cell(tmp_path):
    """No random variables: p_rest and t_rest are the vectorised reference simulator's on the whole grid."""
    data = {"point": "A", "duration": 2.0, "block_intervals": 2e4, "axes": {
        "sample_period": {"log": [4e-4, 3e-3], "n": 9}, "kp": {"linear": [0.05, 1.2], "n": 8}},
        "fixed": {"input_delay": 2e-4, "kd": 2e-5}}
    spec = spec_from_mapping(data)
    run_in_process(spec, tmp_path / "d.zarr")
    ds = open_result(tmp_path / "d.zarr")
    d = load_config().disk
    tau, kp = np.meshgrid(spec.axes[0].array, spec.axes[1].array, indexing="ij")
    ref = simulate_batch(d.inertia, d.viscous_damping, d.coulomb_friction, tau, kp, 0.4, duration=2.0,
                         input_delay=2e-4, kd=2e-5, kernel="numpy")
    assert np.array_equal(ds.p_rest.values, (ref.outcome == REST).astype(float))
    assert np.allclose(ds.t_rest_mean.values, ref.t_rest, rtol=0, atol=1e-12, equal_nan=True)
    assert np.array_equal(ds["outcome_count"].sum("outcome").values, np.ones(spec.shape))
    assert 0 < ds.p_rest.values.mean() < 1


def test_random_draws_are_the_scalar_simulators_runs(tmp_path):
    spec = spec_from_mapping(SMALL)
    run_in_process(spec, tmp_path / "r.zarr")
    ds = open_result(tmp_path / "r.zarr")
    plan = plan_blocks(spec)
    disk = load_config().disk
    for b in (0, plan.n_blocks - 1):
        p = cell_parameters(spec, plan, b)
        region = plan.region(b)
        shape = tuple(r.stop - r.start for r in region)
        full = {k: np.broadcast_to(v, (int(np.prod(shape)), spec.draws)) for k, v in p.items()}
        for cell in (0, int(np.prod(shape)) - 1):
            rests, times = 0, []
            for k in range(spec.draws):
                def at(name):
                    return float(full[name][cell, k])
                run = simulate(DiskParameters(disk.inertia, disk.viscous_damping, at("coulomb_friction")),
                               ControlParameters(at("sample_period"), at("kp"), input_delay=at("input_delay")),
                               InitialState(0.4), spec.duration)
                rests += run.at_rest
                times += [run.t_rest] if run.at_rest else []
            index = tuple(r.start + i for r, i in zip(region, np.unravel_index(cell, shape)))
            assert int(ds["outcome_count"].values[index][0]) == rests
            assert ds.p_rest.values[index] == rests / spec.draws
            if times:
                assert ds.t_rest_mean.values[index] == pytest.approx(np.mean(times), abs=1e-12)
    assert int(ds["envelope_count"].sum()) == np.prod(spec.shape) * spec.draws


def test_envelope_classes_follow_the_fitted_map():
    def seq(first, r, c, n=6):
        a = [first]
        for _ in range(n - 1):
            a.append(r * a[-1] - c)
        return a
    amps = np.array([seq(0.4, 1.0, 0.03), seq(0.4, 0.8, 0.001), seq(0.4, 1.03, 0.03), seq(0.4, 1.0, -0.01),
                     [0.4, 0.3, np.nan, np.nan, np.nan, np.nan]])
    got = [ENVELOPES[k] for k in envelope_classes(amps, np.array([0, 0, 0, 2, 0]))]
    assert got == ["linear", "convex", "concave", "growing", "too_few_cycles"]
    assert ENVELOPES[envelope_classes(amps[:1], np.array([1]))[0]] == "growing"  # a growing outcome


# --- Dask ------------------------------------------------------------------------------------------------

def test_a_local_cluster_of_two_workers_equals_the_in_process_sweep(tmp_path):
    spec = spec_from_mapping(SMALL)
    run_in_process(spec, tmp_path / "ref.zarr")
    report = run_sweep(spec, tmp_path / "dask.zarr", workers=2)
    assert report.workers == 2 and report.computed == plan_blocks(spec).n_blocks > 4
    _identical(tmp_path / "ref.zarr", tmp_path / "dask.zarr")
    again = run_sweep(spec, tmp_path / "dask.zarr", workers=2)  # all finished: nothing to do
    assert again.computed == 0 and again.skipped == report.computed


def test_a_local_cluster_leaves_port_8787_to_others_and_stderr_quiet(tmp_path):
    """Another Dask cluster (or anything) on 8787: the sweep's scheduler takes a free loopback port, silently."""
    import socket
    holder = socket.socket()
    try:
        holder.bind(("0.0.0.0", 8787))
        holder.listen()
    except OSError:
        pass  # someone else has it: the same situation
    try:
        out = subprocess.run([str(BIN / "sdfric"), "sweep", str(_write(tmp_path, SMALL)), "--workers", "1",
                              "--out", str(tmp_path / "s.zarr")], capture_output=True, text=True, timeout=300)
    finally:
        holder.close()
    assert out.returncode == 0, out.stderr
    assert "in use" not in out.stderr and "Warning" not in out.stderr, out.stderr


def _sigint_disposition() -> str:
    return str(signal.getsignal(signal.SIGINT))


def test_the_local_clusters_workers_ignore_sigint_also_after_a_restart():
    """A terminal's Ctrl-C reaches the workers too: they leave it to the client (no traceback from them)."""
    from sdfric_ros.sweep.engine import connect
    before = signal.getsignal(signal.SIGINT)
    client, cluster = connect(None, 1)
    try:
        assert signal.getsignal(signal.SIGINT) is before  # the client's own handling is back
        ignored = str(signal.SIG_IGN)
        assert set(client.run(_sigint_disposition).values()) == {ignored}
        client.restart()  # a new worker process, spawned while the client handles SIGINT itself
        assert set(client.run(_sigint_disposition).values()) == {ignored}
    finally:
        client.close()
        cluster.close()


def _cluster(tmp_path: Path, workers: int = 2) -> tuple[Path, list[subprocess.Popen]]:
    """A real ``dask scheduler`` and ``dask worker`` processes on localhost (ended by PID by the caller)."""
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    log = open(tmp_path / "cluster.log", "w")
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)], stdout=log, stderr=log, env=env)]
    _wait(lambda: sched_file.exists() and sched_file.stat().st_size > 0, 60, "the scheduler file", procs)
    for _ in range(workers):
        procs.append(subprocess.Popen([str(BIN / "dask"), "worker", "--scheduler-file", str(sched_file), "--nthreads",
                                       "1", "--nworkers", "1", "--no-dashboard", "--no-nanny"],
                                      stdout=log, stderr=log, env=env))
    from distributed import Client
    with Client(scheduler_file=str(sched_file), timeout="30s") as client:
        client.wait_for_workers(workers, timeout=60)
    return sched_file, procs


def _end(procs: list[subprocess.Popen]) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def test_a_real_scheduler_with_two_workers_gives_the_same_store(tmp_path):
    spec_path = _write(tmp_path, SMALL)
    run_in_process(load_spec(spec_path), tmp_path / "ref.zarr")
    sched_file, procs = _cluster(tmp_path)
    try:
        out = subprocess.run([str(BIN / "sdfric"), "sweep", str(spec_path), "--scheduler", str(sched_file),
                              "--out", str(tmp_path / "remote.zarr")], capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        assert "on 2 Dask worker(s)" in out.stdout
    finally:
        _end(procs)
    _identical(tmp_path / "ref.zarr", tmp_path / "remote.zarr")


def test_a_worker_killed_mid_sweep_loses_nothing(tmp_path):
    spec_path = _write(tmp_path, LONG)
    sched_file, procs = _cluster(tmp_path)
    store = tmp_path / "killed.zarr"
    try:
        sweep = subprocess.Popen([str(BIN / "sdfric"), "sweep", str(spec_path), "--scheduler", str(sched_file),
                                  "--out", str(store)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait(lambda: _finished_chunks(store) >= 2, 120, "the first finished blocks", [sweep])
        procs[1].kill()  # SIGKILL: its running block is lost with it; the scheduler gives it to the other worker
        procs[1].wait()
        out, err = sweep.communicate(timeout=300)
        assert sweep.returncode == 0, err
    finally:
        _end(procs)
    total = plan_blocks(load_spec(spec_path)).n_blocks
    assert _finished_chunks(store) == total
    run_in_process(load_spec(spec_path), tmp_path / "ref.zarr")
    _identical(tmp_path / "ref.zarr", store)


def test_an_interrupted_sweep_resumes_and_ends_equal_to_an_uninterrupted_one(tmp_path):
    spec_path = _write(tmp_path, LONG)
    store = tmp_path / "resumed.zarr"
    command = [str(BIN / "sdfric"), "sweep", str(spec_path), "--workers", "2", "--out", str(store)]
    first = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    total = plan_blocks(load_spec(spec_path)).n_blocks
    _wait(lambda: _finished_chunks(store) >= 2, 120, "the first finished blocks", [first])
    os.killpg(first.pid, signal.SIGINT)  # as a terminal's Ctrl-C: to the whole group, the workers too
    out, err = first.communicate(timeout=60)
    assert first.returncode == 130, (out, err)
    assert "interrupted" in err and "Traceback" not in err and err.count("\n") == 1
    done = _finished_chunks(store)
    assert 2 <= done < total
    second = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    skipped = int(second.stdout.split("blocks computed")[1].split(",")[1].split()[0])
    assert skipped >= done - 2 and f"{total - skipped} blocks computed" in second.stdout  # in flight: may be redone
    run_in_process(load_spec(spec_path), tmp_path / "ref.zarr")
    _identical(tmp_path / "ref.zarr", store)


# --- the robust chart --------------------------------------------------------------------------------

def test_the_robust_chart_draws_a_store(tmp_path, capsys):
    spec = spec_from_mapping({**SMALL, "random": {"coulomb_friction": {"normal": {"rel_std": 0.2}}}})
    run_in_process(spec, tmp_path / "c.zarr")
    png, csv = tmp_path / "robust.png", tmp_path / "robust.csv"
    assert main(["chart", "--kind", "robust", "--from", str(tmp_path / "c.zarr"), "--out", str(png),
                 "--csv", str(csv), "--size", "800x600"]) == 0
    from matplotlib.image import imread
    assert imread(str(png)).shape[:2] == (600, 800)
    header = csv.read_text().splitlines()[0]
    assert "kp_frictionless_Nm_per_rad" in header and "kp_eq24_Nm_per_rad" in header  # no delay: Eq. 24 applies
    assert "P(rest) >= 99 %" in capsys.readouterr().out


def test_missing_sweep_dependencies_are_one_line(tmp_path):
    """A ROS 2 install may lack dask/xarray/zarr (no rosdep keys): one line naming the pip command."""
    spec = _write(tmp_path, SMALL)
    code = ("import sys; sys.modules['distributed'] = None; sys.modules['xarray'] = None\n"
            "from sdfric_ros.cli.main import main\n"
            f"sys.exit(main(['sweep', {str(spec)!r}, '--out', {str(tmp_path / 'x.zarr')!r}]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and out.stderr.count("\n") == 1, out.stderr
    assert "sweeps need distributed, xarray (not installed): pip install 'dask[distributed]' xarray zarr" in out.stderr
    code = ("import sys; sys.modules['numba'] = None\n"
            "from sdfric_ros.cli.main import main\n"
            "sys.exit(main(['chart', '--kind', 'simulated', '--grid', '4', '--out', " + repr(str(tmp_path / 'c.png')) + "]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and "needs numba" in out.stderr and "Traceback" not in out.stderr, out.stderr
