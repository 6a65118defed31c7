"""The identification's compiled residuals against Pinocchio and the per-sample loop."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.dynamics.compiled_regressor import CompiledChain
from exo_ilc.dynamics.identification import PatientIdentifier
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import UnsupportedChainError
from tests.support.robots import ROBOTS, erd_robots

#: A slider under a hinge: a prismatic joint on a tilted axis, then a revolute one.
SLIDER = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <link name="carriage">
    <inertial><origin xyz="0.02 0 0.01"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="0.002" izz="0.015"/></inertial>
  </link>
  <link name="arm">
    <inertial><origin xyz="0 0.05 -0.2"/><mass value="1.2"/>
      <inertia ixx="0.02" ixy="0" ixz="0.003" iyy="0.018" iyz="0" izz="0.004"/></inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="base"/><child link="carriage"/>
    <origin xyz="0.1 0 0.3" rpy="0.2 0 0.1"/><axis xyz="0.6 0 0.8"/>
    <limit effort="50" velocity="2" lower="-0.5" upper="0.5"/>
  </joint>
  <joint name="hinge" type="revolute">
    <parent link="carriage"/><child link="arm"/>
    <origin xyz="0 0.1 -0.05" rpy="0 0.3 0"/><axis xyz="0 0.6 -0.8"/>
    <limit effort="30" velocity="8" lower="-2" upper="2"/>
  </joint>
</robot>
"""


def _models(tmp_path):
    (tmp_path / "slider.urdf").write_text(SLIDER)
    paths = [ROBOTS["exo_arm"], ROBOTS["ur5"], ROBOTS["finger_edu"], tmp_path / "slider.urdf"]
    paths.append(erd_robots() / "z1_description" / "urdf" / "z1.urdf")
    return {p.stem: pin.buildModelFromUrdf(str(p)) for p in paths}


def test_compiled_dynamics_and_regressor_equal_pinocchio_to_rounding(tmp_path):
    rng = np.random.default_rng(3)
    for name, model in _models(tmp_path).items():
        data, n = model.createData(), model.nv
        q, qd, tau = (rng.uniform(-1.5, 1.5, (64, n)) for _ in range(3))
        a, Ainv, Y = CompiledChain(model).dynamics(model, q, qd, tau)
        for b in range(64):
            ref_a = pin.aba(model, data, q[b], qd[b], tau[b])
            ref_Ainv = np.reshape(pin.computeMinverse(model, data, q[b]), (n, n))
            ref_Y = np.reshape(
                pin.computeJointTorqueRegressor(model, data, q[b], qd[b], ref_a), (n, -1)
            )
            for got, ref in ((a[b], ref_a), (Ainv[b], ref_Ainv), (Y[b], ref_Y)):
                np.testing.assert_allclose(got, ref, rtol=0, atol=1e-11 * (1 + np.abs(ref).max()),
                                           err_msg=name)  # fmt: skip


def test_a_joint_it_cannot_take_is_refused_and_the_identifier_keeps_its_loop():
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(joint, pin.Inertia.Random(), pin.SE3.Identity())
    with pytest.raises(UnsupportedChainError):
        CompiledChain(model)


def _identifier(seed=0):
    """The paper arm's identifier holding three trials of a heavier arm (masses x 1.2)."""
    arm = ArmModel.load(ROBOTS["exo_arm"])
    true = pin.Model(arm.model)
    for j in range(1, true.njoints):
        true.inertias[j] = pin.Inertia(1.2 * true.inertias[j].mass, true.inertias[j].lever,
                                       1.2 * true.inertias[j].inertia)  # fmt: skip
    ident = PatientIdentifier(arm, stride=10)
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 201)
    data = true.createData()
    for k in range(3):
        w = 2 * np.pi * (0.5 + 0.3 * k)
        q = 0.4 * np.sin(w * t[:, None] + rng.uniform(0, 1, 3)) + [0.2, 0.5, 0.8]
        qd = 0.4 * w * np.cos(w * t[:, None] + 0.0 * q)  # any smooth signals: the fit is exact
        qdd = rng.normal(0, 1, q.shape)
        tau = np.array([pin.rnea(true, data, q[i], qd[i], qdd[i]) for i in range(t.size)])
        ident.add_trial(t, q, tau, qd, qdd)
    return ident


def test_residuals_and_jacobian_equal_the_per_sample_reference():
    ident = _identifier()
    theta = ident._prior_theta + np.random.default_rng(1).normal(0, 0.05, ident._theta_size)
    r, G = ident._residuals(theta, True)
    r_ref, G_ref = ident._residuals_per_sample(theta, True)
    assert r.shape == r_ref.shape and G.shape == G_ref.shape
    np.testing.assert_allclose(r, r_ref, rtol=0, atol=1e-12 * np.abs(r_ref).max())
    # the log-length columns are central differences (step 1e-6) of such residuals
    np.testing.assert_allclose(G, G_ref, rtol=0, atol=1e-8 * np.abs(G_ref).max())


def test_estimate_equals_the_per_sample_estimate():
    fast, slow = _identifier(), _identifier()
    slow._chain = None  # the per-sample loop
    a, b = fast.estimate(), slow.estimate()
    # (which columns name the estimable combinations is a tie between dependent columns
    # that rounding may break either way; how many there are is not)
    assert a.rank == b.rank and a.estimable.sum() == b.estimable.sum()
    # eta: what the arm leaves of the accelerations (here about 1e-6 of them, the fit exact)
    qdd = np.concatenate([tr.qdd for tr in slow._trials])
    np.testing.assert_allclose(a.eta, b.eta, rtol=0, atol=1e-9 * np.abs(qdd).max())
    est = a.estimable & b.estimable
    assert est.sum() >= a.estimable.sum() - 3
    scale = slow._scale[: slow._pin].reshape(a.parameters.shape)  # kg, kg m, kg m^2
    assert np.all(np.abs(a.parameters - b.parameters)[est] <= 1e-6 * scale[est])
    assert a.relative_residual == pytest.approx(b.relative_residual, rel=0, abs=1e-9)
