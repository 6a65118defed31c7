"""Inverse and forward dynamics along a trajectory against per-sample Pinocchio calls."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.dynamics.rigid_body import (
    ArmModel,
    forward_dynamics_along,
    inverse_dynamics_along,
)
from exo_ilc.errors import ExoIlcInputError
from tests.support.robots import ARM_URDF, ROBOTS


@pytest.mark.parametrize("name", ["exo_arm", "ur5"])
@pytest.mark.slow
def test_dynamics_along_a_trajectory_equal_per_sample_calls(name):
    model = pin.buildModelFromUrdf(str(ROBOTS[name]))
    data = model.createData()
    rng = np.random.default_rng(3)
    N = 300  # above the compiled kernel's parallel threshold
    q, qd, qdd = (rng.normal(size=(N, model.nq)) for _ in range(3))
    tau = inverse_dynamics_along(model, q, qd, qdd)
    for k in range(N):
        np.testing.assert_array_equal(tau[k], pin.rnea(model, data, q[k], qd[k], qdd[k]))
    back = forward_dynamics_along(model, q, qd, tau)
    for k in range(N):
        np.testing.assert_array_equal(back[k], pin.aba(model, data, q[k], qd[k], tau[k]))
    np.testing.assert_allclose(back, qdd, atol=1e-8)
    fast = inverse_dynamics_along(model, q, qd, qdd, compiled=True)
    np.testing.assert_allclose(fast, tau, rtol=0, atol=1e-10 * np.abs(tau).max())


def test_dynamics_along_refuse_mismatched_samples_in_one_line():
    arm = ArmModel.load(ARM_URDF)
    z = np.zeros((10, 3))
    with pytest.raises(ExoIlcInputError, match=r"^inverse_dynamics_along: qdd must have shape"):
        inverse_dynamics_along(arm, z, z, np.zeros((10, 2)))
    with pytest.raises(ExoIlcInputError, match=r"q, qd, tau must have one shape"):
        forward_dynamics_along(arm, z, z, np.zeros((9, 3)))
    with pytest.raises(ExoIlcInputError, match="numeric"):
        inverse_dynamics_along(arm, z, z, [["a"] * 3] * 10)


@pytest.mark.parametrize("func", ["inverse_dynamics", "forward_dynamics", "computed_torque"])
def test_an_overflowing_input_is_one_line_not_nan(func):
    import exo_ilc
    from exo_ilc.errors import ExoIlcInputError

    arm = exo_ilc.ArmModel.from_parameters(exo_ilc.paper_arm())
    f = getattr(exo_ilc, func)
    with pytest.raises(ExoIlcInputError, match=f"^{func}: the result is not finite"):
        f(arm, arm.workspace(), np.zeros(3), np.zeros(3), np.full(3, 1e308))
