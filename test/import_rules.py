"""The package's import rules and a checker for them (used by test_import_rules.py, and testable itself).

Imports point one way: ``cli -> bench -> ros -> {bags, charts} -> core`` and ``cli -> sweep -> core``.
``core`` imports nothing of the package outside ``core`` and never rclpy,
matplotlib, dask, xarray or zarr (numba only in ``core.batch_compiled``, when a batch first runs);
``sweep`` never imports ros, bags, charts nor matplotlib; ``bags`` and ``charts`` never import each other; only ``ros/``
imports rclpy, and not ``ros/logic``, ``ros/monitor_logic`` nor ``ros/params``; nothing imports
``cli/``.

Two checks, because either alone misses something:

* :func:`static_violations` reads every module's source and looks at *every*
  ``import`` statement, function-level ones included (they run only when the
  function is called, so an import-time check cannot see them);
* :func:`runtime_violations` imports each rule's modules in a fresh
  interpreter and looks at ``sys.modules``, which catches what a module pulls
  in indirectly (a third-party package importing rclpy, say).
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

PACKAGE = "sdfric_ros"
SUBPACKAGES = ("core", "bags", "charts", "ros", "bench", "cli", "sweep")


@dataclass(frozen=True)
class Rule:
    """What the modules under ``scope`` (a dotted path inside the package) must not import."""

    scope: str
    internal: tuple[str, ...]  #: subpackages of sdfric_ros
    external: tuple[str, ...]  #: top-level third-party modules


_ROS_ONLY = ("rclpy", "rosidl_runtime_py", "rclpy_message_converter")
_DISTRIBUTED = ("dask", "distributed", "xarray", "zarr")
RULES = (
    Rule("__init__", SUBPACKAGES, _ROS_ONLY + ("matplotlib", "numpy", "scipy")),
    Rule("core", ("bags", "charts", "ros", "bench", "cli", "sweep"),
         _ROS_ONLY + ("matplotlib", "rosbags", "mcap") + _DISTRIBUTED),
    Rule("bags", ("charts", "ros", "bench", "cli", "sweep"), _ROS_ONLY + ("matplotlib",) + _DISTRIBUTED),
    Rule("charts", ("bags", "ros", "bench", "cli", "sweep"), _ROS_ONLY + _DISTRIBUTED),
    Rule("sweep", ("bags", "charts", "ros", "bench", "cli"), _ROS_ONLY + ("matplotlib",)),
    Rule("ros", ("bench", "cli", "sweep"), _DISTRIBUTED),
    Rule("ros.logic", ("bench", "cli"), _ROS_ONLY + ("matplotlib",)),
    Rule("ros.params", ("bench", "cli"), _ROS_ONLY + ("matplotlib",)),
    Rule("ros.monitor_logic", ("bench", "cli"), _ROS_ONLY + ("matplotlib",)),
    Rule("bench", ("cli",), ()),
)


def modules(root: Path) -> dict[str, Path]:
    """Every module of the package under ``root`` (the directory holding ``sdfric_ros/``): name -> file."""
    out = {}
    for path in sorted((root / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def rules_for(module: str) -> list[Rule]:
    """The rules that apply to a module (every rule whose scope contains it)."""
    inner = module.split(".", 1)[1] if "." in module else "__init__"
    return [r for r in RULES if inner == r.scope or inner.startswith(r.scope + ".")]


def imported_names(path: Path, module: str) -> list[tuple[int, str]]:
    """``(line, module name)`` of every import in a file, anywhere in it, relative imports resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            found.append((node.lineno, base))
            # ``from sdfric_ros import cli`` imports the subpackage sdfric_ros.cli
            found += [(node.lineno, f"{base}.{alias.name}") for alias in node.names if base == PACKAGE]
    return found


def _breaks(name: str, rule: Rule) -> str | None:
    parts = name.split(".")
    if parts[0] == PACKAGE:
        if len(parts) > 1 and parts[1] in rule.internal:
            return f"{rule.scope} must not import {PACKAGE}.{parts[1]}"
        return None
    if parts[0] in rule.external:
        return f"{rule.scope} must not import {parts[0]}"
    return None


def static_violations(root: Path) -> list[str]:
    """Every import statement of the package under ``root`` that breaks a rule, as ``file:line: ...`` lines."""
    out = []
    for module, path in modules(root).items():
        for rule in rules_for(module):
            for line, name in imported_names(path, module):
                reason = _breaks(name, rule)
                if reason:
                    out.append(f"{path.relative_to(root)}:{line}: imports {name} ({reason})")
    return sorted(set(out))


_PROBE = r"""
import importlib, json, sys
names, internal, external = json.loads(sys.argv[1])
for name in names:
    importlib.import_module(name)
bad = sorted(m for m in sys.modules
             if (m.split(".")[0] == "sdfric_ros" and len(m.split(".")) > 1 and m.split(".")[1] in internal)
             or m.split(".")[0] in external)
print(json.dumps(bad))
"""


def runtime_violations(root: Path, env: dict | None = None) -> list[str]:
    """For each rule, the forbidden modules in ``sys.modules`` after importing its modules in a fresh interpreter."""
    env = dict(os.environ if env is None else env)
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    names = list(modules(root))
    out = []
    for rule in RULES:
        scoped = [n for n in names if rule in rules_for(n) and not n.endswith("__main__")]
        if not scoped:
            continue
        probe = subprocess.run([sys.executable, "-c", _PROBE, json.dumps([scoped, rule.internal, rule.external])],
                               capture_output=True, text=True, env=env, cwd=root, timeout=300)
        if probe.returncode != 0:
            out.append(f"{rule.scope}: importing its modules failed: {probe.stderr.strip().splitlines()[-1:]}")
            continue
        out += [f"{rule.scope}: importing its modules loads {m}" for m in json.loads(probe.stdout)]
    return out
