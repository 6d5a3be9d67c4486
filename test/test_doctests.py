"""The runnable examples in the docstrings (numpydoc ``Examples`` sections) of every pure module."""

from __future__ import annotations

import doctest
import importlib

import pytest

WITH_EXAMPLES = [
    "sdfric_ros.core.errors", "sdfric_ros.core.contracts", "sdfric_ros.core.parameters",
    "sdfric_ros.core.validation",
    "sdfric_ros.core.exponential", "sdfric_ros.core.simulator", "sdfric_ros.core.slip", "sdfric_ros.core.batch",
    "sdfric_ros.core.batch_kernel", "sdfric_ros.bags.cdr_messages",
    "sdfric_ros.core.stability", "sdfric_ros.core.loop_stability", "sdfric_ros.core.envelope", "sdfric_ros.core.extrema",
    "sdfric_ros.core.point_analysis",
    "sdfric_ros.core.diagnostics", "sdfric_ros.core.formatting", "sdfric_ros.core.progress", "sdfric_ros.core.files",
    "sdfric_ros.bags.interfaces", "sdfric_ros.bags.metadata", "sdfric_ros.bags.records", "sdfric_ros.bags.cdr",
    "sdfric_ros.bags.writer", "sdfric_ros.bags.reader", "sdfric_ros.bags.analysis",
    "sdfric_ros.charts.figure", "sdfric_ros.charts.curves", "sdfric_ros.charts.stability",
    "sdfric_ros.ros.logic", "sdfric_ros.ros.params",
]


@pytest.mark.parametrize("module", WITH_EXAMPLES)
def test_docstring_examples(module: str) -> None:
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0, result
