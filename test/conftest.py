"""Shared fixtures: the paper's disk and points, an isolated ROS domain per test, the params files."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from sdfric_ros.core.config import load_config

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"

# A suite started in the background (``make test &``, a CI runner's job) inherits SIGINT ignored, and every
# process it starts would inherit that too: a test that sends a child SIGINT (as Ctrl-C does) would then
# test nothing -- the sweep CLI, which leaves Python's default handling in place, ignored it.  The tests
# send their signals themselves: the children get SIGINT's default disposition, as in a terminal.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def domain():
    """A ROS_DOMAIN_ID in 10..39 held for this test only (file lock; see sdfric_ros.ros.harness)."""
    from sdfric_ros.ros.harness import allocate_domain
    with allocate_domain() as d:
        yield d.id


@pytest.fixture
def base_params() -> Path:
    return CONFIG / "sdfric.yaml"


@pytest.fixture(scope="session")
def paper():
    return load_config()


@pytest.fixture(scope="session")
def disk(paper):
    return paper.disk
