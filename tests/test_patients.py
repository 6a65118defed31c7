"""Virtual patients (exo_ilc.sim.patients) of the paper's arm and of the seven-joint arm."""

from __future__ import annotations

import pytest

from exo_ilc.arm import SEVEN_JOINTS, LimbParameters
from exo_ilc.config.scenario import Scenario, load_scenario
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.sim.patients import Population, draw_patients


def test_a_seven_joint_patient_is_the_three_joint_patient_with_a_hand_of_their_own():
    three = draw_patients(4, seed=11, population=Population(strength_cv=0.2))
    seven = draw_patients(4, seed=11, population=Population(strength_cv=0.2, joints=7))
    for a, b in zip(three, seven, strict=True):
        assert (a.sex, a.height, a.body_mass, a.noise_seed) == (
            b.sex,
            b.height,
            b.body_mass,
            b.noise_seed,
        )
        assert a.strength == b.strength and b.joints == 7
        for key in ("mass_factor", "length_factor", "com_shift"):
            mine, theirs = getattr(a, key), getattr(b, key)
            assert len(theirs) == 3 and theirs[:2] == mine  # upper arm, forearm; then the hand
        assert len(b.effort_limit) == 7


def test_a_seven_joint_population_limits_the_joints_by_the_arms_own_strength():
    assert Population().effort_limit == (40.0, 40.0, 30.0)
    assert Population(joints=7).effort_limit == tuple(lim.effort for _, _, lim in SEVEN_JOINTS)
    with pytest.raises(ExoIlcInputError, match="effort_limit: expected 7 numbers"):
        Population(joints=7, effort_limit=(40.0, 40.0, 30.0))
    with pytest.raises(ExoIlcInputError, match="joints must be 3 or 7"):
        Population(joints=4)
    assert (
        "joints" not in Population().describe() and Population(joints=7).describe()["joints"] == 7
    )


def test_a_seven_joint_patients_scenario_builds_their_true_arm(tmp_path):
    (tmp_path / "s.toml").write_text(
        "[arm]\njoints = 7\n[reference]\nq_final = 0.3\n[feedback]\nkp = 10.0\nkv = 6.0\n"
    )
    base = load_scenario(tmp_path / "s.toml")
    patient = draw_patients(1, seed=2, population=Population(joints=7, strength_cv=0.1))[0]
    scenario = Scenario(base.config).with_config(patient.scenario_override())
    assert scenario.n_joints == 7 and isinstance(scenario.arm_parameters(), LimbParameters)
    nominal, true = patient.nominal_parameters(), patient.true_parameters()
    for seg, real, factor in zip(nominal.segments, true.segments, patient.mass_factor, strict=True):
        assert real.mass == pytest.approx(factor * seg.mass)
    assert scenario.config["nonlinear"]["effort_limit"] == list(patient.effort_limit)
