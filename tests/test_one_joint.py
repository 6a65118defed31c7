"""An arm of one joint with the session's default law: ``session add`` and ``compare`` run."""

from __future__ import annotations

import numpy as np
import pytest

from exo_ilc.cli import main
from exo_ilc.config.scenario import load_scenario
from exo_ilc.io import csv_bytes
from exo_ilc.session.session import Session
from exo_ilc.sim.setup import build_arms, build_plant

URDF = """<?xml version="1.0"?>
<robot name="arm1">
  <link name="base"/>
  <link name="forearm">
    <inertial>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="base"/>
    <child link="forearm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="30" velocity="10" lower="-0.1" upper="2.6"/>
  </joint>
</robot>
"""


@pytest.fixture
def one_joint(tmp_path):
    (tmp_path / "arm1.urdf").write_text(URDF)
    (tmp_path / "one.toml").write_text(
        f'[arm]\nurdf = "{tmp_path / "arm1.urdf"}"\n'
        '[run]\nduration = 1.0\ndt = 0.004\nplants = ["nonlinear"]\n'
        "[reference]\nq_final = [0.8]\n"
        "[feedback]\nkp = 225.0\nkv = 30.0\n"
        "[nonlinear]\npatient_mass_factor = 1.2\n"
    )
    return tmp_path


def test_session_add_on_a_one_joint_arm_learns_with_newton_ilc(one_joint):
    d = one_joint
    scenario = load_scenario(d / "one.toml")
    ref = scenario.reference()
    (d / "ref.csv").write_bytes(csv_bytes(["t", "q1"], np.column_stack([ref.t, ref.q])))
    assert main(["session", "new", str(d / "S"), "--reference", str(d / "ref.csv"),
                 "--config", str(d / "one.toml"), "--law", "newton_ilc"]) == 0  # fmt: skip
    plant = build_plant(scenario, "nonlinear", build_arms(scenario))
    errors = []
    for k in range(1, 4):
        s = Session.open(d / "S")
        assert s.law_name == "newton_ilc"
        res = plant.run_trial(s.next_feedforward().u_ff, s.reference, scenario.feedback())
        x = res.data
        path = d / f"trial_{k}.csv"
        table = np.column_stack([x.t, x.q, x.qd, x.qdd, res.torque])
        path.write_bytes(csv_bytes(["t", "q1", "qd1", "qdd1", "tau1"], table))
        assert main(["session", "add", str(d / "S"), str(path)]) == 0
        record = Session.open(d / "S").records()[-1]
        assert record["accepted"]
        errors.append(record["max_abs_error"][0])
    assert errors[-1] < 1e-4 < errors[0]  # measured: 0.024, 5.9e-4, 2.0e-5 rad


def test_compare_on_a_one_joint_arm_runs_newton_ilc(one_joint, capsys):
    d = one_joint
    argv = ["compare", "--config", str(d / "one.toml"), "--laws", "newton_ilc"]
    argv += ["--scenarios", "mass_mismatch", "--iterations", "3", "--workers", "1"]
    assert main([*argv, "--out", str(d / "cmp"), "--no-progress"]) == 0
    rows = (d / "cmp" / "compare.csv").read_text().splitlines()
    assert rows[1].startswith("newton_ilc,mass_mismatch,nonlinear,")
    assert float(rows[1].split(",")[4]) < 1e-4  # final max |e|: measured 2.0e-5 rad
