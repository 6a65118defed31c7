"""Plants: the exact linearized loop against a slow per-sample reference, and the nonlinear
Pinocchio arm against the linearized loop."""

import numpy as np
import pytest

from exo_ilc.config.scenario import load_scenario
from exo_ilc.control.base import LearningLaw, LearningUpdate, PDFeedback
from exo_ilc.disturbance import PAPER_DISTURBANCE
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.linearized import LinearizedPlant
from exo_ilc.sim.nonlinear import NonlinearPlant
from exo_ilc.sim.plant import StateBound
from tests.support.robots import ARM_URDF

FB = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])


def slow_linearized_trial(u_ff, ref, fb, eta, x0):
    """Readable reference: the sampled-data loop of eq. (18), one sample at a time."""
    dt = ref.dt
    q, qd = x0[0].copy(), x0[1].copy()
    Q, QD = np.empty_like(u_ff), np.empty_like(u_ff)
    for k in range(len(ref.t)):
        Q[k], QD[k] = q, qd
        u = u_ff[k] + fb.kp * (ref.q[k] - q) + fb.kv * (ref.qd[k] - qd)
        a = u + eta[k]  # qdd = u + eta, held over the step
        q = q + dt * qd + 0.5 * dt * dt * a
        qd = qd + dt * a
    return Q, QD


def test_linearized_plant_matches_per_sample_loop():
    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], 2.0, 2e-3)
    rng = np.random.default_rng(0)
    u_ff = rng.normal(size=ref.q.shape)
    eta = PAPER_DISTURBANCE(ref.t)
    x0 = (np.array([0.01, -0.02, 0.03]), np.array([0.1, 0.0, -0.2]))
    res = LinearizedPlant(3, PAPER_DISTURBANCE).run_trial(u_ff, ref, FB, x0=x0)
    Q, QD = slow_linearized_trial(u_ff, ref, FB, eta, x0)
    np.testing.assert_allclose(res.data.q, Q, atol=1e-11)
    np.testing.assert_allclose(res.data.qd, QD, atol=1e-10)
    np.testing.assert_allclose(res.data.qdd, res.data.u + eta, atol=1e-12)


def test_nonlinear_equals_linearized_over_100_iterations():
    """Nominal model = plant: computed torque makes qdd = u + eta exactly (eq. 10, 11)."""
    scenario = load_scenario()
    ref, law = scenario.reference(), scenario.paper_law
    arm = ArmModel.load(ARM_URDF)
    keep = range(1, 101)
    lin = run_learning(LinearizedPlant(3, PAPER_DISTURBANCE), law(), FB, ref, 100, keep=keep)
    nl = run_learning(NonlinearPlant(arm, arm, PAPER_DISTURBANCE), law(), FB, ref, 100, keep=keep)
    assert lin.iterations == nl.iterations == 100
    worst = max(np.abs(lin.trials[k].q - nl.trials[k].q).max() for k in keep)
    assert worst < 1e-6
    # and the learning did something: the error fell by more than an order of magnitude
    err = nl.records["max_abs_error"]
    assert np.all(err[-1] < err[0] / 10)


def test_mass_mismatch_is_felt_by_the_nonlinear_plant():
    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], 1.0, 1e-3)
    arm = ArmModel.load(ARM_URDF)
    heavy = arm.with_scaled_masses(1.2)
    zero = np.zeros_like(ref.q)
    exact = NonlinearPlant(arm, arm).run_trial(zero, ref, FB).data
    off = NonlinearPlant(heavy, arm).run_trial(zero, ref, FB).data
    lin = LinearizedPlant(3).run_trial(zero, ref, FB).data
    np.testing.assert_allclose(exact.q, lin.q, atol=1e-9)
    # Gravity is under-compensated by 20 %: the arm sags (q1, q2 fall behind).
    assert np.abs(off.q - lin.q).max() > 1e-2


class Exploding(LearningLaw):
    """A law that demands 200 rad/s^2 on every sample after trial 1."""

    name = "exploding"

    def update(self, trial):
        return LearningUpdate(np.full_like(trial.u, 200.0))


def test_divergence_stops_and_keeps_records():
    ref = Reference.quintic([0.1, 0.1, 0.1], 1.0, 1e-3)
    plant = LinearizedPlant(3, bound=StateBound(max_abs_q=0.5))
    run = run_learning(plant, Exploding(), FB, ref, 5)
    assert run.iterations == 1  # trial 2 leaves |q| <= 0.5 rad
    assert run.stopped and "iteration 2" in run.stopped and "left its bound" in run.stopped
    assert run.records["max_abs_error"].shape == (1, 3)


def test_saturation_clips_and_is_reported():
    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], 0.5, 1e-3)  # a fast motion
    arm = ArmModel.load(ARM_URDF)
    free = NonlinearPlant(arm, arm, saturate=False).run_trial(np.zeros_like(ref.q), ref, FB)
    need = np.abs(free.torque).max(axis=0)
    limit = 0.8 * need  # limits the motion really reaches (the URDF's are far above)
    res = NonlinearPlant(arm, arm, saturate=True, effort_limit=limit).run_trial(
        np.zeros_like(ref.q), ref, FB
    )
    tau, mask = res.torque, res.data.saturated
    assert np.all(np.abs(tau) <= limit + 1e-12)
    assert mask.shape == ref.q.shape and mask.any(axis=0).all()  # every joint clips
    # clipped samples sit exactly on the limit, the others strictly inside it
    np.testing.assert_array_equal(np.abs(tau[mask]), np.broadcast_to(limit, tau.shape)[mask])
    assert np.all(np.abs(tau[~mask]) < np.broadcast_to(limit, tau.shape)[~mask])
    assert res.saturated_samples == int(mask.any(axis=1).sum())
    np.testing.assert_array_equal(res.data.tau, tau)
    # until the first clip the motion is the free one; afterwards it departs from it
    k0 = int(np.flatnonzero(mask.any(axis=1))[0])
    np.testing.assert_allclose(res.data.q[: k0 + 1], free.data.q[: k0 + 1], atol=1e-12)
    assert np.abs(res.data.q - free.data.q).max() > 0.05
    # without saturation nothing is clipped, whatever the limits
    assert not free.data.saturated.any() and free.saturated_samples == 0


def test_bad_trial_inputs():
    ref = Reference.quintic([0.1, 0.1, 0.1], 1.0, 1e-3)
    plant = LinearizedPlant(3)
    with pytest.raises(ExoIlcInputError, match="feedforward must have shape"):
        plant.run_trial(np.zeros((10, 3)), ref, FB)
    bad = np.zeros_like(ref.q)
    bad[3, 1] = np.nan
    with pytest.raises(ExoIlcInputError, match="NaN or Inf"):
        plant.run_trial(bad, ref, FB)
    with pytest.raises(ExoIlcInputError, match="gains are for 2 joints"):
        plant.run_trial(np.zeros_like(ref.q), ref, PDFeedback([1.0, 1.0], [1.0, 1.0]))
