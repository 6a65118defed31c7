"""Shared fixtures: the paper arm's URDF, and the fixtures of the output-folder commands."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.outputs import cli, full_disk, read_only, small_run  # noqa: F401 - fixtures
from tests.support.robots import ARM_URDF


@pytest.fixture(scope="session")
def arm_urdf() -> Path:
    return ARM_URDF
