"""exo_ilc.sim.torque_map: the torque map along a trajectory against Pinocchio's RNEA."""

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.sim.torque_map import torque_map_along
from exo_ilc.urdf import default_urdf


@pytest.fixture(scope="module")
def arm():
    return ArmModel.load(default_urdf())


def test_torque_map_matches_pinocchio(arm):
    """Torques and their derivatives in q against RNEA and its central differences."""
    rng = np.random.default_rng(4)
    q, qd, a = (rng.normal(size=(5, 3)) for _ in range(3))
    tm = torque_map_along(arm, q, qd, [1.0, 1.0, 1.0], a)
    data = arm.model.createData()
    for k in range(5):
        np.testing.assert_allclose(tm.torque(a)[k], pin.rnea(arm.model, data, q[k], qd[k], a[k]))
        h = 1e-6
        for i in range(3):
            dqk = np.zeros(3)
            dqk[i] = h
            fd = (
                pin.rnea(arm.model, data, q[k] + dqk, qd[k], a[k])
                - pin.rnea(arm.model, data, q[k] - dqk, qd[k], a[k])
            ) / (2 * h)
            np.testing.assert_allclose(tm.dq[k][:, i], fd, atol=1e-6)
