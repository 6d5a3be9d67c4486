"""The import rules of the package hold (import_rules.py), and the checker catches a deliberate violation."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import import_rules
from conftest import REPO


def test_no_import_statement_breaks_a_rule():
    assert import_rules.static_violations(REPO) == []


def test_importing_each_subpackage_in_a_fresh_interpreter_loads_nothing_forbidden():
    assert import_rules.runtime_violations(REPO) == []


def test_every_module_is_under_a_rule_but_cli():
    for name in import_rules.modules(REPO):
        if name.startswith("sdfric_ros.cli") or name == "sdfric_ros.__main__":
            continue
        assert import_rules.rules_for(name), name


@pytest.fixture(scope="module")
def broken(tmp_path_factory) -> Path:
    """A copy of the package with three deliberate violations."""
    root = tmp_path_factory.mktemp("broken")
    shutil.copytree(REPO / "sdfric_ros", root / "sdfric_ros", ignore=shutil.ignore_patterns("__pycache__"))
    sim = root / "sdfric_ros" / "core" / "simulator.py"
    # a function-level import: invisible at import time
    sim.write_text(sim.read_text() + "\n\ndef _sneaky():\n    from sdfric_ros.cli import main  # noqa\n")
    cdr = root / "sdfric_ros" / "bags" / "cdr.py"
    cdr.write_text(cdr.read_text().replace("import math\n", "import math\nimport matplotlib  # noqa\n", 1))
    logic = root / "sdfric_ros" / "ros" / "logic.py"
    logic.write_text(logic.read_text() + "\nfrom . import node as _node  # noqa: a relative import of rclpy code\n")
    return root


def test_the_static_check_finds_function_level_and_relative_imports(broken):
    found = import_rules.static_violations(broken)
    assert any("core/simulator.py" in v and "sdfric_ros.cli" in v and "core must not import" in v for v in found)
    assert any("bags/cdr.py" in v and "imports matplotlib (bags must not import matplotlib)" in v for v in found)
    assert len(found) == 2, found  # the relative import of ros.node is allowed statically ...


def test_the_runtime_check_finds_what_is_loaded_indirectly(broken):
    found = import_rules.runtime_violations(broken)
    assert "bags: importing its modules loads matplotlib" in found
    # ... but ros.node imports rclpy, which ros.logic must not load
    assert "ros.logic: importing its modules loads rclpy" in found
    assert not any(v.startswith("core:") for v in found)  # the function-level import never ran


def test_no_module_over_500_lines():
    """A module that grows past 500 lines is split by concern (issue 8's rule)."""
    root = Path(__file__).resolve().parents[1] / "sdfric_ros"
    long = {str(p.relative_to(root)): n for p in root.rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 500}
    assert not long, long
