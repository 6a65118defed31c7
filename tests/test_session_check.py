"""exo_ilc.session.check: the reference against the patient's ranges, speeds and torques."""

from __future__ import annotations

import pinocchio as pin
import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.session.check import check_session
from tests.support.sessions import make_session


def test_every_joint_is_checked_for_range_speed_and_torque(tmp_path):
    session = make_session(tmp_path / "S", duration=1.0)
    report = check_session(session.root)
    lines = report.lines()
    assert len(report.findings) == 9 and len(lines) == 10
    assert report.ok and "is feasible" in lines[-1]
    by = {(f.joint, f.quantity): f for f in report.findings}
    # the elbow's reference starts 5 degrees from its lower limit: a warning, not an error
    elbow = by[("elbow_flexion", "range")]
    assert elbow.level == "warning" and "margin 5.0 deg" in elbow.text
    # the torque is RNEA along the reference on the nominal arm
    ref, model = session.reference, session.model.model
    data = model.createData()
    peak = max(
        abs(pin.rnea(model, data, ref.q[k], ref.qd[k], ref.qdd[k])[0]) for k in range(ref.t.size)
    )
    f = by[("shoulder_abduction", "torque")]
    assert f"{peak:.3g} N m" in f.text
    assert f.margin == pytest.approx(1 - peak / session.effort_limit[0])


def test_small_torque_margins_warn(tmp_path):
    config = tmp_path / "weak.toml"
    config.write_text("[nonlinear]\neffort_limit = [4.2, 3.5, 1.3]\n")
    session = make_session(tmp_path / "S", duration=1.0, config=config)
    report = check_session(session.root)
    assert report.ok
    warned = {(f.joint, f.quantity) for f in report.findings if f.level == "warning"}
    assert ("shoulder_abduction", "torque") in warned
    assert ("elbow_flexion", "torque") in warned
    assert ("shoulder_flexion", "speed") not in warned


def test_a_reference_faster_than_the_joints_allow_is_not_feasible(tmp_path):
    session = make_session(tmp_path / "S", duration=0.3)
    report = check_session(session.root)
    assert not report.ok
    errors = [(f.joint, f.quantity) for f in report.findings if f.level == "error"]
    assert ("shoulder_abduction", "speed") in errors
    assert "NOT feasible" in report.lines()[-1]
    assert report.to_json()["ok"] is False


def test_not_a_session_is_one_line(tmp_path):
    with pytest.raises(ExoIlcInputError) as err:
        check_session(tmp_path)
    assert "\n" not in str(err.value)
