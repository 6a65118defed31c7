"""exo_ilc.io.trajectories: the trajectories file (URDF paths, relative folders, bad files)."""

from pathlib import Path

import numpy as np
import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import (
    TRAJECTORIES,
    PlantTrajectories,
    Trajectories,
    read_trajectories,
    write_trajectories,
)


def _trajectories(urdf):
    t = np.linspace(0.0, 1.0, 11)
    q = np.arange(2 * 11 * 3, dtype=float).reshape(2, 11, 3)
    plant = PlantTrajectories(np.array([1, 5]), q, urdf)
    return Trajectories(t, q[0], {"nonlinear": plant}, ("a", "b", "c"))


def test_trajectories_store_urdf_inside_relative_outside_absolute(tmp_path):
    run = tmp_path / "run"
    inside = run / "urdf" / "arm.urdf"
    outside = tmp_path / "elsewhere" / "arm.urdf"
    write_trajectories(run, _trajectories(inside))
    with np.load(run / TRAJECTORIES) as npz:
        assert str(npz["nonlinear_urdf"]) == "urdf/arm.urdf"
    # the run folder moves with its URDF: the path still resolves
    moved = tmp_path / "moved"
    run.rename(moved)
    assert read_trajectories(moved).plants["nonlinear"].urdf == moved / "urdf" / "arm.urdf"
    write_trajectories(moved, _trajectories(outside))
    back = read_trajectories(moved)
    assert back.plants["nonlinear"].urdf == outside
    np.testing.assert_array_equal(back.plants["nonlinear"].iterations, [1, 5])
    assert back.joint_names == ("a", "b", "c")


def test_trajectories_relative_run_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_trajectories("run", _trajectories(Path("run/urdf/arm.urdf")))
    with np.load(tmp_path / "run" / TRAJECTORIES) as npz:
        assert str(npz["nonlinear_urdf"]) == "urdf/arm.urdf"


def test_unreadable_trajectories_are_one_line(tmp_path):
    with pytest.raises(ExoIlcInputError, match="no trajectories.npz"):
        read_trajectories(tmp_path)
    (tmp_path / TRAJECTORIES).write_bytes(b"garbage")
    with pytest.raises(ExoIlcInputError, match="not a readable trajectories file"):
        read_trajectories(tmp_path)


def test_plants_come_back_in_the_order_asked_then_by_name(tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    q = np.zeros((1, 11, 3))
    names = ("zeta", "linearized", "alpha", "nonlinear")
    plants = {name: PlantTrajectories(np.array([1]), q, None) for name in names}
    write_trajectories(tmp_path, Trajectories(t, q[0], plants, ("a", "b", "c")))
    asked = ("nonlinear", "musculoskeletal", "linearized")
    assert list(read_trajectories(tmp_path, asked).plants) == [
        "nonlinear",
        "linearized",
        "alpha",
        "zeta",
    ]
    assert list(read_trajectories(tmp_path).plants) == ["alpha", "linearized", "nonlinear", "zeta"]


def test_playback_offers_every_registered_plant_the_nonlinear_first():
    from exo_ilc.sim.plants import PLANTS, PLAYBACK_ORDER

    assert sorted(PLAYBACK_ORDER) == sorted(PLANTS) and PLAYBACK_ORDER[0] == "nonlinear"
