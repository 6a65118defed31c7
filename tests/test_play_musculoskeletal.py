"""A run of the musculoskeletal plant alone keeps its trajectories and plays back."""

from __future__ import annotations

import numpy as np

from exo_ilc.cli import main
from exo_ilc.io import PlantTrajectories, Trajectories, read_trajectories, write_trajectories
from exo_ilc.viz.scene import PlaybackData
from tests.support.robots import ARM_URDF


def test_musculoskeletal_trajectories_are_read_back_and_played(tmp_path, capsys):
    t = np.linspace(0.0, 0.5, 51)
    q = np.stack([np.outer(t, [1.0, 0.5, 0.2]) * k for k in (1, 2)])
    plants = {"musculoskeletal": PlantTrajectories(np.array([1, 2]), q, ARM_URDF)}
    write_trajectories(tmp_path, Trajectories(t, q[0], plants, ("q1", "q2", "q3")))
    assert sorted(read_trajectories(tmp_path).plants) == ["musculoskeletal"]
    data = PlaybackData.from_run_dir(tmp_path)
    assert data.plant == "musculoskeletal" and sorted(data.q) == [1, 2]
    out = tmp_path / "out" / "arm.html"
    assert main(["play", str(tmp_path), "--plant", "musculoskeletal", "--html", str(out)]) == 0
    assert out.stat().st_size > 1000


def test_play_speed_help_says_its_range(capsys):
    try:
        main(["play", "--help"])
    except SystemExit:
        pass
    assert "0.05 to 20" in " ".join(capsys.readouterr().out.split())
    assert main(["play", "x", "--html", "y.html", "--speed", "30"]) == 2
    assert "30 is outside [0.05, 20]" in capsys.readouterr().err
