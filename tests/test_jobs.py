"""exo_ilc.studies.paper: a paper run with the scenario's own URDF, and a reused output folder."""

import json

import numpy as np
import pytest

from exo_ilc.studies.paper import PLAYBACK, paper_job
from tests.support.outputs import SHORT
from tests.support.sessions import REPO


@pytest.mark.slow
def test_a_scenario_with_its_own_urdf_finishes_the_run(tmp_path):
    """`[arm] urdf = FILE` outside --out: run.json, trajectories and playback are written."""
    urdf = REPO / "urdf" / "exo_arm.urdf"
    (tmp_path / "s.toml").write_text(SHORT + f'[arm]\nurdf = "{urdf}"\n')
    out = tmp_path / "run"
    outcome = paper_job(out, config=tmp_path / "s.toml", progress=False)
    assert not outcome.interrupted
    run = json.loads((out / "run.json").read_text())
    assert run["urdf"]["nominal"] == str(urdf)
    traj = np.load(out / "trajectories.npz", allow_pickle=False)
    assert str(traj["nonlinear_urdf"]) == str(urdf)  # outside the run folder: absolute
    assert (out / PLAYBACK).stat().st_size > 10_000


@pytest.mark.slow
def test_reusing_out_replaces_the_previous_run_completely(tmp_path):
    """A rerun into the same folder removes the previous run's files (figures of a plant no
    longer run included) and leaves files that are not the run's alone."""
    from exo_ilc.io import RUN_MARKER, read_run_marker

    out = tmp_path / "run"
    (tmp_path / "both.toml").write_text(SHORT)
    (tmp_path / "lin.toml").write_text(SHORT + 'plants = ["linearized"]\n')
    paper_job(out, config=tmp_path / "both.toml", progress=False, playback=False)
    assert (out / "fig7_nonlinear.png").is_file()
    (out / "notes.txt").write_text("mine")  # not the run's: left alone
    paper_job(out, config=tmp_path / "lin.toml", progress=False, playback=False)
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if "nonlinear" in n], names
    assert "fig7_linearized.png" in names and "notes.txt" in names
    assert ".exo-ilc-previous" not in names and RUN_MARKER in names
    marker = read_run_marker(out)
    assert marker["kind"] == "paper" and marker["complete"] is True
    assert set(marker["files"]) == set(names) - {RUN_MARKER, "notes.txt"}
    run = json.loads((out / "run.json").read_text())
    assert run["kind"] == "exo-ilc paper" and list(run["iterations_completed"]) == ["linearized"]
