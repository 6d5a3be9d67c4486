"""colcon build of the package in a temporary workspace; the installed executables run."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sdfric_ros.ros import harness
from sdfric_ros.core.config import load_config
from sdfric_ros.core.simulator import simulate

from conftest import REPO

pytestmark = pytest.mark.timeout(300)
COLCON = Path(sys.executable).parent / "colcon"


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    if not COLCON.exists():
        pytest.fail(f"colcon is not installed in {COLCON.parent} (make venv)")
    ws = tmp_path_factory.mktemp("ws")
    # a copy of the sources: no build/ or egg-info debris in the repository
    src = ws / "src" / "sdfric_ros"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "out",
                                                             "*.egg-info", "__pycache__", ".pytest_cache"))
    out = subprocess.run([str(COLCON), "build", "--base-paths", str(ws / "src"), "--build-base", "build",
                          "--install-base", "install"], cwd=ws, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return ws / "install"


def _env(install: Path, domain: int) -> dict:
    env = harness.ros_env(domain)
    site = install / "sdfric_ros" / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(install / "sdfric_ros"), env["AMENT_PREFIX_PATH"]])
    return env


def test_install_layout(install):
    pkg = install / "sdfric_ros"
    for exe in ("plant", "controller", "monitor"):
        assert os.access(pkg / "lib" / "sdfric_ros" / exe, os.X_OK), exe
    assert (pkg / "share" / "ament_index" / "resource_index" / "packages" / "sdfric_ros").is_file()
    for name in ["sdfric.yaml"] + [f"point_{p}.yaml" for p in "ABCDEF"]:
        assert (pkg / "share" / "sdfric_ros" / "config" / name).is_file()
    assert (pkg / "share" / "sdfric_ros" / "launch" / "sdfric.launch.py").is_file()


def test_installed_package_is_the_one_imported(install, domain):
    # the venv's editable install is a plain path entry (editable_mode=compat): the install space's
    # PYTHONPATH (what colcon's setup scripts set) comes first, so the install's modules are the ones run
    env = _env(install, domain)
    code = "import sdfric_ros, sdfric_ros.ros.plant as p; print(sdfric_ros.__file__); print(p.__file__)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60,
                         cwd=install)  # not the repository: "-c" puts the working directory first
    assert out.returncode == 0, out.stderr
    for line in out.stdout.split():
        assert Path(line).resolve().is_relative_to(install.resolve()), line


def test_installed_executable_rejects_a_bad_parameter_in_one_line(install, domain, tmp_path):
    env = _env(install, domain)
    exe = install / "sdfric_ros" / "lib" / "sdfric_ros" / "controller"
    proc = harness.start("controller", [str(exe), "--ros-args", "-p", "kp:=-3.0"], env, tmp_path)
    try:
        assert proc.popen.wait(60) == 2
    finally:
        proc.terminate(signal.SIGKILL)
    out = proc.output().strip()
    assert out.splitlines() == [out] and out.startswith("controller: error: parameter kp = -3")


def test_installed_executables_run_the_lockstep(install, tmp_path, monkeypatch):
    lib = install / "sdfric_ros" / "lib" / "sdfric_ros"
    share = install / "sdfric_ros" / "share" / "sdfric_ros" / "config"
    with harness.allocate_domain() as d:
        for key, value in _env(install, d.id).items():
            monkeypatch.setenv(key, value)
        run = harness.run_loop([share / "point_A.yaml"], 1.0, log_dir=tmp_path, domain_id=d.id,
                               executables={n: str(lib / n) for n in ("plant", "controller", "monitor")})
    assert run.completed, run.outputs
    config = load_config(share / "point_A.yaml")
    ref = simulate(config.disk, config.control(config.point("point_A")), config.initial, 1.0)
    assert len(run.samples.x) == ref.n_samples
    assert np.max(np.abs(np.asarray(run.samples.x) - ref.x)) <= 1e-12
    assert run.returncodes == {"plant": 0, "controller": 0, "monitor": 0}
