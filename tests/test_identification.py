"""Identification of the patient's arm from trial data, checked against the patient it came
from (Pinocchio's RNEA, CRBA and nonlinear effects of the true arm as the reference).

Trials are 1 s long (the paper's quintic, faster) to keep the file quick: the identification
does not depend on the duration beyond the number of samples it sees.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.arm import paper_arm
from exo_ilc.control.base import PDFeedback
from exo_ilc.disturbance import PAPER_DISTURBANCE
from exo_ilc.dynamics.identification import (
    PARAMETER_NAMES,
    PatientIdentifier,
    inertia_from_log_cholesky,
    log_cholesky_from_inertia,
    zero_phase_derivatives,
)
from exo_ilc.dynamics.rigid_body import ArmModel, inverse_dynamics_along
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.reference import Reference
from exo_ilc.sim.nonlinear import NonlinearPlant

FB = PDFeedback([10.0, 25.0, 2.0], [4.6, 15.0, 6.0])
REF = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], duration=1.0)
SIGMA = 1e-4


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ident_arms")
    params = paper_arm()
    nominal = ArmModel.from_parameters(params, folder / "nominal")
    patients = {
        "mass": ArmModel.from_parameters(params.scaled(mass_factor=1.2), folder / "mass"),
        "combined": ArmModel.from_parameters(
            params.scaled(mass_factor=1.2, length_factor=0.9, com_shift=0.1), folder / "comb"
        ),
    }
    return nominal, patients


def _trials(nominal, patient, eta=True):
    """Two trials that move differently (zero feedforward, then a partial one)."""
    plant = NonlinearPlant(patient, nominal, PAPER_DISTURBANCE if eta else None)
    out = []
    wave = np.sin(2 * np.pi * REF.t)[:, None] * np.array([20.0, 60.0, 20.0])
    for u_ff in (np.zeros_like(REF.q), wave):
        out.append(plant.run_trial(u_ff, REF, FB).data)
    return out


def _compare(ident_model, patient, data):
    """Max differences of tau, A(q), n(q, qd) along the trials' samples, each relative to
    the largest |value| of the patient's along the trials."""
    q, qd, qdd = (np.vstack([getattr(d, x)[::7] for d in data]) for x in ("q", "qd", "qdd"))
    models = (ident_model, patient.model)
    tau = [inverse_dynamics_along(m, q, qd, qdd) for m in models]
    n = [inverse_dynamics_along(m, q, qd, np.zeros_like(qdd)) for m in models]
    work = [m.createData() for m in models]
    A = [
        np.array([np.triu(pin.crba(m, w, x)) for x in q]) for m, w in zip(models, work, strict=True)
    ]
    pairs = {"tau": tau, "A": A, "n": n}
    return {key: np.abs(x - y).max() / np.abs(y).max() for key, (x, y) in pairs.items()}


def test_log_cholesky_round_trip():
    inertia = pin.Inertia(1.3, np.array([0.01, -0.02, -0.13]), np.diag([0.02, 0.021, 0.003]))
    theta = log_cholesky_from_inertia(inertia)
    back = inertia_from_log_cholesky(theta)
    np.testing.assert_allclose(back.toDynamicParameters(), inertia.toDynamicParameters(), 1e-12)
    with pytest.raises(ExoIlcInputError, match="not physical"):
        log_cholesky_from_inertia(pin.Inertia.Zero())


@pytest.mark.parametrize("which", ["mass", "combined"])
def test_noise_free_trials_identify_the_patient_despite_eta(arms, which):
    """Masses +20 % (and lengths -10 %, mass centres +10 % distal): two trials with the
    paper's repeating eta give the patient's torques, A(q) and n(q, qd) to 1e-6."""
    nominal, patients = arms
    patient = patients[which]
    ident = PatientIdentifier(nominal, stride=10)
    data = _trials(nominal, patient)
    for d in data:
        ident.add_trial(d.t, d.q, d.tau, d.qd, d.qdd)
    est = ident.estimate()
    worst = _compare(est.model, patient, data)
    assert worst["tau"] < 1e-6 and worst["A"] < 1e-6 and worst["n"] < 1e-6, worst
    # eta is what the model leaves unexplained
    np.testing.assert_allclose(est.eta, PAPER_DISTURBANCE(REF.t), atol=1e-5)
    # the nominal model is 20 % off: the check above is not trivially met
    assert _compare(nominal.model, patient, data)["tau"] > 0.05
    if which == "combined":
        np.testing.assert_allclose(est.length_factors, [0.9], rtol=1e-6)
    # the upper arm turns about a fixed point: its mass alone has no effect on the dynamics
    assert "shoulder_flexion.m" in est.not_estimable
    assert est.relative_residual < 1e-5


def _named_in(messages, phrase: str) -> list[str]:
    """The parameters listed by the message containing ``phrase`` (none: [])."""
    found = [m for m in messages if phrase in m]
    assert len(found) <= 1, found
    return found[0].rsplit(": ", 1)[1].split(", ") if found else []


def test_messages_tell_parameters_without_effect_from_dependent_ones(arms):
    """'No effect' names only parameters whose column of Pinocchio's joint-torque regressor
    is zero along the trials; the other parameters beyond the identifiable basis are named
    not separately identifiable (their columns are not zero)."""
    nominal, patients = arms
    ident = PatientIdentifier(nominal, stride=10)
    data = _trials(nominal, patients["mass"])
    for d in data:
        ident.add_trial(d.t, d.q, d.tau, d.qd, d.qdd)
    est = ident.estimate()
    no_effect = _named_in(est.messages, "have no effect")
    dependent = _named_in(est.messages, "not separately identifiable")
    assert no_effect == ["shoulder_flexion.m"]
    assert dependent and not set(dependent) & set(no_effect)
    assert set(no_effect + dependent) <= set(est.not_estimable)
    model = nominal.model
    work = model.createData()
    Y = np.vstack(
        [
            pin.computeJointTorqueRegressor(model, work, d.q[k], d.qd[k], d.qdd[k])
            for d in data
            for k in range(0, d.t.size, 10)
        ]
    )
    column = {
        f"{model.names[j]}.{p}": float(np.linalg.norm(Y[:, 10 * (j - 1) + i]))
        for j in range(1, model.njoints)
        for i, p in enumerate(PARAMETER_NAMES)
    }
    largest = max(column.values())
    assert all(column[name] <= 1e-12 * largest for name in no_effect)
    assert all(column[name] > 1e-3 * largest for name in dependent), dependent


def test_noisy_positions_identify_the_patient_within_two_percent(arms):
    """sigma = 1e-4 rad on q, qd and qdd from the zero-phase filter: within 2 %."""
    nominal, patients = arms
    patient = patients["mass"]
    ident = PatientIdentifier(nominal, stride=10)
    data = _trials(nominal, patient)
    rng = np.random.default_rng(7)
    for d in data:
        q = d.q + rng.normal(0.0, SIGMA, d.q.shape)
        ident.add_trial(d.t, q, d.tau)  # qd, qdd from the Savitzky-Golay filter
    est = ident.estimate()
    worst = _compare(est.model, patient, data)
    assert max(worst.values()) < 0.02, worst
    # what the noise hides is named and held at the prior
    assert any("too weakly for the noise" in m for m in est.messages), est.messages


def test_one_trial_cannot_separate_a_repeating_disturbance(arms):
    nominal, patients = arms
    ident = PatientIdentifier(nominal, stride=10)
    d = _trials(nominal, patients["mass"])[0]
    ident.add_trial(d.t, d.q, d.tau, d.qd, d.qdd)
    est = ident.estimate()
    np.testing.assert_allclose(est.parameters, est.prior, atol=1e-12)
    assert "one trial cannot separate" in est.messages[0]
    assert not est.estimable.any()


def test_without_disturbance_one_trial_suffices(arms):
    nominal, patients = arms
    patient = patients["mass"]
    ident = PatientIdentifier(nominal, disturbance="none", stride=10)
    data = _trials(nominal, patient, eta=False)[:1]
    ident.add_trial(data[0].t, data[0].q, data[0].tau, data[0].qd, data[0].qdd)
    worst = _compare(ident.estimate().model, patient, data)
    assert max(worst.values()) < 1e-6, worst


def test_a_still_trial_names_what_it_cannot_estimate_and_keeps_the_prior(arms):
    """Holding still at one pose only shows gravity there: inertias are not estimable."""
    nominal, patients = arms
    ident = PatientIdentifier(nominal, disturbance="none", stride=10)
    N = REF.t.size
    q = np.tile([0.3, 0.5, 0.4], (N, 1))
    dm = patients["mass"].model.createData()
    tau = np.tile(pin.computeGeneralizedGravity(patients["mass"].model, dm, q[0]), (N, 1))
    ident.add_trial(REF.t, q, tau, np.zeros((N, 3)), np.zeros((N, 3)))
    est = ident.estimate()
    text = " ".join(est.messages)
    assert "elbow_flexion.I_xx" in text or "elbow_flexion.I_yy" in text
    # What it can see (gravity at that pose) is matched.
    g_id = pin.computeGeneralizedGravity(est.model, est.model.createData(), q[0])
    np.testing.assert_allclose(g_id, tau[0], rtol=1e-6, atol=1e-9)
    assert est.estimable.sum() < est.estimable.size


def test_nan_is_refused_naming_sample_and_column(arms):
    nominal, _ = arms
    ident = PatientIdentifier(nominal)
    N = REF.t.size
    q = np.zeros((N, 3))
    q[17, 1] = np.nan
    with pytest.raises(ExoIlcInputError, match=r"'q'.*sample 17, column 'q2'"):
        ident.add_trial(REF.t, q, np.zeros((N, 3)))
    tau = np.zeros((N, 3))
    tau[3, 2] = np.inf
    with pytest.raises(ExoIlcInputError, match=r"'tau'.*sample 3, column 'tau3'"):
        ident.add_trial(REF.t, np.zeros((N, 3)), tau)
    with pytest.raises(ExoIlcInputError, match="one time grid"):
        ident.add_trial(REF.t, np.zeros((N, 3)), np.zeros((N, 3)))
        ident.add_trial(REF.t * 2, np.zeros((N, 3)), np.zeros((N, 3)))


def test_zero_phase_derivatives_of_a_polynomial_are_exact():
    t = np.linspace(0.0, 1.0, 1001)
    q = np.column_stack([t**3, 2 * t**2 - t, np.ones_like(t)])
    qs, qd, qdd = zero_phase_derivatives(t, q, window=0.05, order=4)
    np.testing.assert_allclose(qs, q, atol=1e-12)
    np.testing.assert_allclose(qd[:, 0], 3 * t**2, atol=1e-9)
    np.testing.assert_allclose(qdd[:, 1], 4.0, atol=1e-7)
    with pytest.raises(ExoIlcInputError, match="fewer than the derivative filter"):
        zero_phase_derivatives(t[:10], q[:10], window=0.05)


def _joint_model_trials():
    """Three exactly known motions of the nominal arm with friction and passive moments."""
    from exo_ilc.dynamics.joint_models import JointModel, joint_columns
    from exo_ilc.dynamics.rigid_body import inverse_dynamics_along
    from exo_ilc.urdf import default_urdf

    arm = ArmModel.load(default_urdf())
    jm = JointModel(parts=("friction", "passive"))
    names = jm.names(3)
    true = {"friction:q1.viscous": 1.0, "friction:q2.viscous": 1.05,
            "friction:q3.viscous": 0.75, "friction:q3.coulomb": 0.3,
            "passive:q3.linear": 2.0, "passive:q3.lower": 0.5,
            "passive:q2*q3@q3": 0.8, "passive:q2.upper": 0.4}  # fmt: skip
    phi = np.zeros(len(names))
    for k, v in true.items():
        phi[names.index(k)] = v
    t = np.arange(0, 2, 2e-3)
    trials = []
    for k, (a, f) in enumerate([([1.2, 0.6, 1.0], 0.7), ([0.5, 1.0, 1.8], 1.1),
                                ([1.5, 0.3, 0.4], 0.4)]):  # fmt: skip
        w, a = 2 * np.pi * f, np.asarray(a) / 2
        q = np.outer(1 - np.cos(w * t), a) + 0.1 * k
        qd, qdd = np.outer(w * np.sin(w * t), a), np.outer(w**2 * np.cos(w * t), a)
        tau = inverse_dynamics_along(arm, q, qd, qdd) + joint_columns(jm, q, qd) @ phi
        trials.append((t, q, tau, qd, qdd))
    return arm, jm, names, phi, true, trials


def test_identification_recovers_friction_and_passive_moments_to_one_percent():
    arm, jm, names, phi, true, trials = _joint_model_trials()
    ident = PatientIdentifier(arm, disturbance="none", joint_model=jm, stride=10)
    for tr in trials:
        ident.add_trial(*tr)
    est = ident.estimate()
    assert len(est.joint_parameter_names) == len(names)  # same order, the joints named
    for key, value in true.items():
        assert est.joint_parameters[names.index(key)] == pytest.approx(value, rel=1e-2)
    # What each part explains is measured: here friction and passive moments, not inertia.
    assert est.explained["friction"] > 0.1 and est.explained["passive"] > 0.1
    assert abs(est.explained["inertia"]) < 1e-3 and est.explained["unexplained"] < 1e-6


def test_a_trial_not_accepted_never_enters_the_identification():
    arm, jm, _, _, _, trials = _joint_model_trials()
    kept = PatientIdentifier(arm, disturbance="none", joint_model=jm, stride=20)
    marked = PatientIdentifier(arm, disturbance="none", joint_model=jm, stride=20)
    for tr in trials[:2]:
        kept.add_trial(*tr)
        marked.add_trial(*tr)
    t, q, tau, qd, qdd = trials[2]
    assert marked.add_trial(t, q, 5 * tau, qd, qdd, accepted=False) is False
    a, b = kept.estimate(), marked.estimate()
    assert marked.trials == 2 and b.excluded == 1 and a.excluded == 0
    np.testing.assert_array_equal(a.joint_parameters, b.joint_parameters)
    np.testing.assert_array_equal(a.parameters, b.parameters)
