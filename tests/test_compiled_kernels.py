"""The compiled kernels in use (exo_ilc.dynamics.compiled), through the nonlinear plant.

The kernels themselves are checked against the reference engine and Pinocchio in
tests/test_engines.py (one contract over every fast/reference pair). Here: models the
kernels refuse; whole learning runs of the paper scenario with both engines on matched,
mass- and length-mismatched arms, with and without saturation; the patient's torque and the
saturation mask against Pinocchio evaluated at the recorded samples; the first sample out
of bounds; arms built in memory; the scenario's engine key.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.arm import paper_arm
from exo_ilc.config.scenario import load_scenario
from exo_ilc.dynamics import compiled
from exo_ilc.dynamics.rigid_body import ArmModel
from exo_ilc.errors import ExoIlcInputError, SimulationDiverged, UnsupportedChainError
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.nonlinear import NonlinearPlant
from exo_ilc.sim.setup import build_arms, build_plant

WEAK = np.array([4.0, 3.5, 1.1])  # N m: the paper motion needs more, so torques clip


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


def test_pack_model_refuses_joints_it_cannot_represent():
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(UnsupportedChainError):
        compiled.pack_model(model)
    model = pin.Model()
    model.addJoint(0, pin.JointModelHZ(0.1), pin.SE3.Identity(), "screw")
    with pytest.raises(UnsupportedChainError, match="neither revolute nor prismatic"):
        compiled.pack_model(model)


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
    return run_learning(plant, scenario.paper_law(), scenario.feedback(), scenario.reference(),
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
        compiled.pack_model(arm), compiled.pack_model(on_disk), strict=True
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
