"""Shared fixtures: an isolated ROS domain per test, the package's params files."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"


@pytest.fixture
def domain():
    """A ROS_DOMAIN_ID in 10..39 held for this test only (file lock; see sdfric_ros.harness)."""
    from sdfric_ros.harness import allocate_domain
    with allocate_domain() as d:
        yield d.id


@pytest.fixture
def base_params() -> Path:
    return CONFIG / "sdfric.yaml"
