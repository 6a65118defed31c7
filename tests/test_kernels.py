"""The compiled engine (numba kernels) against Pinocchio, the reference.

Kernel terms (A, c, g, RNEA, ABA) on random states of several robots; whole learning runs
of the paper scenario with both engines on matched, mass- and length-mismatched arms, with
and without saturation; the patient's torque and the saturation mask against Pinocchio
evaluated at the recorded samples; batched trials against single ones; arms built in memory.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.arm import paper_arm
from exo_ilc.dynamics import kernels
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError, SimulationDiverged, UnsupportedChainError
from exo_ilc.scenario import load_scenario
from exo_ilc.sim.experiment import build_arms, build_plant
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.plants import NonlinearPlant

from .conftest import ROBOTS
from .test_rodrigues import RPR_URDF

WEAK = np.array([4.0, 3.5, 1.1])  # N m: the paper motion needs more, so torques clip


@pytest.fixture(scope="module")
def rpr_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("rpr") / "rpr.urdf"
    p.write_text(RPR_URDF)
    return p


@pytest.fixture(scope="module")
def scenario():
    s = load_scenario()
    s.config["run"]["duration"] = 2.0  # a shorter motion keeps the Pinocchio runs quick
    return s


@pytest.fixture(scope="module")
def arms():
    params = paper_arm()
    return {
        "nominal": ArmModel.from_parameters(params),
        "mass": ArmModel.from_parameters(params.scaled(mass_factor=1.2)),
        "length": ArmModel.from_parameters(params.scaled(length_factor=1.2)),
    }


def _close(actual, expected, rel=1e-10):
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rel * scale)


@pytest.mark.parametrize("name", [*ROBOTS, "rpr"])
def test_kernel_terms_agree_with_pinocchio(name, rpr_path):
    path = rpr_path if name == "rpr" else ROBOTS[name]
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    packed = kernels.pack_model(model)
    rng = np.random.default_rng(7)
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    qs = rng.uniform(lo, hi, (50, model.nq))
    vs = rng.normal(size=qs.shape) * 2
    accs = rng.normal(size=qs.shape) * 5
    A, c, g = kernels.terms_batch(packed, qs, vs)
    for k, (q, v, a) in enumerate(zip(qs, vs, accs, strict=True)):
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        grav = pin.computeGeneralizedGravity(model, data, q)
        _close(A[k], M)
        _close(g[k], grav)
        _close(c[k], pin.rnea(model, data, q, v, np.zeros(model.nv)) - grav)
        tau = pin.rnea(model, data, q, v, a)
        _close(kernels.inverse_dynamics(packed, q, v, a), tau)
        _close(kernels.forward_dynamics(packed, q, v, tau), pin.aba(model, data, q, v, tau))
        _close(kernels.mass_matrix(packed, q), M)


def test_pack_model_refuses_joints_it_cannot_represent():
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(UnsupportedChainError):
        kernels.pack_model(model)
    model = pin.Model()
    model.addJoint(0, pin.JointModelHZ(0.1), pin.SE3.Identity(), "screw")
    with pytest.raises(UnsupportedChainError, match="neither revolute nor prismatic"):
        kernels.pack_model(model)


def _run(plant_arm, nominal, scenario, engine, saturate, iterations):
    plant = NonlinearPlant(
        plant_arm,
        nominal,
        scenario.disturbance(),
        saturate=saturate,
        effort_limit=WEAK if saturate else None,
        engine=engine,
    )
    keep = range(1, iterations + 1)
    return run_learning(plant, scenario.law(), scenario.feedback(), scenario.reference(),
                        iterations, keep=keep)  # fmt: skip


@pytest.mark.parametrize("patient", ["nominal", "mass", "length"])
@pytest.mark.parametrize("saturate", [False, True])
def test_engines_agree_over_learning_iterations(patient, saturate, arms, scenario):
    """Law in the loop: the feedforward of iteration k depends on all earlier trials."""
    K = 4
    runs = {
        e: _run(arms[patient], arms["nominal"], scenario, e, saturate, K)
        for e in ("compiled", "pinocchio")
    }
    fast, ref = runs["compiled"], runs["pinocchio"]
    assert fast.iterations == ref.iterations == K
    for k in range(1, K + 1):
        assert np.abs(fast.trials[k].q - ref.trials[k].q).max() < 1e-9
        assert np.abs(fast.trials[k].qd - ref.trials[k].qd).max() < 1e-7
    np.testing.assert_array_equal(fast.saturated_samples, ref.saturated_samples)
    if saturate:
        assert ref.saturated_samples.sum() > 0  # the weak limits really clip


@pytest.mark.parametrize("engine", ["compiled", "pinocchio"])
def test_patient_torque_and_saturation_mask_at_recorded_samples(engine, arms, scenario):
    """qdd[k] = ABA_patient(q, qd, clip(v) + tau_patient) + eta; the mask marks clipping."""
    ref, fb = scenario.reference(), scenario.feedback()
    patient, nominal = arms["length"], arms["nominal"]
    plant = NonlinearPlant(
        patient, nominal, scenario.disturbance(), saturate=True, effort_limit=WEAK, engine=engine
    )
    rng = np.random.default_rng(3)
    tau_p = np.sin(2 * np.pi * ref.t[:, None] / ref.duration + rng.uniform(0, 6, 3)) * 2.0
    res = plant.run_trial(np.zeros_like(ref.q), ref, fb, tau_patient=tau_p)
    d = res.data
    eta = scenario.disturbance()(ref.t)
    Pd, Nd = patient.model.createData(), nominal.model.createData()
    for k in range(0, len(ref.t), 97):
        u = fb.kp * (ref.q[k] - d.q[k]) + fb.kv * (ref.qd[k] - d.qd[k])
        np.testing.assert_allclose(d.u[k], u, atol=1e-12)
        v = pin.rnea(nominal.model, Nd, d.q[k], d.qd[k], u)
        np.testing.assert_array_equal(res.saturated_mask[k], np.abs(v) > WEAK)
        np.testing.assert_allclose(res.torque[k], np.clip(v, -WEAK, WEAK), atol=1e-10)
        a = pin.aba(patient.model, Pd, d.q[k], d.qd[k], res.torque[k] + tau_p[k]) + eta[k]
        np.testing.assert_allclose(d.qdd[k], a, atol=1e-9)
    assert res.saturated_mask.any()
    assert res.saturated_samples == int(res.saturated_mask.any(axis=1).sum())
    with pytest.raises(ExoIlcInputError, match="tau_patient"):
        plant.run_trial(np.zeros_like(ref.q), ref, fb, tau_patient=tau_p[:-1])


def test_batched_trials_equal_single_trials(arms, scenario):
    ref, fb = scenario.reference(), scenario.feedback()
    plant = NonlinearPlant(arms["nominal"], arms["nominal"], scenario.disturbance(),
                           saturate=True, effort_limit=WEAK)  # fmt: skip
    rng = np.random.default_rng(5)
    patients = [arms["mass"], arms["length"], arms["nominal"]]
    u_ff = rng.normal(size=(3, *ref.q.shape))
    tau_p = rng.normal(size=(3, *ref.q.shape)) * 0.5
    batch = plant.run_batch(u_ff, ref, fb, tau_patient=tau_p, patients=patients)
    assert len(batch) == 3 and np.all(batch.diverged == -1)
    for b, arm in enumerate(patients):
        single = NonlinearPlant(arm, arms["nominal"], scenario.disturbance(), saturate=True,
                                effort_limit=WEAK, engine="pinocchio")  # fmt: skip
        one = single.run_trial(u_ff[b], ref, fb, tau_patient=tau_p[b])
        got = batch.trial(b)
        assert np.abs(got.data.q - one.data.q).max() < 1e-9
        np.testing.assert_array_equal(got.saturated_mask, one.saturated_mask)
    # The batched Rodrigues terms of B states equal the single-state ones.
    packed = kernels.pack_model(arms["length"])
    qs, vs = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    A, c, g = kernels.terms_batch(packed, qs, vs)
    for k in range(5):
        for x, y in zip((A[k], c[k], g[k]), kernels.terms(packed, qs[k], vs[k]), strict=True):
            np.testing.assert_array_equal(x, y)


def test_divergence_is_reported_at_the_same_first_sample(arms, scenario):
    ref, fb = scenario.reference(), scenario.feedback()
    u_ff = np.zeros_like(ref.q)
    u_ff[1000:, 2] = 5e3  # a huge command on the elbow: the state leaves its bound
    samples = []
    for engine in ("compiled", "pinocchio"):
        plant = NonlinearPlant(arms["mass"], arms["nominal"], engine=engine)
        with pytest.raises(SimulationDiverged) as info:
            plant.run_trial(u_ff, ref, fb)
        samples.append(info.value.sample)
    assert samples[0] == samples[1] > 1000
    batch = NonlinearPlant(arms["mass"], arms["nominal"]).run_batch(
        np.stack([u_ff, np.zeros_like(u_ff)]), ref, fb
    )
    assert batch.diverged.tolist() == [samples[0], -1]
    with pytest.raises(SimulationDiverged):
        batch.trial(0)


def test_arms_are_built_in_memory(tmp_path, monkeypatch, arms):
    monkeypatch.chdir(tmp_path)
    arm = ArmModel.from_parameters(paper_arm().scaled(mass_factor=1.3, length_factor=0.9))
    assert arm.urdf_path is None and list(tmp_path.iterdir()) == []
    on_disk = ArmModel.from_parameters(paper_arm().scaled(1.3, 0.9), tmp_path / "files")
    assert on_disk.urdf_path.is_file()
    q = np.array([0.4, -0.3, 1.1])
    for x, y in zip(
        kernels.pack_model(arm), kernels.pack_model(on_disk), strict=True
    ):  # same model either way
        np.testing.assert_allclose(x, y, atol=1e-15)
    M1 = pin.crba(arm.model, arm.workspace(), q)
    M2 = pin.crba(on_disk.model, on_disk.workspace(), q)
    np.testing.assert_allclose(M1, M2, atol=1e-15)
    # The scenario's arms: in memory unless a folder is given.
    s = load_scenario()
    built = build_arms(s)
    assert built.nominal.urdf_path is None and built.patient.urdf_path is None
    assert list(tmp_path.iterdir()) == [tmp_path / "files"]
    files = build_arms(s, tmp_path / "play")
    assert files.patient.urdf_path.is_file() and files.nominal.urdf_path.is_file()


def test_scenario_engine_key(arms):
    s = load_scenario()
    assert build_plant(s, "nonlinear", build_arms(s)).engine == "compiled"
    s.config["nonlinear"]["engine"] = "pinocchio"
    assert build_plant(s, "nonlinear", build_arms(s)).engine == "pinocchio"
    with pytest.raises(ExoIlcInputError, match="engine"):
        NonlinearPlant(arms["nominal"], engine="jax")


def test_scenario_file_rejects_an_unknown_engine(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[nonlinear]\nengine = "fast"\n')
    with pytest.raises(ExoIlcInputError, match=r"nonlinear.engine.*not one of"):
        load_scenario(path)


def _assert_fast_equals_generic(nominal, patient, w, fb, eta, tau_p, limit, ref):
    """One trial through the 3-R fast path and through the generic kernels: the same."""
    out = [
        kernels.trial(
            nominal,
            patient,
            w,
            fb.kp,
            fb.kv,
            eta,
            tau_p,
            limit,
            ref.q[0],
            ref.qd[0],
            ref.dt,
            1e3,
            1e4,
            fast=fast,
        )
        for fast in (True, False)
    ]
    assert out[0][6] == out[1][6] == -1
    for x, y in zip(out[0][:5], out[1][:5], strict=True):
        _close(x, y, rel=1e-11)
    np.testing.assert_array_equal(out[0][5], out[1][5])
    if limit is not None:
        assert out[0][5].any()


@pytest.mark.parametrize("patient", ["nominal", "mass", "length"])
def test_fast_3r_path_equals_generic_kernels(patient, arms, scenario, rpr_path):
    """The register-resident 3-revolute path against the generic (reference) kernels."""
    ref, fb = scenario.reference(), scenario.feedback()
    nominal, plant = kernels.pack_model(arms["nominal"]), kernels.pack_model(arms[patient])
    assert kernels.is_serial_3r(nominal[0][None]) and kernels.is_serial_3r(plant[0][None])
    assert not kernels.is_serial_3r(
        kernels.pack_model(pin.buildModelFromUrdf(str(rpr_path)))[0][None]
    )
    rng = np.random.default_rng(11)
    w = fb.kp * ref.q + fb.kv * ref.qd + rng.normal(size=ref.q.shape)
    eta = scenario.disturbance()(ref.t)
    tau_p = rng.normal(size=ref.q.shape) * 0.5
    for limit in (None, WEAK):
        _assert_fast_equals_generic(nominal, plant, w, fb, eta, tau_p, limit, ref)


def _general_3r(seed, inertia_scale=1.0, rng_geometry=None):
    """A serial 3-revolute chain with tilted axes and rotated, offset joint placements."""
    geo = np.random.default_rng(seed if rng_geometry is None else rng_geometry)
    rng = np.random.default_rng(seed)
    model = pin.Model()
    parent = 0
    axes = [np.array([0.0, 0.0, 1.0]), np.array([-1.0, 0.0, 0.0])]  # coordinate axes too
    for i in range(3):
        axis = axes[i] if i < len(axes) and seed % 2 == 0 else geo.normal(size=3)
        axis = axis / np.linalg.norm(axis)
        placement = pin.SE3(pin.rpy.rpyToMatrix(*geo.uniform(-np.pi, np.pi, 3)),
                            geo.normal(size=3) * 0.15)  # fmt: skip
        jid = model.addJoint(parent, pin.JointModelRevoluteUnaligned(axis), placement, f"j{i}")
        L = rng.normal(size=(3, 3))
        inertia = pin.Inertia(
            inertia_scale * rng.uniform(0.5, 2.0),
            geo.normal(size=3) * 0.1,
            inertia_scale * (L @ L.T * 0.01 + np.eye(3) * 0.01),
        )
        model.inertias[jid] = inertia  # exact lever (appendBodyToJoint rounds m c / m)
        parent = jid
    return model


@pytest.mark.parametrize("seed", [1, 2])
def test_fast_3r_path_on_general_geometry(seed, scenario):
    """The fast path in canonical joint frames equals the generic kernels on any 3-R chain.

    Tilted axes and rotated, offset placements; a patient with the same geometry (inertias
    differ) and one with another geometry; with and without clipping.
    """
    ref, fb = scenario.reference(), scenario.feedback()
    nominal = kernels.pack_model(_general_3r(seed))
    shared = kernels.pack_model(_general_3r(seed, inertia_scale=1.3))
    other = kernels.pack_model(_general_3r(seed + 10))
    assert kernels.same_geometry(nominal[0], shared[0])
    assert not kernels.same_geometry(nominal[0], other[0])
    # pack3: C_i z is the joint axis, the placement rotations are proper rotations.
    P = kernels.pack3(nominal[0])
    for i in range(3):
        R = P[i, :9].reshape(3, 3)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    rng = np.random.default_rng(seed)
    w = fb.kp * ref.q + fb.kv * ref.qd + rng.normal(size=ref.q.shape)
    eta = scenario.disturbance()(ref.t)
    tau_p = rng.normal(size=ref.q.shape) * 0.2
    for patient in (shared, other):
        for limit in (None, np.array([2.0, 1.5, 0.8])):
            _assert_fast_equals_generic(nominal, patient, w, fb, eta, tau_p, limit, ref)
