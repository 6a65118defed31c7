"""The patient model (sim/human.py): torque against its stated equations, and whole runs.

The runs use the shipped ``recovering`` scenario shortened to a 1 s motion at 2 ms (500
samples instead of 5001): the same loop, laws and patient, ten times cheaper. A 1 s motion
needs more inertial torque than the 5 s one, so it is the harder case for the error band.
"""

from __future__ import annotations

import copy
import tempfile

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.config.robustness import case_scenario
from exo_ilc.config.scenario import Scenario, load_scenario
from exo_ilc.control.base import TrialData
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.report.assistance import ASSISTANCE_COLUMNS, assistance_csv, assistance_metrics
from exo_ilc.sim.human import (
    Patient,
    PatientParams,
    effort,
    needed_torque,
    patient_from_config,
    robot_share,
)
from exo_ilc.sim.learning import run_learning
from exo_ilc.sim.providers import law_providers
from exo_ilc.sim.setup import build_arms, build_plant, learning_options
from exo_ilc.sim.setup import scenario_law as build_law
from exo_ilc.studies.cases import Case


@pytest.fixture(scope="module")
def short():
    """The recovering scenario on a 1 s, 2 ms trial: (scenario, reference, plant, providers)."""
    config = copy.deepcopy(case_scenario(load_scenario(), "recovering").config)
    config["run"].update(duration=1.0, dt=0.002)
    scenario = Scenario(config)
    ref = scenario.reference()
    with tempfile.TemporaryDirectory() as tmp:
        arms = build_arms(scenario, tmp)
        plant = build_plant(scenario, "nonlinear", arms)
        yield scenario, ref, plant, law_providers(plant, ref)


def test_capacity_schedule():
    p = PatientParams(capacity_start=0.2, capacity_end=0.8, capacity_trials=30)
    assert p.capacity(1) == pytest.approx(0.2)
    assert p.capacity(30) == pytest.approx(0.8)
    assert p.capacity(15.5) == pytest.approx(0.5)
    assert p.capacity(80) == pytest.approx(0.8)
    assert PatientParams(capacity_start=0.1, capacity_end=0.3).capacity(1) == 0.3
    assert patient_from_config({}) is None
    assert patient_from_config({"patient": {"capacity_end": 0.0}}) is None
    with pytest.raises(ExoIlcInputError, match="patient.retention"):
        PatientParams(retention=1.5)


def test_patient_torque_follows_its_equations(short):
    _, ref, plant, _ = short
    params = PatientParams(
        capacity_start=0.5, capacity_end=0.7, capacity_trials=3, retention=0.9,
        error_gain=(40.0, 30.0, 20.0), velocity_gain=(4.0, 3.0, 2.0), lead=0.004,
        slacking=0.5, initial_effort=0.6,
    )  # fmt: skip
    patient = Patient(params)
    patient.start(plant, ref)
    # Need: RNEA of the true arm along the reference, computed here independently.
    model, data = plant.plant.model, plant.plant.model.createData()
    need = np.array([pin.rnea(model, data, *x) for x in zip(ref.q, ref.qd, ref.qdd, strict=True)])
    np.testing.assert_allclose(patient.need, need, atol=1e-12)
    np.testing.assert_allclose(needed_torque(plant.plant, ref), need, atol=1e-12)
    tau1 = patient.torque_for(1)
    np.testing.assert_allclose(tau1, 0.6 * 0.5 * need)  # initial_effort x c_1 x need
    # A made-up trial: errors, and a robot torque whose effort is known.
    rng = np.random.default_rng(7)
    e = rng.normal(0, 0.05, ref.q.shape)
    ed = rng.normal(0, 0.2, ref.q.shape)
    z = np.zeros_like(e)
    trial = TrialData(ref.t, ref.q - e, ref.qd - ed, z, z, z, ref.q, ref.qd, ref.qdd)
    robot = 3.0 * np.abs(need) + 0.1
    patient.observe(1, trial, robot)
    share = effort(robot, ref.t).sum() / (effort(robot, ref.t).sum() + effort(tau1, ref.t).sum())
    f = 0.9 * (1 - 0.5 * share)
    s = 2  # lead 4 ms = 2 samples ahead, the last sample held
    e_ahead = np.vstack([e[s:], e[-1:], e[-1:]])
    ed_ahead = np.vstack([ed[s:], ed[-1:], ed[-1:]])
    acc = np.array([40.0, 30.0, 20.0]) * e_ahead + np.array([4.0, 3.0, 2.0]) * ed_ahead
    corr = np.array([pin.crba(model, data, q) @ a for q, a in zip(ref.q, acc, strict=True)])
    raw = f * tau1 + corr
    c2 = 0.6  # halfway from 0.5 to 0.7
    lo, hi = np.minimum(c2 * need, 0), np.maximum(c2 * need, 0)
    want = np.clip(raw, lo, hi)
    np.testing.assert_allclose(patient.torque_for(2), want, atol=1e-12)
    assert patient.history["retention"] == [pytest.approx(f)]
    # The clip is active somewhere in both directions (the check above is not vacuous).
    assert np.any(raw > hi) and np.any(raw < lo)
    with pytest.raises(ExoIlcInputError):
        patient.torque_for(4)


def test_tau_patient_enters_the_dynamics(short):
    scenario, ref, plant, _ = short
    fb = scenario.feedback()
    tau_p = np.tile([0.3, -0.2, 0.1], (ref.t.size, 1))
    u_ff = np.zeros_like(ref.q)
    res = plant.run_trial(u_ff, ref, fb, tau_patient=tau_p)
    base = plant.run_trial(u_ff, ref, fb)
    same = plant.run_trial(u_ff, ref, fb, tau_patient=np.zeros_like(ref.q))
    np.testing.assert_array_equal(same.data.q, base.data.q)  # zeros change nothing
    model, data = plant.plant.model, plant.plant.model.createData()
    q0, qd0 = res.data.q[0], res.data.qd[0]
    want = pin.aba(model, data, q0, qd0, res.torque[0] + tau_p[0])
    np.testing.assert_allclose(res.data.qdd[0], want, atol=1e-10)
    assert not np.allclose(res.data.q, base.data.q)
    with pytest.raises(ExoIlcInputError, match="tau_patient"):
        plant.run_trial(u_ff, ref, fb, tau_patient=tau_p[:-1])


def _run(short, params, law="aan_forgetting", iterations=30, keep=()):
    scenario, ref, plant, providers = short
    patient = Patient(params)
    law, fb = build_law(scenario, law, params={}, providers=providers)
    run = run_learning(plant, law, fb, ref, iterations, keep=keep, patient=patient)
    return run, patient


def test_full_capacity_patient_is_handed_the_motion(short):
    run, _ = _run(short, PatientParams(capacity_start=1.0, capacity_end=1.0))
    m = assistance_metrics(run)
    assert run.iterations == 30 and run.stopped is None
    assert m["robot_share"][0] > 0.5  # the robot starts by doing the whole motion
    assert m["robot_share"].min() < 0.1, m["robot_share"]
    assert m["max_abs_error"][3:].max() <= 0.05


def test_zero_capacity_patient_gets_full_assistance(short):
    run, patient = _run(short, PatientParams(capacity_start=0.0, capacity_end=0.0))
    m = assistance_metrics(run)
    np.testing.assert_array_equal(run.effort["patient"], 0.0)
    np.testing.assert_array_equal(m["robot_share"], 1.0)
    assert m["max_abs_error"][3:].max() <= 0.05, m["max_abs_error"]
    assert patient.history["capacity"] == [0.0] * 30


def test_efforts_and_csv(short):
    scenario, ref, _, _ = short
    run, _ = _run(short, PatientParams(capacity_start=0.4, capacity_end=0.4), iterations=3,
                  keep=(2,))  # fmt: skip
    # Robot effort of a kept trial against its recorded torque.
    np.testing.assert_allclose(run.effort["robot"][1], effort(run.torques[2], ref.t))
    m = assistance_metrics(run)
    pairs = zip(run.effort["robot"], run.effort["patient"], strict=True)
    np.testing.assert_allclose(m["robot_share"], [robot_share(r, p) for r, p in pairs])
    text = assistance_csv([Case("aan_forgetting", "recovering", "nonlinear", run)])
    lines = text.splitlines()
    assert lines[0] == ",".join(ASSISTANCE_COLUMNS)
    assert lines[0] == (
        "law,scenario,iteration,max_abs_error,rms_error,robot_effort,patient_effort,robot_share"
    )
    assert len(lines) == 4
    cells = lines[2].split(",")
    assert cells[:3] == ["aan_forgetting", "recovering", "2"]
    assert float(cells[3]) == pytest.approx(run.records["max_abs_error"][1].max())
    assert float(cells[5]) == pytest.approx(run.effort["robot"][1].sum())


def test_patient_needs_the_nonlinear_plant():
    scenario = case_scenario(load_scenario(), "recovering")
    ref = scenario.reference()
    options = learning_options(scenario, ref)
    assert isinstance(options["patient"], Patient)
    assert "patient" not in learning_options(load_scenario(), ref)  # default: no patient
    plant = build_plant(scenario, "linearized")
    with pytest.raises(ExoIlcInputError, match="nonlinear plant"):
        options["patient"].start(plant, ref)


@pytest.mark.slow
def test_compare_cli_writes_assistance_csv(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    config = tmp_path / "short.toml"
    config.write_text("[run]\nduration = 1.0\ndt = 0.002\n")
    exo_ilc = str(Path(sys.executable).with_name("exo-ilc"))
    out = tmp_path / "out"
    proc = subprocess.run(
        [exo_ilc, "compare", "--out", str(out), "--laws", "aan_forgetting,norm_optimal",
         "--scenarios", "recovering,nominal", "--iterations", "2", "--workers", "1",
         "--no-progress", "--config", str(config)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = (out / "assistance.csv").read_text().splitlines()
    assert lines[0] == ",".join(ASSISTANCE_COLUMNS)
    # 2 laws x 2 iterations on the nonlinear scenario; the linearized one has no torques.
    assert [tuple(x.split(",")[:3]) for x in lines[1:]] == [
        ("aan_forgetting", "recovering", "1"), ("aan_forgetting", "recovering", "2"),
        ("norm_optimal", "recovering", "1"), ("norm_optimal", "recovering", "2"),
    ]  # fmt: skip
    assert (out / "assist_recovering.png").stat().st_size > 0
    assert not (out / "assist_nominal.png").exists()


def test_torque_map_inverts_the_computed_torque(short):
    _, ref, plant, providers = short
    tau = np.random.default_rng(2).normal(0, 2.0, ref.q.shape)
    u = providers["torque_map"](tau)
    model, data = plant.nominal.model, plant.nominal.model.createData()
    back = np.array([pin.rnea(model, data, *x) for x in zip(ref.q, ref.qd, u, strict=True)])
    np.testing.assert_allclose(back, tau, atol=1e-9)  # eq. (9) with u: A(q_d) u + n = tau
    assert law_providers(build_plant(short[0], "linearized"), ref) == {}


def test_a_patient_gain_of_the_wrong_length_is_one_line(short):
    _, ref, plant, _ = short
    patient = Patient(PatientParams(capacity_end=0.5, error_gain=(40.0, 30.0)))
    with pytest.raises(ExoIlcInputError, match=r"^patient.error_gain: expected one number or 3"):
        patient.start(plant, ref)
    one = Patient(PatientParams(capacity_end=0.5, error_gain=40.0))  # one for every joint
    one.start(plant, ref)
    assert one.ge.tolist() == [40.0, 40.0, 40.0]
