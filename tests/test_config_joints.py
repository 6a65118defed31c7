"""Per-joint scenario keys on arms of any number of joints (exo_ilc.config.joints)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exo_ilc.arm import SEVEN_JOINTS, LimbParameters
from exo_ilc.config.scenario import load_scenario
from exo_ilc.errors import ExoIlcInputError

ARM7_URDF = Path(__file__).resolve().parents[1] / "urdf" / "exo_arm7.urdf"
SEVEN = tuple(name for name, _, _ in SEVEN_JOINTS)
#: The keys an arm of other than three joints must be given (the paper's are for three).
GAINS7 = (
    "[reference]\nq_final = [0.5, 0.4, 0.3, 0.6, 0.2, 0.1, 0.1]\n"
    "[feedback]\nkp = [10.0, 25.0, 5.0, 2.0, 2.0, 2.0, 2.0]\n"
    "kv = { shoulder_abduction = 4.6, shoulder_flexion = 15.0, shoulder_internal_rotation = 5.0,"
    " elbow_flexion = 6.0, forearm_pronation = 3.0, wrist_flexion = 3.0,"
    " wrist_radial_deviation = 3.0 }\n"
)


def _load(tmp_path, text: str):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return load_scenario(p)


def test_the_seven_joint_arm_takes_its_joints_from_the_arm(tmp_path):
    s = _load(tmp_path, "[arm]\njoints = 7\n" + GAINS7)
    assert s.n_joints == 7 and s.joint_names == SEVEN
    assert isinstance(s.arm_parameters(), LimbParameters)
    c = s.config
    assert c["feedback"]["kv"] == [4.6, 15.0, 5.0, 6.0, 3.0, 3.0, 3.0]  # the table, in q's order
    # the paper's defaults whose entries are all equal apply to every joint
    assert c["reference"]["q_initial"] == [0.0] * 7 and c["initial_state"]["q_offset"] == [0.0] * 7
    assert c["patient"]["error_gain"] == [50.0] * 7 and c["nonlinear"]["effort_limit"] == []
    # the paper's eta is defined for its three joints: none by default on other arms
    t = np.linspace(0.0, 5.0, 11)
    np.testing.assert_array_equal(s.disturbance()(t), np.zeros((11, 7)))
    assert s.reference().q.shape[1] == 7 and s.paper_law().n == 7


def test_a_scenario_naming_a_urdf_takes_its_joints_from_the_file(tmp_path):
    s = _load(tmp_path, f'[arm]\nurdf = "{ARM7_URDF}"\n' + GAINS7)
    assert s.n_joints == 7 and s.joint_names == SEVEN and s.arm_parameters() is None


def test_the_paper_arms_urdf_keeps_the_papers_values(tmp_path):
    paper = load_scenario().config
    s = _load(tmp_path, f'[arm]\nurdf = "{ARM7_URDF.with_name("exo_arm.urdf")}"\n')
    assert s.n_joints == 3
    for table in ("reference", "feedback", "disturbance", "patient"):
        assert s.config[table] == paper[table]


def test_an_arm_of_another_count_must_be_given_the_papers_three_joint_values(tmp_path):
    with pytest.raises(ExoIlcInputError) as info:
        _load(tmp_path, "[arm]\njoints = 7\n")
    message = str(info.value)
    assert "\n" not in message and str(tmp_path / "s.toml") in message
    assert "reference.q_final, feedback.kp, feedback.kv: the arm has 7 joints" in message


def test_a_table_by_joint_name_changes_the_joints_it_names(tmp_path):
    s = _load(
        tmp_path,
        "[feedback]\nkp = { elbow_flexion = 5.0 }\nkv = 3.0\n"
        '[disturbance]\nelbow_flexion = [{ type = "const", value = 0.5 }]\n'
        "[law]\ntype = 'pd_type'\n"
        "params = { gp = { shoulder_abduction = 1.0, shoulder_flexion = 2.0, elbow_flexion = 3.0 } }\n",
    )
    assert s.config["feedback"]["kp"] == [10.0, 25.0, 5.0]
    assert s.config["feedback"]["kv"] == [3.0, 3.0, 3.0]  # one number: every joint
    assert s.law_params["gp"] == [1.0, 2.0, 3.0]
    eta = s.disturbance()(np.array([1.0]))
    np.testing.assert_allclose(eta[0], [0.1, 9.8, 0.5])  # joint 3's paper term replaced


def test_the_seven_joint_disturbance_by_name_or_number(tmp_path):
    s = _load(
        tmp_path,
        "[arm]\njoints = 7\n" + GAINS7 + "[disturbance]\n"
        'joint2 = [{ type = "const", value = 1.0 }]\n'
        'wrist_flexion = [{ type = "const", value = 2.0 }]\n',
    )
    np.testing.assert_array_equal(s.disturbance()(np.array([0.0]))[0], [0, 1, 0, 0, 0, 2, 0])


@pytest.mark.parametrize(
    "text,match",
    [
        ("[feedback]\nkp = [1.0, 2.0]\n", r"^.*: feedback.kp: expected 3 entries, one per joint"),
        (
            "[arm]\njoints = 7\n" + GAINS7 + "[initial_state]\nq_offset = [0.0, 0.0, 0.0]\n",
            r"initial_state.q_offset: expected 7 entries, one per joint \(shoulder_abduction,",
        ),
        ("[feedback]\nkp = { elbow = 1.0 }\n", "feedback.kp: unknown joint 'elbow'"),
        (
            "[nonlinear]\neffort_limit = { elbow_flexion = 3.0 }\n",
            "nonlinear.effort_limit: joint 'shoulder_abduction' not given",
        ),
        (
            "[feedback]\nkv = { elbow_flexion = -1.0 }\n",
            "feedback.kv.elbow_flexion: -1.0 is outside",
        ),
        (
            "[disturbance]\njoint4 = []\n",
            r"disturbance.joint4: not a joint of the arm \(joint1..joint3",
        ),
        ("[disturbance]\nelbow = []\n", "disturbance.elbow: not a joint of the arm"),
        (
            "[disturbance]\njoint3 = []\nelbow_flexion = []\n",
            "disturbance.elbow_flexion: joint 'elbow_flexion' is given twice",
        ),
        (
            "[nonlinear]\npatient_mass_factor = [1.0, 1.1, 1.2]\n",
            r"patient_mass_factor: expected 2 entries, one per segment \(upper_arm, forearm_hand\)",
        ),
        (
            "[arm]\njoints = 7\n"
            + GAINS7
            + "[nonlinear]\npatient_com_shift = { forearm_hand = 0.1 }\n",
            "nonlinear.patient_com_shift: unknown segment 'forearm_hand'",
        ),
        ("[arm]\njoints = 5\n", r"arm.joints: 5 is not one of \[3, 7\]"),
        (
            f'[arm]\njoints = 7\nurdf = "{ARM7_URDF}"\n',
            "arm.joints: read for the anthropometric arm only",
        ),
        ('[arm]\nurdf = "none.urdf"\n', "arm.urdf: URDF file not found"),
        (
            f'[arm]\nurdf = "{ARM7_URDF}"\n'
            + GAINS7
            + "[nonlinear]\npatient_mass_factor = [1.0, 1.2]\n",
            "nonlinear.patient_mass_factor: per-segment factors need the anthropometric arm",
        ),
        (
            f'[arm]\nurdf = "{ARM7_URDF}"\n' + GAINS7 + "[nonlinear]\npatient_com_shift = 0.1\n",
            "nonlinear.patient_com_shift: only the anthropometric arm can be changed so",
        ),
        (
            "[law]\ntype = 'pd_type'\nparams = { gd = { elbow_flexion = 1.0 } }\n",
            "law.params.gd: joint 'shoulder_abduction' not given",
        ),
    ],
)
def test_per_joint_values_that_do_not_fit_the_arm_are_one_line(tmp_path, text, match):
    with pytest.raises(ExoIlcInputError, match=match) as info:
        _load(tmp_path, text)
    assert "\n" not in str(info.value) and str(tmp_path / "s.toml") in str(info.value)


def test_an_override_is_checked_against_the_arm(tmp_path):
    s = _load(tmp_path, "[arm]\njoints = 7\n" + GAINS7)
    assert s.overridden({"feedback": {"kp": 4.0}}, "--kp").config["feedback"]["kp"] == [4.0] * 7
    with pytest.raises(ExoIlcInputError, match="^.*: feedback.kp: expected 7 entries"):
        s.overridden({"feedback": {"kp": [1.0, 2.0, 3.0]}}, "--kp")


def test_a_reference_file_has_a_column_per_joint_of_the_arm(tmp_path):
    t = np.linspace(0.0, 1.0, 251)
    q = np.outer(np.sin(np.pi * t) ** 2, np.linspace(0.1, 0.7, 7))
    np.savetxt(tmp_path / "reach7.csv", np.column_stack([t, q]), delimiter=",")
    np.savetxt(tmp_path / "reach3.csv", np.column_stack([t, q[:, :3]]), delimiter=",")
    text = "[run]\nduration = 1.0\ndt = 0.004\n[arm]\njoints = 7\n" + GAINS7

    def from_file(name):
        return _load(
            tmp_path,
            text.replace("[reference]\n", f'[reference]\ntype = "file"\nfile = "{name}"\n'),
        )

    np.testing.assert_allclose(from_file("reach7.csv").reference().q, q, atol=1e-12)
    with pytest.raises(ExoIlcInputError, match=r"expected columns t, q1..q7, got 4 columns"):
        from_file("reach3.csv").reference()


def test_an_override_by_joint_name_changes_that_joint():
    s = load_scenario().overridden({"feedback": {"kv": {"shoulder_flexion": 9.0}}}, "--kv")
    assert s.config["feedback"]["kv"] == [4.6, 9.0, 6.0]


def test_an_arm_named_on_the_command_line_chooses_the_defaults_for_its_joints(tmp_path):
    from exo_ilc.config.scenario import load_run_scenario

    (tmp_path / "s.toml").write_text("[arm]\njoints = 7\n" + GAINS7)
    s = load_run_scenario(tmp_path / "s.toml", arm={"urdf": str(ARM7_URDF)})
    assert s.n_joints == 7 and s.config["arm"]["urdf"] == str(ARM7_URDF)
    paper_urdf = str(ARM7_URDF.with_name("exo_arm.urdf"))
    assert load_scenario(arm={"urdf": paper_urdf}).config["feedback"]["kp"] == [10.0, 25.0, 2.0]
    with pytest.raises(ExoIlcInputError, match=r"feedback.kp, feedback.kv: the arm has 7"):
        load_scenario(arm={"joints": 7})
