"""exo_ilc.sim.feasibility: which joint leaves its limits, when, and by how much."""

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.reference import Reference
from exo_ilc.sim.feasibility import check_feasibility
from exo_ilc.urdf import default_urdf


@pytest.fixture(scope="module")
def arm():
    return ArmModel.load(default_urdf())


def test_feasibility_reports_joint_time_and_amount(arm):
    ref = Reference.quintic([np.pi / 2, np.pi / 4, 3.0], 1.0, 1e-3)  # elbow beyond 2.618 rad
    data = arm.model.createData()
    A = np.array(
        [
            (lambda M: np.triu(M) + np.triu(M, 1).T)(pin.crba(arm.model, data, q).copy())
            for q in ref.q
        ]
    )
    n = np.array(
        [pin.nonLinearEffects(arm.model, data, q, v) for q, v in zip(ref.q, ref.qd, strict=True)]
    )
    need = np.einsum("kij,kj->ki", A, ref.qdd) + n
    limit = 0.9 * np.abs(need).max(axis=0)
    found = check_feasibility(arm, ref, limit)
    by = {(v.quantity, v.joint): v for v in found}
    names = arm.joint_names
    pos = by[("position", names[2])]
    upper = arm.model.upperPositionLimit[2]
    first = ref.t[np.flatnonzero(ref.q[:, 2] > upper)[0]]
    assert pos.first_time == pytest.approx(first)
    assert pos.amount == pytest.approx(3.0 - upper) and pos.worst_time == pytest.approx(1.0)
    for j in range(3):
        v = by[("torque", names[j])]
        k = np.abs(need[:, j]).argmax()
        assert v.worst_time == pytest.approx(ref.t[k])
        assert v.amount == pytest.approx(abs(need[k, j]) - limit[j], rel=1e-9)
        assert names[j] in str(v) and "N m" in str(v)
    assert not [v for v in check_feasibility(arm, Reference.quintic([0.1] * 3, 2.0, 1e-3))]
