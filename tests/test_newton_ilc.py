"""The learned laws on the nonlinear arm: seeded runs of the robustness scenarios.

The runs are 1 s trials at 2 ms (the paper's quintic, five times faster: larger
accelerations, so the mismatch shows more, not less; 1 ms with measurement noise) for speed; the 5 s, 50-trial measurement is in
docs/learning-the-patient.md (benchmarks/learning_the_patient.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from exo_ilc.control.model_based import Gradient, InverseModel, NormOptimal
from exo_ilc.control.newton import NewtonILC
from exo_ilc.sim.patient_model import PatientModel, PatientModelOptions
from exo_ilc.studies.cases import run_case

SHORT = {"run": {"duration": 1.0, "dt": 0.002}}
#: With measurement noise the samples matter: the noisy case keeps the paper's 1 ms.
SHORT_NOISY = {"run": {"duration": 1.0, "dt": 0.001}}
TOL = 1e-3
#: What Newton's steps reach by trial 3 on a rigid arm without noise, with a margin: 0.8-1.0e-5
#: rad measured (mass, length, combined; 7.5e-6 with the adaptive computed torque). A final
#: step damped by 30 % passes TOL but not this.
RIGID = 5e-5


@pytest.mark.parametrize(
    "scenario, trial, bound",
    [
        ("mass_mismatch", 3, RIGID),
        ("length_mismatch", 3, RIGID),
        ("combined_mismatch", 3, RIGID),
        ("mismatch_noise", 5, TOL),  # 3.8e-4 measured: the noise sets the floor
    ],
)
@pytest.mark.slow
def test_newton_ilc_reaches_the_tolerance(scenario, trial, bound):
    """Every joint within 5e-5 rad by trial 3 (1e-3 by trial 5 with measurement noise), from
    trial-1 errors of 0.1-0.5 rad; norm-optimal ILC on the nominal model is far from it."""
    short = SHORT_NOISY if scenario == "mismatch_noise" else SHORT
    case = run_case("newton_ilc", scenario, trial, seed=0, override=short, models=True)
    err = case.run.records["max_abs_error"]
    assert case.run.stopped is None
    assert err[0].max() > 0.05  # the mismatch is real
    assert err[trial - 1].max() < bound, err
    # The identification saw the trials: after two, the masses are known.
    assert case.provider.history[-1].trials >= 2


def test_norm_optimal_on_the_nominal_model_is_far_from_it():
    case = run_case("norm_optimal", "mass_mismatch", 3, seed=0, override=SHORT, models=True)
    assert case.run.records["max_abs_error"][2].max() > 10 * TOL


def test_adaptive_computed_torque_hands_the_identified_arm_to_the_plant():
    case = run_case(
        "newton_ilc_adaptive_ct", "mass_mismatch", 3, seed=0, override=SHORT, models=True
    )
    err = case.run.records["max_abs_error"]
    assert err[2].max() < RIGID, err
    # The plant's controller model is now the identified arm (not the nominal one): its
    # inverse dynamics along the reference are the patient's (masses +20 %), not nominal's.
    import pinocchio as pin

    from exo_ilc.reference import Reference

    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], duration=1.0)
    ctrl = case.provider.controller.model
    patient, nominal = case.arms.patient.model, case.arms.nominal.model
    assert ctrl is not nominal
    worst, off = 0.0, 0.0
    for k in range(0, ref.t.size, 25):
        x = (ref.q[k], ref.qd[k], ref.qdd[k])
        tp = pin.rnea(patient, patient.createData(), *x)
        worst = max(worst, np.abs(pin.rnea(ctrl, ctrl.createData(), *x) - tp).max())
        off = max(off, np.abs(pin.rnea(nominal, nominal.createData(), *x) - tp).max())
    assert worst < 1e-3 * off


def test_model_based_laws_take_the_learned_model_through_one_interface(tmp_path):
    """NormOptimal, Gradient and InverseModel accept the provider; NormOptimal's step on
    it equals one Newton step (no inner iterations)."""
    from exo_ilc.config.robustness import case_scenario
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.sim.setup import build_arms, build_plant

    scenario = case_scenario(load_scenario(), "mass_mismatch")
    scenario.config["run"]["duration"] = 0.5
    ref, fb = scenario.reference(), scenario.feedback()
    arms = build_arms(scenario, tmp_path)
    plant = build_plant(scenario, "nonlinear", arms)
    data = plant.run_trial(np.zeros_like(ref.q), ref, fb).data
    step = {}
    raw = PatientModelOptions(position_smoothing=1)  # the laws' own error: trial.e

    def provider():
        return PatientModel(arms.nominal, ref, fb, raw)

    for label, law in (
        ("newton", NewtonILC(provider(), r=1e-8, inner_iterations=1)),
        ("norm", NormOptimal(provider().lifted_for, q=1.0, r=1e-8)),
        ("gradient", Gradient(provider().lifted_for)),
        ("inverse", InverseModel(provider().lifted_for, gamma=0.5)),
    ):
        step[label] = law.update(data).u_ff
        assert np.all(np.isfinite(step[label]))
    np.testing.assert_allclose(step["norm"], step["newton"], rtol=1e-9, atol=1e-12)
    # each moves the feedforward so as to reduce the error on the model
    model = provider()(data)
    before = float(np.sqrt(np.mean(model.error**2)))
    after = {}
    for label in ("newton", "gradient", "inverse"):
        assert np.abs(step[label] - data.u_ff).max() > 0
        after[label] = float(np.sqrt(np.mean(model.predict(step[label]).error ** 2)))
    assert all(v < before for v in after.values()), (before, after)
    assert after["newton"] < 2e-3 * before, (before, after)  # 3.7e-4 of it measured


def test_a_trial_without_torques_is_refused(tmp_path):
    from dataclasses import replace

    from exo_ilc.config.robustness import case_scenario
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.sim.setup import build_arms, build_plant

    scenario = case_scenario(load_scenario(), "mass_mismatch")
    scenario.config["run"]["duration"] = 0.2
    ref, fb = scenario.reference(), scenario.feedback()
    arms = build_arms(scenario, tmp_path)
    data = build_plant(scenario, "nonlinear", arms).run_trial(np.zeros_like(ref.q), ref, fb).data
    provider = PatientModel(arms.nominal, ref, fb)
    with pytest.raises(Exception, match="needs the joint torques"):
        provider(replace(data, tau=None))


def test_a_model_rollout_that_diverges_is_a_rejected_step_not_a_crash():
    """Inner iterations on the model: a candidate whose rollout leaves the state bound (the
    plant raises SimulationDiverged) is halved like a step that does not decrease the error;
    when every halving diverges it takes the plain one-step update and iterates no further. Seen on `recovering`, where the
    patient's own torque is not in the model."""
    from exo_ilc.control.base import TrialData
    from exo_ilc.control.lifted import lifted_closed_loop
    from exo_ilc.control.ltv import DecoupledLTI
    from exo_ilc.control.newton import LearnedModel
    from exo_ilc.errors import SimulationDiverged

    N, n, dt = 200, 3, 1e-2
    lifted = DecoupledLTI(lifted_closed_loop(dt, [10.0, 25.0, 2.0], [4.6, 15.0, 6.0], N))
    e = np.full((N, n), 0.5)  # far from the reference: the law iterates on the model
    calls = []

    class Diverging(LearnedModel):
        def __init__(self):
            self.lifted, self.error, self.controller, self.info = lifted, e, None, {}

        def predict(self, u_ff):
            calls.append(u_ff.copy())
            raise SimulationDiverged("model rollout left its bound", sample=10)

    t = np.arange(N) * dt
    z = np.zeros((N, n))
    trial = TrialData(t, z, z, z, z, z, e, z, z, tau=z)
    law = NewtonILC(lambda tr: Diverging(), inner_iterations=4, max_halvings=2)
    up = law.update(trial)
    assert len(calls) == 3  # the step, halved twice, all diverging: then it stops
    first = lifted.norm_optimal_step(e, law.q, law.r)
    np.testing.assert_allclose(up.u_ff, first, rtol=1e-12, atol=1e-15)


def test_the_large_first_correction_starts_from_the_models_inverse():
    """Masses -20 % (held out): the nominal computed torque over-compensates gravity and the
    soft elbow loop swings the elbow 3.2 rad off in trial 2. Newton steps linearized along
    that trajectory stall on the model (trial 3 at 1.8 rad with eight halved steps); started
    from the identified model's inverse along the reference, trial 3 is within 1e-3 rad.
    5 s trials (the slow excursion is what makes it hard) at 10 ms, for speed."""
    override = {"run": {"duration": 5.0, "dt": 0.01}, "nonlinear": {"patient_mass_factor": 0.8}}
    case = run_case("newton_ilc", "mass_mismatch", 3, seed=0, override=override, models=True)
    err = case.run.records["max_abs_error"].max(axis=1)
    assert case.run.stopped is None
    assert err[1] > 1.0  # the excursion is real
    assert err[2] < TOL, err


def _toy_model(lifted, e0, c, u0, u_inv):
    """A toy learned model: e(u) = d - c d^2, d = e0 - P (u - u0); its inverse u_inv."""
    from exo_ilc.control.newton import LearnedModel

    class Toy(LearnedModel):
        def __init__(self, u):
            d = e0 - lifted.P(u - u0)
            self.lifted, self.controller, self.info = lifted, None, {}
            self.error = d - c * d**2
            self.u = u

        def predict(self, u_ff):
            calls.append(u_ff.copy())
            return Toy(u_ff)

        def inverse(self):
            return None if u_inv is None else u_inv.copy()

    calls = []
    return Toy(u0.copy()), calls


def test_the_inverse_start_is_taken_only_when_the_model_predicts_a_smaller_error():
    """The inner solve compares the model's error at its inverse with the trial's own: the
    better one starts the Newton steps (checked on a toy model against the hand-made step)."""
    # (the toy's error at u0 is e0 - c e0^2: the trial's own error is that, not e0)
    from exo_ilc.control.base import TrialData
    from exo_ilc.control.lifted import lifted_closed_loop
    from exo_ilc.control.ltv import DecoupledLTI

    N, n, dt = 150, 3, 1e-2
    lifted = DecoupledLTI(lifted_closed_loop(dt, [10.0, 25.0, 2.0], [4.6, 15.0, 6.0], N))
    t = np.arange(N) * dt
    e0 = 0.5 * np.sin(np.pi * t / t[-1])[:, None] ** 2 * [1.0, -0.5, 0.8]  # far off
    u0 = np.zeros((N, n))
    z = np.zeros((N, n))
    trial = TrialData(t, z, z, z, z, u0, e0, z, z, tau=z)
    exact = lifted.solve_shifted(e0)  # the model's inverse (e0[0] = 0)

    # A good inverse: the solve starts there and one plain step follows (small error).
    model, calls = _toy_model(lifted, e0, 0.5, u0, exact)
    law = NewtonILC(lambda tr: model, inner_iterations=4, inner_threshold=1e-2)
    up = law.update(trial)
    assert len(calls) == 1 and np.array_equal(calls[0], exact)
    at_inverse = model.predict(exact)
    expected = exact + lifted.norm_optimal_step(at_inverse.error, law.q, law.r)
    np.testing.assert_allclose(up.u_ff, expected, rtol=1e-12, atol=1e-14)
    assert up.info["started_from_model_inverse"].all()

    # A bad inverse (its error larger than the trial's): ignored, the steps start at u0.
    bad = exact + 50.0
    model, calls = _toy_model(lifted, e0, 0.5, u0, bad)
    up_bad = law.update(trial)
    model_plain, _ = _toy_model(lifted, e0, 0.5, u0, None)
    up_plain = NewtonILC(lambda tr: model_plain, inner_iterations=4).update(trial)
    np.testing.assert_allclose(up_bad.u_ff, up_plain.u_ff, rtol=1e-12, atol=1e-14)
    assert not up_bad.info["started_from_model_inverse"].any()


def test_the_patient_models_inverse_is_its_inverse_dynamics_along_the_reference(tmp_path):
    """With the controller's model equal to the patient's, the inverse is qdd_d - eta
    exactly; with the nominal controller, the model's rollout at the inverse tracks the
    reference to the sampling error (far below the trial's own error)."""
    from exo_ilc.config.robustness import case_scenario
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.sim.setup import build_arms, build_plant

    scenario = case_scenario(load_scenario(), "mass_mismatch")
    scenario.config["run"]["duration"] = 0.5
    ref, fb = scenario.reference(), scenario.feedback()
    arms = build_arms(scenario, tmp_path)
    plant = build_plant(scenario, "nonlinear", arms)
    data = plant.run_trial(np.zeros_like(ref.q), ref, fb).data
    model = PatientModel(arms.nominal, ref, fb)(data)
    at = model.predict(model.inverse())
    assert np.abs(at.error).max() < 1e-2 * np.abs(data.e).max()
    adaptive = PatientModel(arms.nominal, ref, fb, PatientModelOptions(adaptive=True))(data)
    np.testing.assert_allclose(adaptive.inverse(), ref.qdd - adaptive._eta, atol=1e-9)


def test_a_voluntary_patient_torque_is_not_fitted_as_the_arm():
    """`recovering`: the patient's own torque (not measured, changing between trials) is
    outside the arm model. On 5 s trials what the nominal arm leaves unexplained in the
    differences between trials is ~60 times the differences of the motions (an arm
    mismatch gives ~1.4): no identification is used, the torque is part of the repeating
    disturbance and the run converges (with the fits used it left the state bound at
    trial 5). 10 ms samples, for speed."""
    override = {"run": {"duration": 5.0, "dt": 0.01}}
    case = run_case("newton_ilc", "recovering", 6, seed=0, override=override, models=True)
    err = case.run.records["max_abs_error"].max(axis=1)
    assert case.run.stopped is None, case.run.stopped
    assert case.provider.rejected == [2, 3, 4, 5, 6]
    assert all(h.prior_relative_residual > 10 for h in case.provider.history[1:])
    assert err[-1] < 0.1 * err[0], err


@pytest.mark.slow
def test_an_identified_arm_that_fails_to_predict_the_next_trial_loses_trust():
    """`recovering` on 1 s trials: the motions differ enough that the patient's changing
    torque fits as an arm (relative residuals below 1, below the prior's), and the error
    grows from trial 3 on. When it has grown by more than 2 and is above 1e-2 rad (trial
    5), the provider goes back to the prior arm and the run converges again."""
    case = run_case("newton_ilc", "recovering", 8, seed=0, override=SHORT, models=True)
    err = case.run.records["max_abs_error"].max(axis=1)
    assert case.run.stopped is None, case.run.stopped
    assert case.provider.distrusted_at == 5
    assert case.provider.accepted is None
    assert err[4] > 2 * err[3] > 0
    assert err[-1] < 2e-3 < err[4], err


def test_the_trust_test_on_identifications(tmp_path):
    """PatientModel.explains: an arm must explain how the trials differ (the measured
    values of docs/learning-the-patient.md: arm mismatches 1.2-4.6 and, up to masses x2,
    6.7-15 with fits of 1e-4-0.12; a voluntary torque 33-110 with fits of 0.56 and more)."""
    from dataclasses import replace

    from exo_ilc.config.robustness import case_scenario
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.sim.setup import build_arms, build_plant

    scenario = case_scenario(load_scenario(), "mass_mismatch")
    scenario.config["run"]["duration"] = 0.2
    ref, fb = scenario.reference(), scenario.feedback()
    arms = build_arms(scenario, tmp_path)
    data = build_plant(scenario, "nonlinear", arms).run_trial(np.zeros_like(ref.q), ref, fb).data
    provider = PatientModel(arms.nominal, ref, fb)
    provider(data)
    one = provider.history[0]
    assert one.trials == 1 and provider.explains(one)  # the prior, by construction
    cases = {
        (1e-8, 1.4): True,  # arm mismatch, no noise
        (0.84, 1.35): True,  # with measurement noise
        (0.12, 15.1): True,  # masses x2: large but explained
        (0.61, 69.3): False,  # voluntary torque: the fit leaves most of it
        (1.2, 2.0): False,  # worse than "the trials do not differ"
        (0.5, 0.4): False,  # worse than the prior
    }
    for (rel, prior), expected in cases.items():
        ident = replace(one, trials=2, relative_residual=rel, prior_relative_residual=prior)
        assert provider.explains(ident) is expected, (rel, prior)


# --- the limit-aware Newton step (NewtonILC with a torque map; LiftedQP coupled=True) ---


def _random_ltv(seed, N=20, n=3, dt=0.01):
    """A coupled closed loop like the patient model's: state (dq, dv), PD, Â_k-mixed input."""
    from exo_ilc.control.base import PDFeedback
    from exo_ilc.control.ltv import LTVLifted

    rng = np.random.default_rng(seed)
    kp, kv = np.array([100.0, 80.0, 60.0]), np.array([20.0, 18.0, 15.0])
    A = np.empty((N, 2 * n, 2 * n))
    B = np.empty((N, 2 * n, n))
    for k in range(N):
        M = np.eye(n) + 0.2 * rng.normal(size=(n, n))
        Acl = np.block([[np.zeros((n, n)), np.eye(n)], [-M @ np.diag(kp), -M @ np.diag(kv)]])
        A[k] = np.eye(2 * n) + dt * Acl + 0.5 * dt * dt * Acl @ Acl
        B[k] = np.vstack([0.5 * dt * dt * M, dt * M])
    lifted = LTVLifted(A, B, np.hstack([np.eye(n), np.zeros((n, n))]))
    e = np.cumsum(rng.normal(size=(N, n)), axis=0) * 1e-2
    return lifted, e, PDFeedback(kp, kv), rng


def test_the_unconstrained_qp_step_is_the_riccati_step():
    """Without limits the QP on the coupled LTV rows is the Riccati norm-optimal step."""
    lifted, e, fb, _ = _random_ltv(1)
    law = NewtonILC(lambda trial: None, r=1e-6, torque_map=lambda t: None, feedback=fb)
    law._qp = None
    from exo_ilc.control.qp import LiftedQP

    law._qp = LiftedQP(
        fb, 0.01, lifted.N, q=1.0, r=1e-6, coupled=True, eps_abs=1e-10, eps_rel=1e-10
    )
    du = law.constrained_step(lifted, e, np.zeros_like(e), None)
    ref = lifted.norm_optimal_step(e, 1.0, 1e-6)
    assert law.last_info["solved"]
    assert np.abs(du - ref).max() <= 1e-8 * np.abs(ref).max()


def test_the_constrained_step_keeps_the_torques_and_is_the_dense_qps_optimum():
    """With active limits: the predicted torques within margin x limit, and the step is
    the optimum of the same QP in du alone, built densely (P, torque rows) and solved by
    scipy (SLSQP), to the solvers' accuracy."""
    from exo_ilc.control.qp import LiftedQP
    from exo_ilc.control.torque_limits import TorqueMap

    lifted, e, fb, rng = _random_ltv(2)
    N, n = lifted.N, lifted.n
    Ak = np.array(
        [np.eye(n) * 2 + 0.3 * (lambda X: X + X.T)(rng.normal(size=(n, n))) for _ in range(N)]
    )
    c = rng.normal(size=(N, n))
    a = rng.normal(size=(N, n))
    dq, dv = 0.5 * rng.normal(size=(2, N, n, n))
    tau0 = np.einsum("kij,kj->ki", Ak, a) + c
    limit = np.abs(tau0).max(axis=0) * 1.02  # little room: the unconstrained step violates it
    tmap = TorqueMap(Ak, c, limit, dq, dv)
    q, r, margin = 1.0, 1e-6, 0.995
    law = NewtonILC(
        lambda trial: None, q=q, r=r, torque_map=lambda t: tmap, feedback=fb, margin=margin
    )
    law._qp = LiftedQP(fb, 0.01, N, q=q, r=r, coupled=True, eps_abs=1e-9, eps_rel=1e-9)
    du = law.constrained_step(lifted, e, a, tmap)
    assert law.last_info["solved"]
    # Dense, independent: states X = Sx du (positions, velocities), torque rows T du.
    Sx = np.zeros((N * 2 * n, N * n))
    for j in range(N * n):
        unit = np.zeros(N * n)
        unit[j] = 1.0
        Sx[:, j] = lifted.states(unit.reshape(N, n)).ravel()
    Sq = Sx.reshape(N, 2 * n, N * n)[:, :n]
    Sv = Sx.reshape(N, 2 * n, N * n)[:, n:]
    T = np.zeros((N, n, N * n))
    for k in range(N):
        Jq = -Ak[k] @ np.diag(fb.kp) + dq[k]
        Jv = -Ak[k] @ np.diag(fb.kv) + dv[k]
        T[k] = Jq @ Sq[k] + Jv @ Sv[k]
        T[k][:, k * n : (k + 1) * n] += Ak[k]
    T = T.reshape(N * n, N * n)
    P = Sq.reshape(N * n, N * n)
    ev, t0, lim = e.ravel(), tau0.ravel(), margin * np.broadcast_to(limit, (N, n)).ravel()

    def cost(x):
        return q * np.sum((ev - P @ x) ** 2) + r * np.sum(x**2)

    # the unconstrained step breaks the limits (the constraints are active)
    free = lifted.norm_optimal_step(e, q, r).ravel()
    assert np.abs(t0 + T @ free).max() > lim.max()
    tau_new = t0 + T @ du.ravel()
    assert np.all(np.abs(tau_new) <= lim + 1e-6)
    # KKT of the dense QP on the active set read off the solution: stationarity solved
    # densely, the step must be its solution and every multiplier non-negative.
    active = np.abs(tau_new) >= lim - 1e-7
    assert 0 < active.sum() < active.size
    sign = np.sign(tau_new[active])
    Ta = sign[:, None] * T[active]
    H = 2 * (q * P.T @ P + r * np.eye(N * n))
    g = -2 * q * P.T @ ev
    K = np.block([[H, Ta.T], [Ta, np.zeros((Ta.shape[0], Ta.shape[0]))]])
    rhs = np.concatenate([-g, lim[active] - sign * t0[active]])
    sol = np.linalg.solve(K, rhs)
    x, mu = sol[: N * n], sol[N * n :]
    assert np.abs(du.ravel() - x).max() <= 1e-6 * np.abs(x).max()
    assert mu.min() >= -1e-8 * np.abs(mu).max()


@pytest.mark.slow
def test_limit_aware_newton_ilc_stays_within_the_limits_on_the_real_arm():
    """1 s at 4 ms on the real arm, limits at 80 % of what the motion needs (margin 0.98):
    the limit-aware law clips only in trial 1 (no feedforward yet) and settles in one
    update (measured: 331, 0, 0, 0 clipped samples; RMS 0.1995, 0.0756, 0.0756, 0.0757 rad;
    a single QP step per trial, without the sequential QP on the model, still clipped 155
    samples in trial 2), while the unconstrained Newton step keeps asking for torque the
    actuators do not have."""
    from exo_ilc.control.base import PDFeedback
    from exo_ilc.dynamics.rigid_body import ArmModel
    from exo_ilc.reference import Reference
    from exo_ilc.sim.learning import run_learning
    from exo_ilc.sim.nonlinear import NonlinearPlant
    from exo_ilc.sim.torque_map import ComputedTorqueMap
    from exo_ilc.urdf import default_urdf

    fb = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])
    arm = ArmModel.load(default_urdf())
    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], 1.0, 4e-3)
    free = NonlinearPlant(arm, arm).run_trial(np.zeros_like(ref.q), ref, fb)
    lim = 0.8 * np.abs(free.torque).max(axis=0)
    runs = {}
    for constrained in (True, False):
        plant = NonlinearPlant(arm, arm, saturate=True, effort_limit=lim)
        law = NewtonILC(
            PatientModel(arm, ref, fb),
            torque_map=ComputedTorqueMap(arm, lim) if constrained else None,
            feedback=fb,
            margin=0.98,
        )
        runs[constrained] = run_learning(plant, law, fb, ref, 4).records
    sat = runs[True]["saturated_samples"]
    rms = np.sqrt((runs[True]["rms_error"] ** 2).mean(axis=1))
    assert sat[0].sum() > 0 and sat[1:].sum() == 0, sat
    assert rms[1] < 0.4 * rms[0] and np.all(np.diff(rms[1:]) <= 0.01 * rms[1:-1]), rms
    assert runs[False]["saturated_samples"][2:].sum() > 0


def test_the_registry_builds_the_limit_aware_law_only_with_a_torque_map():
    """constrained_newton_ilc: the QP step with the scenario's torque map, newton_ilc's step
    without one; the sim layer does not wrap it in anti-windup (it plans within the limits)."""
    from exo_ilc.control.base import PDFeedback
    from exo_ilc.control.registry import SELF_LIMITING_LAWS, LawContext, make_law

    fb = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])
    providers = {"patient_model": lambda feedback, adaptive=False: lambda trial: None}
    free, _ = make_law("constrained_newton_ilc", LawContext(fb, 1e-3, 11, providers=providers))
    tmap = {"trial_torque_map": lambda trial: None}
    limited, _ = make_law(
        "constrained_newton_ilc", LawContext(fb, 1e-3, 11, providers={**providers, **tmap})
    )
    assert not free.constrained and limited.constrained
    assert limited.describe()["margin"] == 0.995 and limited.qp_r == 1e-5
    assert "constrained_newton_ilc" in SELF_LIMITING_LAWS
