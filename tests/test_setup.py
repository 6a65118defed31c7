"""The one run assembly (exo_ilc.sim.setup): every command's runs are built the same way."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exo_ilc.config.robustness import case_scenario
from exo_ilc.config.scenario import load_scenario
from exo_ilc.control.wrappers import AntiWindup, Forgetting
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.sim.learning import StopReason
from exo_ilc.sim.setup import setup_run
from exo_ilc.studies.cases import run_case
from tests.support.robots import four_joint_urdf

SHORT = {"run": {"duration": 1.0, "dt": 0.004}}
ARM7_URDF = Path(__file__).resolve().parents[1] / "urdf" / "exo_arm7.urdf"


def _scenario(tmp_path, text: str = ""):
    p = tmp_path / "s.toml"
    p.write_text("[run]\nduration = 1.0\ndt = 0.004\n" + text)
    return load_scenario(p)


def test_the_scenarios_forgetting_wraps_every_law(tmp_path):
    scenario = _scenario(tmp_path, "[law]\nforgetting_rate = 0.05\n")
    for law in ("sgn_pdd2", "pd_type", "norm_optimal"):
        built = setup_run(scenario, "linearized", law=law).law
        assert isinstance(built, Forgetting) and built.inner.name == law


def test_anti_windup_wraps_the_laws_that_do_not_limit_themselves(tmp_path):
    scenario = case_scenario(_scenario(tmp_path), "weak_actuators")
    assert isinstance(setup_run(scenario, law="pd_type").law, AntiWindup)
    limited = setup_run(scenario, law="constrained_norm_optimal").law
    assert not isinstance(limited, AntiWindup) and limited.name == "constrained_norm_optimal"


def test_compare_learns_with_the_gains_the_users_file_gives_its_own_law(tmp_path):
    """A scenario file's [law.params] reach `compare` for the law it names."""
    p = tmp_path / "s.toml"
    p.write_text(
        "[run]\nduration = 1.0\ndt = 0.004\n"
        '[law]\ntype = "pd_type"\nparams = { gp = [0.0, 0.0, 0.0], gd = [0.0, 0.0, 0.0] }\n'
    )
    config = load_scenario(p).config
    defaults = {**config, "law": {**config["law"], "params": {}}}
    frozen = run_case("pd_type", "nominal", 3, config=config).run.records["max_abs_error"]
    learning = run_case("pd_type", "nominal", 3, config=defaults).run.records["max_abs_error"]
    np.testing.assert_array_equal(frozen[0], frozen[-1])  # zero gains: nothing is learned
    assert np.all(learning[-1] < 0.5 * learning[0])


def test_a_law_that_needs_an_arm_model_does_not_run_on_the_linearized_plant(tmp_path):
    run = setup_run(_scenario(tmp_path), "linearized", law="newton_ilc").run(2)
    assert run.stop is StopReason.NOT_RUN and run.iterations == 0
    assert "patient_model" in run.stopped


@pytest.mark.parametrize("seed", [-5, 2**64, 1.5, True])
def test_a_seed_follows_the_rule_of_run_seed(tmp_path, seed):
    with pytest.raises(ExoIlcInputError, match="^seed: "):
        setup_run(_scenario(tmp_path), "linearized", seed=seed)


def test_the_paper_job_compare_and_a_setup_agree_on_the_same_run(tmp_path):
    from exo_ilc.studies.paper import run_scenario

    scenario = _scenario(tmp_path).overridden(
        {"run": {"iterations": 3, "plants": ["linearized"], "keep_iterations": [3]}}, "test"
    )
    paper = run_scenario(scenario, tmp_path / "urdf", progress=False).runs["linearized"]
    case = run_case("sgn_pdd2", "nominal", 3, config=scenario.config).run
    direct = setup_run(scenario).run(3)
    for run in (case, direct):
        np.testing.assert_array_equal(run.records["max_abs_error"], paper.records["max_abs_error"])


SEVEN_GAINS = (
    "[reference]\nq_final = [0.5, 0.4, 0.3, 0.6, 0.2, 0.1, 0.1]\n"
    "[feedback]\nkp = [10.0, 25.0, 5.0, 2.0, 2.0, 2.0, 2.0]\n"
    "kv = [4.6, 15.0, 5.0, 6.0, 3.0, 3.0, 3.0]\n"
    '[disturbance]\nelbow_flexion = [{ type = "sin", amplitude = 0.2, omega = 3.14159 }]\n'
)


@pytest.mark.parametrize("arm", ["joints = 7", "urdf7", "urdf4"])
def test_arms_of_four_and_seven_joints_learn_on_the_linearized_plant(tmp_path, arm):
    if arm == "urdf7":
        arm = f'urdf = "{ARM7_URDF}"'
    gains = SEVEN_GAINS
    if arm == "urdf4":
        arm = f'urdf = "{four_joint_urdf(tmp_path)}"'
        gains = "[reference]\nq_final = [0.5, 0.4, 0.6, 0.2]\n[feedback]\nkp = 10.0\nkv = 6.0\n"
    scenario = _scenario(tmp_path, f"[arm]\n{arm}\n" + gains)
    n = scenario.n_joints
    assert n in (4, 7)
    for law in ("pd_type", "norm_optimal"):
        setup = setup_run(scenario, "linearized", law=law)
        assert setup.plant.n == n and setup.reference.n == n
        errors = setup.run(3).records["max_abs_error"]
        assert errors.shape == (3, n)
        assert np.all(errors[-1] < 0.8 * errors[0]), (law, errors)


@pytest.fixture(scope="module")
def seven_joint_nonlinear(tmp_path_factory):
    """newton_ilc on the 7-joint arm with segment masses +20 %, on both engines (1 s, 4 ms)."""
    tmp = tmp_path_factory.mktemp("seven")
    scenario = _scenario(tmp, "[arm]\njoints = 7\n" + SEVEN_GAINS)
    runs = {}
    for engine in ("compiled", "pinocchio"):
        s = scenario.overridden({"nonlinear": {"engine": engine}}, "--engine")
        runs[engine] = setup_run(s, "nonlinear", law="newton_ilc", seed=3).run(3)
    return scenario, runs


def test_the_seven_joint_arm_learns_on_the_nonlinear_plant_with_both_engines(seven_joint_nonlinear):
    _, runs = seven_joint_nonlinear
    compiled = runs["compiled"].records["max_abs_error"]
    assert compiled.shape == (3, 7) and runs["compiled"].stop is not StopReason.NOT_RUN
    assert compiled[-1].max() < 1e-3 < compiled[0].max()
    np.testing.assert_allclose(compiled, runs["pinocchio"].records["max_abs_error"], atol=1e-9)


def test_the_patient_of_an_arm_is_scaled_segment_by_segment_or_by_one_factor(tmp_path):
    from exo_ilc.sim.setup import build_arms

    seven = _scenario(
        tmp_path,
        "[arm]\njoints = 7\n" + SEVEN_GAINS + "[nonlinear]\n"
        "patient_mass_factor = { upper_arm = 1.0, forearm = 1.0, hand = 1.5 }\n",
    )
    arms = build_arms(seven)
    mass = {  # link name -> (nominal, patient) mass
        name: (arms.nominal.model.inertias[i].mass, arms.patient.model.inertias[i].mass)
        for i, name in enumerate(arms.nominal.model.names)
    }
    assert mass["wrist_radial_deviation"][1] == pytest.approx(
        1.5 * mass["wrist_radial_deviation"][0]
    )
    assert mass["elbow_flexion"][1] == pytest.approx(mass["elbow_flexion"][0])
    urdf = _scenario(tmp_path, f'[arm]\nurdf = "{ARM7_URDF}"\n' + SEVEN_GAINS)
    arms = build_arms(urdf)  # the paper's default factor 1.2, on every body of the URDF
    nominal = [inertia.mass for inertia in arms.nominal.model.inertias]
    patient = [inertia.mass for inertia in arms.patient.model.inertias]
    np.testing.assert_allclose(patient, 1.2 * np.asarray(nominal))


def test_the_musculoskeletal_scenarios_are_named_not_run_by_default():
    from exo_ilc.config.robustness import DEFAULT_SCENARIOS, SCENARIOS

    myo = {"myo_passive", "myo_tone", "myo_spastic"}
    assert myo <= set(SCENARIOS) and not myo & set(DEFAULT_SCENARIOS)


@pytest.mark.parametrize(
    "text,match",
    [
        ("[musculoskeletal]\ntone = { all = 2.0 }\n", r"musculoskeletal.tone.all: 2.0 is outside"),
        ("[musculoskeletal]\nspasticity_groups = [1]\n", "musculoskeletal.spasticity_groups"),
        ("[patient_model]\nsecant_pairs = -1\n", "patient_model.secant_pairs: -1 is outside"),
    ],
)
def test_musculoskeletal_and_patient_model_keys_are_checked(tmp_path, text, match):
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(ExoIlcInputError, match=match):
        load_scenario(p)


@pytest.mark.myo
def test_a_musculoskeletal_scenario_runs_through_the_one_assembly(tmp_path):
    pytest.importorskip("mujoco")
    from exo_ilc.sim.musculoskeletal import MusculoskeletalPlant

    base = _scenario(tmp_path).overridden({"run": {"duration": 0.5}}, "test")
    scenario = case_scenario(base, "myo_passive").overridden(
        {"run": {"duration": 0.5, "dt": 0.004}}, "test"
    )
    setup = setup_run(scenario, law="newton_ilc", params={"r": 1e-7})
    assert isinstance(setup.plant, MusculoskeletalPlant) and "patient_model" in setup.providers
    err = setup.run(3).records["max_abs_error"].max(axis=1)
    assert err[-1] < 0.7 * err[0]


def test_a_wrapped_paper_law_still_records_its_schedule_values(tmp_path):
    scenario = _scenario(tmp_path, "[law]\nforgetting_rate = 0.05\nhole = 'upper'\n")
    setup = setup_run(scenario, "linearized")
    assert isinstance(setup.law, Forgetting)
    run = setup.run(3)
    # the schedule values are M(|se|), M'(|s ed|) of the paper's tables (hole filled above)
    M = scenario.paper_law()
    for k in range(3):
        for j in range(3):
            assert run.records["M"][k, j] == M.M[j](run.records["abs_error_sum"][k, j])
    assert set(run.records["M1"].ravel()) <= {0.01, 0.05, 0.09}
    other = setup_run(scenario, "linearized", law="pd_type").run(1)
    assert "M" not in other.records
