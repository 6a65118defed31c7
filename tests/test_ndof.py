"""Arms of more than three joints end to end: engines, learning laws and the Rodrigues model.

Robots nobody tuned these laws for (example-robot-data's UR5, Panda to its hand, z1) loaded
from their own URDF as the exoskeleton's chain, and the shipped 7-joint arm.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.arm import arm_from_anthropometry
from exo_ilc.control.base import PDFeedback
from exo_ilc.control.registry import LawContext, make_law
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.dynamics.rodrigues import RodriguesModel
from exo_ilc.reference import Reference
from exo_ilc.sim.engines.reference import reference_trial
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.nonlinear import NonlinearPlant, pd_reference
from exo_ilc.sim.providers import law_providers
from exo_ilc.urdf import build_models, default_urdf
from tests.support.robots import erd_robots

#: example-robot-data robots as the exoskeleton's chain: URDF below robots/, tip link.
ROBOTS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", None),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand"),
    "z1": ("z1_description/urdf/z1.urdf", None),
}


def robot(name: str) -> ArmModel:
    rel, tip = ROBOTS[name]
    path = erd_robots() / rel
    built = build_models(path, tip=tip)
    return ArmModel(built.model, built.collision_model, built.visual_model, path)


def gains(n: int, wn: float = 20.0) -> PDFeedback:
    """Critically damped computed-torque PD: Kp = wn^2, Kv = 2 wn (rad/s^2 per rad)."""
    return PDFeedback(np.full(n, wn * wn), np.full(n, 2.0 * wn))


def motion(arm: ArmModel, duration: float, dt: float) -> Reference:
    """0.4 rad (or a third of the range) of every joint towards the middle of its range."""
    lo = np.maximum(arm.model.lowerPositionLimit, -np.pi)
    hi = np.minimum(arm.model.upperPositionLimit, np.pi)
    q0 = np.clip(lo + 0.3 * (hi - lo), -0.3, 0.3)
    q1 = q0 + np.sign(0.5 * (lo + hi) - q0 + 1e-12) * np.minimum(0.4, (hi - lo) / 3)
    return Reference.quintic(q1, duration, dt, q0)


@pytest.fixture(scope="module", params=list(ROBOTS))
def untuned(request):
    """(name, nominal, patient with masses x 1.2, reference, feedback)."""
    nominal = robot(request.param)
    ref = motion(nominal, 0.4, 0.002)
    return request.param, nominal, nominal.with_scaled_masses(1.2), ref, gains(nominal.nq)


@pytest.mark.slow
def test_untuned_robot_engines_agree_with_each_other_and_the_reference(untuned):
    name, nominal, patient, ref, fb = untuned
    u_ff = 0.5 * np.sin(2 * np.pi * ref.t)[:, None] * np.ones(nominal.nq)
    q = {
        e: NonlinearPlant(patient, nominal, engine=e).run_trial(u_ff, ref, fb).data.q
        for e in ("compiled", "pinocchio")
    }
    q["reference"] = reference_trial(
        nominal.model, patient.model, u_ff + pd_reference(ref, fb), fb.kp, fb.kv,
        np.zeros_like(ref.q), None, None, ref.q[0], ref.qd[0], ref.dt, 20.0, 200.0,
    )[0]  # fmt: skip
    assert np.abs(q["compiled"] - ref.q).max() > 1e-4  # the trial moves off the reference
    for a, b in (("compiled", "pinocchio"), ("compiled", "reference"), ("pinocchio", "reference")):
        assert np.abs(q[a] - q[b]).max() <= 1e-9, (name, a, b)


def _learn(plant, law, params, ref, fb, trials):
    ctx = LawContext(fb, ref.dt, len(ref.t), providers=law_providers(plant, ref))
    built, feedback = make_law(law, ctx, params)
    return run_learning(plant, built, feedback, ref, trials)


def test_untuned_robot_learns_with_pd_type_for_five_trials(untuned):
    name, nominal, patient, ref, fb = untuned
    run = _learn(NonlinearPlant(patient, nominal), "pd_type", {}, ref, fb, 5)
    assert run.iterations == 5 and run.stopped is None, (name, run.stopped)
    err = run.records["max_abs_error"].max(axis=1)
    assert np.all(np.isfinite(err)) and err[-1] < 0.5 * err[0], (name, err)


def test_rodrigues_model_agrees_with_pinocchio_on_the_seven_joint_arm():
    path = default_urdf(joints=7)
    rod = RodriguesModel.from_urdf(path)
    arm = ArmModel.load(path)
    model, data = arm.model, arm.workspace()
    assert rod.joint_names == arm.joint_names
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        qd = rng.uniform(-2.0, 2.0, 7)
        A, c, g = rod.terms(q, qd)
        g_pin = pin.computeGeneralizedGravity(model, data, q)
        A_pin = pin.crba(model, data, q)
        A_pin = np.triu(A_pin) + np.triu(A_pin, 1).T
        np.testing.assert_allclose(A, A_pin, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g, g_pin, rtol=0, atol=1e-12)
        c_pin = pin.rnea(model, data, q, qd, np.zeros(7)) - g_pin
        np.testing.assert_allclose(c, c_pin, rtol=0, atol=1e-12)


def test_newton_ilc_reaches_a_milliradian_on_every_joint_of_the_heavier_seven_joint_arm():
    params = arm_from_anthropometry(joints=7)
    nominal = ArmModel.from_parameters(params)
    patient = ArmModel.from_parameters(params.scaled(mass_factor=1.2))
    # shoulder flexion stays far below 90 deg (where the three-axis shoulder is singular)
    q0 = np.radians([10.0, 5.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    q1 = np.radians([40.0, 45.0, 30.0, 80.0, 40.0, 30.0, -15.0])
    ref = Reference.quintic(q1, 1.0, 0.004, q0)
    run = _learn(NonlinearPlant(patient, nominal), "newton_ilc", {}, ref, gains(7, 15.0), 3)
    err = run.records["max_abs_error"]
    assert err[0].min() > 1e-2  # the first (PD-only) trial is far off on every joint
    assert np.all(err[2] <= 1e-3), err[2]


def test_batched_trials_of_seven_joint_patients_equal_the_single_trials():
    params = arm_from_anthropometry(joints=7)
    nominal = ArmModel.from_parameters(params)
    patients = [ArmModel.from_parameters(params.scaled(mass_factor=f)) for f in (0.9, 1.2)]
    ref = motion(nominal, 0.3, 0.002)
    fb = gains(7)
    u_ff = np.stack([0.3 * np.cos(3 * ref.t)[:, None] * np.ones(7)] * 2)
    plant = NonlinearPlant(nominal, nominal)
    batch = plant.run_batch(u_ff, ref, fb, patients=patients, parallel=False)
    for b, patient in enumerate(patients):
        one = NonlinearPlant(patient, nominal).run_trial(u_ff[b], ref, fb)
        np.testing.assert_array_equal(batch.trial(b).data.q, one.data.q)
