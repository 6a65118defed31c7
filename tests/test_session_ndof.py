"""A session on the 7-joint arm, end to end: files with seven joints' columns in and out."""

from __future__ import annotations

import numpy as np

from exo_ilc.config.scenario import load_scenario
from exo_ilc.io import csv_bytes
from exo_ilc.reference import Reference
from exo_ilc.session.session import Session
from exo_ilc.sim.setup import build_arms, build_plant
from tests.support.robots import SEVEN_JOINT_CONFIG


def test_a_seven_joint_session_learns_through_its_files(tmp_path):
    (tmp_path / "arm7.toml").write_text(SEVEN_JOINT_CONFIG)
    scenario = load_scenario(tmp_path / "arm7.toml")
    ref = scenario.reference()
    names = ["t", *(f"q_{j}" for j in scenario.joint_names)]  # columns named by joint
    (tmp_path / "ref.csv").write_bytes(csv_bytes(names, np.column_stack([ref.t, ref.q])))
    s = Session.create(tmp_path / "S", tmp_path / "ref.csv", config=tmp_path / "arm7.toml")
    assert s.joints == tuple(scenario.joint_names)
    plant = build_plant(scenario, "nonlinear", build_arms(scenario))
    errors = []
    for k in range(1, 4):
        s = Session.open(tmp_path / "S")
        ff = s.next_feedforward()
        assert ff.u_ff.shape == (len(ref.t), 7)
        sref: Reference = s.reference
        res = plant.run_trial(ff.u_ff, sref, scenario.feedback())
        d = res.data
        cols = ["t", *(f"{p}{j + 1}" for p in ("q", "qd", "qdd", "tau") for j in range(7))]
        table = np.column_stack([d.t, d.q, d.qd, d.qdd, res.torque])
        path = tmp_path / f"trial_{k}.csv"
        path.write_bytes(csv_bytes(cols, table))
        result = s.add(path)
        assert result.accepted, result.reason
        errors.append(max(result.record["max_abs_error"]))
    assert len(result.record["max_abs_error"]) == 7
    assert errors[-1] < 1e-3 < errors[0]
