"""The one run assembly (exo_ilc.sim.setup): every command's runs are built the same way."""

from __future__ import annotations

import numpy as np
import pytest

from exo_ilc.config.robustness import case_scenario
from exo_ilc.config.scenario import load_scenario
from exo_ilc.control.constraints import AntiWindup, Forgetting
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.sim.compare import run_case
from exo_ilc.sim.learning import StopReason
from exo_ilc.sim.setup import setup_run

SHORT = {"run": {"duration": 1.0, "dt": 0.004}}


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
    from exo_ilc.sim.experiment import run_scenario

    scenario = _scenario(tmp_path).overridden(
        {"run": {"iterations": 3, "plants": ["linearized"], "keep_iterations": [3]}}, "test"
    )
    paper = run_scenario(scenario, tmp_path / "urdf", progress=False).runs["linearized"]
    case = run_case("sgn_pdd2", "nominal", 3, config=scenario.config).run
    direct = setup_run(scenario).run(3)
    for run in (case, direct):
        np.testing.assert_array_equal(run.records["max_abs_error"], paper.records["max_abs_error"])
