"""Shared fixtures: the paper arm's URDF and example-robot-data robots."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ARM_URDF = REPO / "urdf" / "exo_arm.urdf"


def erd_robots() -> Path:
    share = importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")
    return Path(str(share)) / "example-robot-data" / "robots"


ROBOTS = {
    "exo_arm": ARM_URDF,
    "double_pendulum": erd_robots() / "double_pendulum_description/urdf/double_pendulum.urdf",
    "finger_edu": erd_robots() / "finger_edu_description/robots/finger_edu.urdf",
    "ur5": erd_robots() / "ur_description/urdf/ur5_robot.urdf",
}


@pytest.fixture(scope="session")
def arm_urdf() -> Path:
    return ARM_URDF
