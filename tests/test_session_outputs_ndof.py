"""6- and 7-joint sessions (UR5, Unitree z1): every output has one entry per joint.

The sessions are made as a user would (``session new --reference ref.csv --urdf ARM --config
gains.toml``, the config naming no ``reference.q_final``), then two trials of the nonlinear
arm (masses +20 %) are added; status (table, ``--json``, figure), report and play follow.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from exo_ilc.cli import main
from exo_ilc.io import csv_bytes
from exo_ilc.reference import Reference
from exo_ilc.report.movement import trial_measures
from exo_ilc.session.session import Session
from exo_ilc.sim.setup import build_arms, build_plant
from tests.support.robots import ROBOTS, erd_robots
from tests.support.sessions import stored_positions

ARMS = {
    "ur5": (ROBOTS["ur5"], [0.3, -0.4, 0.5, -0.2, 0.3, 0.1], [0.0] * 6),
    "z1": (
        erd_robots() / "z1_description" / "urdf" / "z1.urdf",
        [0.3, 0.5, -0.5, 0.2, 0.2, 0.2, -0.3],
        [0.0, 0.1, -0.1, 0.0, 0.0, 0.0, -0.1],
    ),
}
GAINS = "[feedback]\nkp = 225.0\nkv = 30.0\n[nonlinear]\npatient_mass_factor = 1.2\n"


def _session(work, name):
    urdf, q_final, q_initial = ARMS[name]
    n = len(q_final)
    (work / "gains.toml").write_text(GAINS)
    ref = Reference.quintic(q_final, 0.5, 0.004, q_initial)
    cols = ["t", *(f"q{j + 1}" for j in range(n))]
    (work / "ref.csv").write_bytes(csv_bytes(cols, np.column_stack([ref.t, ref.q])))
    argv = ["session", "new", str(work / "S"), "--reference", str(work / "ref.csv")]
    assert main([*argv, "--urdf", str(urdf), "--config", str(work / "gains.toml")]) == 0
    s = Session.open(work / "S")
    plant = build_plant(s.scenario, "nonlinear", build_arms(s.scenario, work / "arms"))
    for k in (1, 2):
        s = Session.open(work / "S")
        res = plant.run_trial(s.next_feedforward().u_ff, s.reference, s.scenario.feedback())
        d = res.data
        cols = ["t", *(f"{p}{j + 1}" for p in ("q", "qd", "qdd", "tau") for j in range(n))]
        path = work / f"trial_{k}.csv"
        path.write_bytes(csv_bytes(cols, np.column_stack([d.t, d.q, d.qd, d.qdd, res.torque])))
        assert main(["session", "add", str(work / "S"), str(path)]) == 0
    return work / "S", n


@pytest.fixture(scope="module", params=sorted(ARMS))
def ndof(request, tmp_path_factory):
    return _session(tmp_path_factory.mktemp(request.param), request.param)


@pytest.mark.slow
def test_status_table_has_one_error_column_per_joint(ndof, capsys):
    root, n = ndof
    assert main(["session", "status", str(root), "--figure", str(root.parent / "st.svg")]) == 0
    out = capsys.readouterr().out
    errors = out.split("\n\n")[1]  # the error table (the movement table follows)
    rows = [ln for ln in errors.splitlines() if ln.startswith("| ")]
    header = rows[0].split(" | ")
    assert [h for h in header if h.startswith("max abs e")][-1] == f"max abs e{n} (rad)"
    assert sum(h.startswith("max abs e") for h in header) == n
    assert {ln.count("|") for ln in rows} == {n + 6}, out  # every row as wide as the header
    assert len(rows) == 3  # the header and the two trials
    assert f"{n} joints:" in out
    svg = (root.parent / "st.svg").read_text()
    names = Session.open(root).joints
    assert all(f"q{j + 1} {name.replace('_', ' ')}" in svg for j, name in enumerate(names))


def test_status_json_lists_every_joint(ndof, capsys):
    root, n = ndof
    assert main(["session", "status", str(root), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["joints"]) == n and doc["joints"] == list(Session.open(root).joints)
    assert [len(t["max_abs_error"]) for t in doc["trials"]] == [n, n]
    assert [len(t["peak_torque"]) for t in doc["trials"]] == [n, n]
    assert all(t["accepted"] for t in doc["trials"])
    for row, record in zip(doc["trials"], Session.open(root).records(), strict=True):
        got, want = row["movement"], trial_measures(*stored_positions(root, record, n))
        assert len(got["range_of_motion"]) == len(got["peak_joint_speed"]) == n
        for key in want:
            assert got[key] == pytest.approx(want[key], rel=1e-9, abs=1e-12), key


@pytest.mark.slow
def test_status_table_has_one_range_of_motion_column_per_joint(ndof, capsys):
    root, n = ndof
    assert main(["session", "status", str(root)]) == 0
    movement = capsys.readouterr().out.split("\n\n")[3]
    rows = [ln for ln in movement.splitlines() if ln.startswith("| ")]
    assert sum(h.startswith("ROM q") for h in rows[0].split(" | ")) == n, movement
    assert {ln.count("|") for ln in rows} == {n + 5} and len(rows) == 3, movement


@pytest.mark.slow
def test_report_of_an_n_joint_session_is_written(ndof, capsys):
    root, n = ndof
    page = root.parent / "report.html"
    assert main(["session", "report", str(root), "--html", str(page)]) == 0
    text = page.read_text()
    inline = text.split("var EXO_DATA = ", 1)[1].split(";\n", 1)[0]
    data = json.loads(inline)  # what the page draws: one entry per joint everywhere
    assert len(data["joints"]) == len(data["effort_limit"]) == len(data["q_ref_deg"]) == n
    assert [len(t["max_abs_error"]) for t in data["trials"]] == [n, n]
    assert len(data["next"]["u_ff"]) == n


@pytest.mark.slow
def test_play_of_an_n_joint_session_is_written(ndof, capsys):
    root, n = ndof
    page = root.parent / "play.html"
    assert main(["play", str(root), "--html", str(page)]) == 0
    assert page.stat().st_size > 10_000


def test_session_new_on_a_urdf_arm_still_needs_the_gains_it_cannot_read(tmp_path, capsys):
    urdf, q_final, q_initial = ARMS["ur5"]
    ref = Reference.quintic(q_final, 0.5, 0.004, q_initial)
    cols = ["t", *(f"q{j + 1}" for j in range(6))]
    (tmp_path / "ref.csv").write_bytes(csv_bytes(cols, np.column_stack([ref.t, ref.q])))
    (tmp_path / "kp.toml").write_text("[feedback]\nkp = 225.0\n")
    argv = ["session", "new", str(tmp_path / "S"), "--reference", str(tmp_path / "ref.csv")]
    assert main([*argv, "--urdf", str(urdf), "--config", str(tmp_path / "kp.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "kp.toml: feedback.kv:" in err and "q_final" not in err
    assert not (tmp_path / "S" / "session.json").exists()
