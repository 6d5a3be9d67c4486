"""Shared fixtures: the paper's disk and points from config/paper.yaml."""

from __future__ import annotations

import pytest

from sdfric_ros.config import load_config


@pytest.fixture(scope="session")
def paper():
    return load_config()


@pytest.fixture(scope="session")
def disk(paper):
    return paper.disk
