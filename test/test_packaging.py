"""The package as a ROS 2 Jazzy install sees it: every import declared in package.xml, no unneeded key."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET

from conftest import REPO

#: Top-level import -> the package.xml dependency that provides it on a ROS 2 Jazzy install
#: (ROS packages by name; rosdep keys of ros/rosdistro rosdep/python.yaml).
PROVIDED_BY = {
    "rclpy": "rclpy", "rcl_interfaces": "rcl_interfaces", "lifecycle_msgs": "lifecycle_msgs",
    "builtin_interfaces": "builtin_interfaces", "std_msgs": "std_msgs", "std_srvs": "std_srvs",
    "sensor_msgs": "sensor_msgs", "rosgraph_msgs": "rosgraph_msgs", "diagnostic_msgs": "diagnostic_msgs",
    "launch": "launch", "launch_ros": "launch_ros",
    "numpy": "python3-numpy", "scipy": "python3-scipy", "matplotlib": "python3-matplotlib", "yaml": "python3-yaml",
    "numba": "python3-numba",
}
#: Imports with no rosdep key, optional at run time, each with a one-line error naming how to install it
#: (zstd and lz4 bag chunks; rosbags only for ``sdfric bench bag``'s comparison; dask, xarray and zarr only for
#: ``sdfric sweep`` and its chart).
OPTIONAL = {"zstandard", "lz4", "rosbags", "dask", "distributed", "xarray", "zarr"}


def _imports() -> set[str]:
    names = set()
    files = [*(REPO / "sdfric_ros").rglob("*.py"), *(REPO / "launch").glob("*.py")]
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                names.add(node.module.split(".")[0])
    stdlib = set(sys.stdlib_module_names)
    return {n for n in names if n not in stdlib and n != "sdfric_ros"}


def _depends() -> dict[str, set[str]]:
    root = ET.parse(REPO / "package.xml").getroot()
    out: dict[str, set[str]] = {}
    for element in root:
        if element.tag.endswith("depend"):
            out.setdefault(element.tag, set()).add(element.text.strip())
    return out


def test_every_import_is_declared_and_nothing_else():
    imports = _imports()
    unknown = imports - set(PROVIDED_BY) - OPTIONAL
    assert not unknown, f"imports without a package.xml mapping: {sorted(unknown)}"
    declared = _depends()["exec_depend"]
    needed = {PROVIDED_BY[n] for n in imports if n in PROVIDED_BY}
    assert needed == declared, (sorted(needed - declared), sorted(declared - needed))


def test_package_xml_is_format_3_ament_python_with_pytest():
    root = ET.parse(REPO / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.find("name").text == "sdfric_ros"
    assert root.find("export/build_type").text == "ament_python"
    assert _depends()["test_depend"] == {"python3-pytest"}


#: What ros/rosdistro says at commit 8468e88ccd523427f9131e39d2af0938f1c298b2 (2026-08-22), read from
#: rosdep/python.yaml, rosdep/base.yaml and jazzy/distribution.yaml.  Re-check against a checkout of your own
#: with ``SDFRIC_ROSDISTRO=/path/to/rosdistro pytest test/test_packaging.py``.
ROSDEP_KEYS = {"python3-numpy", "python3-scipy", "python3-matplotlib", "python3-yaml", "python3-pytest",
               "python3-numba"}
NOT_ROSDEP_KEYS = {"python3-zstandard", "python3-mcap", "python3-lz4", "python3-rosbags", "python3-mcap-ros2",
                   "python3-dask", "python3-distributed", "python3-xarray", "python3-zarr"}
JAZZY_PACKAGES = {"rclpy", "rcl_interfaces", "lifecycle_msgs", "builtin_interfaces", "std_msgs", "std_srvs",
                  "sensor_msgs", "rosgraph_msgs", "diagnostic_msgs", "launch", "launch_ros"}


def _all_depends() -> set[str]:
    return set().union(*_depends().values())


def test_every_dependency_is_a_rosdep_key_or_a_jazzy_package():
    deps = _all_depends()
    assert not deps & NOT_ROSDEP_KEYS
    unknown = deps - ROSDEP_KEYS - JAZZY_PACKAGES
    assert not unknown, f"not checked against rosdistro: {sorted(unknown)}"


def test_dependencies_against_a_rosdistro_checkout():
    import os

    import pytest
    import yaml
    root = os.environ.get("SDFRIC_ROSDISTRO")
    if not root:
        pytest.skip("set SDFRIC_ROSDISTRO to a rosdistro checkout to check against it")
    from pathlib import Path
    keys = {**yaml.safe_load((Path(root) / "rosdep/python.yaml").read_text()),
            **yaml.safe_load((Path(root) / "rosdep/base.yaml").read_text())}
    dist = yaml.safe_load((Path(root) / "jazzy/distribution.yaml").read_text())
    packages = set()
    for name, repo in dist["repositories"].items():
        release = repo.get("release") or {}
        packages |= set(release.get("packages") or ([name] if release else []))
    for dep in _all_depends():
        assert dep in keys or dep in packages, dep
    assert not NOT_ROSDEP_KEYS & set(keys)
