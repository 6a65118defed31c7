"""exo_ilc.config.sections: the scenario's sections other layers read, typed and frozen."""

import dataclasses

import pytest

from exo_ilc.config.scenario import load_scenario
from exo_ilc.control.registry import LawWrappers

_FILE = """[run]
iterations = 7
plants = ["nonlinear", "linearized"]
stop_at_tolerance = true
[nonlinear]
patient_mass_factor = [1.1, 1.3]
saturate = true
effort_limit = [4.0, 3.5, 1.1]
effort_fatigue = 0.01
anti_windup = "freeze"
[safety]
max_abs_q = 5.0
[initial_state]
q_offset = { elbow_flexion = 0.01 }
[measurement]
q_noise_sigma = 1e-4
[law]
type = "pd_type"
params = { gp = 3.0 }
forgetting_rate = 0.05
[patient_model]
secant_pairs = 3
"""


@pytest.fixture
def sections(tmp_path):
    (tmp_path / "s.toml").write_text(_FILE)
    return load_scenario(tmp_path / "s.toml").sections


def test_the_sections_hold_the_files_values_and_the_papers_defaults(sections):
    run, plant, varies = sections.run, sections.plant, sections.variation
    assert (run.iterations, run.plants, run.stop_at_tolerance) == (
        7,
        ("nonlinear", "linearized"),
        True,
    )
    assert run.keep_iterations == (1, 10, 50, 100) and run.seed == 0
    assert plant.mass_factor == (1.1, 1.3) and plant.length_factor == 1.0
    assert plant.effort_limit == (4.0, 3.5, 1.1) and plant.effort_fatigue == 0.01
    assert (plant.max_abs_q, plant.max_abs_qd) == (5.0, 200.0) and not plant.same_arm
    assert varies.q_offset == (0.0, 0.0, 0.01) and varies.q_noise_sigma == 1e-4
    assert sections.law.type == "pd_type" and dict(sections.law.params) == {"gp": 3.0}
    assert sections.patient_model.secant_pairs == 3 and not sections.patient_model.trust_region


def test_the_paper_scenarios_patient_is_heavier_and_a_neutral_one_is_the_same_arm(tmp_path):
    assert not load_scenario().sections.plant.same_arm  # masses x 1.2
    (tmp_path / "s.toml").write_text("[nonlinear]\npatient_mass_factor = [1.0, 1.0]\n")
    assert load_scenario(tmp_path / "s.toml").sections.plant.same_arm


def test_the_law_sections_wrappers_are_the_scenarios(sections):
    assert sections.law.wrappers(sections.plant) == LawWrappers(0.05, 20.0, "freeze", True)
    assert sections.law.wrappers(sections.plant, "off").anti_windup == "off"


def test_the_sections_cannot_be_changed(sections):
    with pytest.raises(dataclasses.FrozenInstanceError):
        sections.plant.saturate = False
    with pytest.raises(TypeError):
        sections.law.params["gp"] = 1.0
