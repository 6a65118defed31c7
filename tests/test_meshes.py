"""Mesh paths of a URDF: package://, relative, absolute, from ROS paths and installed packages."""

import shutil
from pathlib import Path

import pytest

from exo_ilc.meshes import package_dirs, resolve_mesh
from tests.support.robots import ROBOTS, erd_robots

UR5 = ROBOTS["ur5"]
UR5_BASE = "package://example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"


@pytest.fixture
def no_ros(monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)


def _package(root: Path, name: str = "my_arm") -> Path:
    """A description package ``root/<name>`` with one mesh, ``meshes/link.obj``."""
    mesh = root / name / "meshes" / "link.obj"
    mesh.parent.mkdir(parents=True)
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    return mesh


def _urdf(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "robot.urdf"
    path.write_text('<robot name="r"><link name="a"/></robot>')
    return path


def test_package_path_from_the_urdf_own_folders(no_ros):
    """example-robot-data's package:// paths name folders above the URDF."""
    found = resolve_mesh(UR5_BASE, UR5)
    assert found == erd_robots() / "ur_description/meshes/ur5/visual/base.dae"
    assert found.is_file()


def test_package_path_from_the_installed_description_package(tmp_path, no_ros):
    """A copy of the URDF far from the package still finds the installed package's meshes."""
    copy = tmp_path / "elsewhere" / "ur5.urdf"
    copy.parent.mkdir()
    shutil.copy(UR5, copy)
    assert resolve_mesh(UR5_BASE, copy) == resolve_mesh(UR5_BASE, UR5)
    assert erd_robots().parent.parent in package_dirs(copy)


@pytest.mark.parametrize(
    "variable,suffix", [("ROS_PACKAGE_PATH", ""), ("AMENT_PREFIX_PATH", "share")]
)
def test_package_path_from_ros_environment(tmp_path, monkeypatch, no_ros, variable, suffix):
    mesh = _package(tmp_path / "ws" / suffix)
    urdf = _urdf(tmp_path / "robot")
    assert resolve_mesh("package://my_arm/meshes/link.obj", urdf) is None
    monkeypatch.setenv(variable, f"/nonexistent:{tmp_path / 'ws'}")
    assert resolve_mesh("package://my_arm/meshes/link.obj", urdf) == mesh


def test_package_folder_itself_among_the_urdf_parents(tmp_path, no_ros):
    """package://my_arm/... with the URDF inside my_arm/urdf/ (a ROS package's own layout)."""
    mesh = _package(tmp_path)
    urdf = _urdf(tmp_path / "my_arm" / "urdf")
    assert resolve_mesh("package://my_arm/meshes/link.obj", urdf) == mesh


def test_relative_absolute_and_file_uri(tmp_path, no_ros):
    mesh = _package(tmp_path)
    urdf = _urdf(tmp_path / "my_arm" / "urdf")
    assert resolve_mesh("../meshes/link.obj", urdf) == mesh
    assert resolve_mesh("meshes/link.obj", urdf) == mesh  # from a parent of the URDF
    assert resolve_mesh(str(mesh), urdf) == mesh
    assert resolve_mesh(f"file://{mesh}", urdf) == mesh


@pytest.mark.parametrize(
    "filename",
    ["package://my_arm/meshes/nope.obj", "package://other/meshes/link.obj", "meshes/nope.obj"],
)
def test_missing_mesh_is_none(tmp_path, no_ros, filename):
    _package(tmp_path)
    assert resolve_mesh(filename, _urdf(tmp_path / "my_arm" / "urdf")) is None
