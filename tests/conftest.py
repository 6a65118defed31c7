"""Shared fixtures: the paper arm's URDF, and the fixtures of the output-folder commands."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.outputs import (  # noqa: F401 - fixtures
    cli,
    full_disk,
    paper_run,
    read_only,
    small_run,
)
from tests.support.robots import ARM_URDF


@pytest.fixture(scope="session")
def arm_urdf() -> Path:
    return ARM_URDF
