"""One contract over every registered law: built from its name, its defaults valid, one
trial and one update on a short run give a finite feedforward of the reference's shape."""

from __future__ import annotations

import numpy as np
import pytest

from exo_ilc.config.robustness import case_scenario
from exo_ilc.config.scenario import load_scenario
from exo_ilc.control.registry import LAWS, REGISTRY, check_params
from exo_ilc.sim.setup import setup_run

SHORT = {"run": {"duration": 0.5, "dt": 0.005}}


@pytest.fixture(scope="module")
def scenarios():
    base = load_scenario().overridden(SHORT, "test")
    limited = case_scenario(base, "weak_actuators").overridden(SHORT, "test")
    return {"plain": case_scenario(base, "mass_mismatch"), "limited": limited}


@pytest.mark.parametrize("name", LAWS)
class TestLawContract:
    def test_its_entry_describes_it(self, name):
        spec = REGISTRY[name]
        assert spec.name == name and spec.summary and "\n" not in spec.summary
        check_params(name, {}, 3)  # the defaults are valid parameters

    @pytest.mark.parametrize("where", ["plain", "limited"])
    def test_one_trial_and_one_update_give_a_finite_feedforward(self, name, where, scenarios):
        setup = setup_run(scenarios[where], "nonlinear", law=name, params={})
        law, ref = setup.law, setup.reference
        assert law.name == name
        u0 = law.initial(ref.t, ref.q, ref.qd, ref.qdd)
        assert u0.shape == ref.q.shape and np.all(np.isfinite(u0))
        result = setup.plant.run_trial(u0, ref, setup.feedback)
        update = law.update(result.data)
        assert np.shape(update.u_ff) == ref.q.shape and np.all(np.isfinite(update.u_ff))

    def test_a_learning_run_completes(self, name, scenarios):
        run = setup_run(scenarios["plain"], "nonlinear", law=name, params={}).run(2)
        assert run.iterations == 2 and run.stop is None
        assert np.all(np.isfinite(run.records["max_abs_error"]))
