"""One contract over every registered plant (exo_ilc.sim.plants), as the laws have theirs.

A plant registered by its module is built by the one run assembly from its spec, runs a
trial of the scenario's reference with the records every plant gives (the state, the
torque, finite and on the grid), says its name, and takes the patient's torque if its spec
says so. A new plant passes this by registering a spec; nothing else names it.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from exo_ilc.config.scenario import load_scenario
from exo_ilc.config.schema import PLANTS as SCENARIO_PLANTS
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.sim.plant import Plant, TrialResult
from exo_ilc.sim.plants import PLANTS, plant_spec
from exo_ilc.sim.setup import build_arms, build_plant

#: Plants that need an optional extra, and the module it brings.
EXTRA = {"musculoskeletal": "myosuite"}


def _params() -> list:
    marks = {name: [pytest.mark.myo] for name in EXTRA}
    return [pytest.param(name, marks=marks.get(name, []), id=name) for name in PLANTS]


@pytest.fixture(scope="module")
def scenario():
    return load_scenario().overridden({"run": {"duration": 0.2, "dt": 0.004}}, "short")


@pytest.fixture(scope="module")
def arms(scenario, tmp_path_factory):
    return build_arms(scenario, tmp_path_factory.mktemp("arms"))


def test_every_plant_a_scenario_can_name_is_registered_and_no_other():
    assert set(PLANTS) == set(SCENARIO_PLANTS)
    with pytest.raises(
        ExoIlcInputError, match="unknown plant .nope. \\(linearized, musculoskeletal, nonlinear\\)"
    ):
        plant_spec("nope")


@pytest.mark.parametrize("name", _params())
def test_the_plant_keeps_the_contract(name, scenario, arms):
    if name in EXTRA:
        pytest.importorskip(EXTRA[name])
    spec = PLANTS[name]
    assert spec.name == name and spec.playback_arm in ("patient", "nominal")
    assert spec.section is None or spec.section in scenario.config
    plant = build_plant(scenario, name, arms)
    assert isinstance(plant, Plant) and plant.name == name
    assert plant.describe()["name"] == name
    if spec.needs_arms:
        with pytest.raises(ExoIlcInputError, match=f"the {name} plant needs the scenario's arms"):
            build_plant(scenario, name, None)
    ref, n = scenario.reference(), scenario.n_joints
    result = plant.run_trial(np.zeros_like(ref.q), ref, scenario.feedback())
    assert isinstance(result, TrialResult)
    torque = () if result.torque is None else (result.torque,)  # None: a model without torque
    for array in (result.data.q, result.data.qd, result.data.qdd, *torque):
        assert array.shape == (ref.t.size, n) and np.all(np.isfinite(array))
    np.testing.assert_array_equal(result.data.t, ref.t)
    takes = "tau_patient" in inspect.signature(plant.run_trial).parameters
    assert takes == spec.patient_torque
    if spec.patient_torque:
        pushed = plant.run_trial(
            np.zeros_like(ref.q), ref, scenario.feedback(), tau_patient=np.full_like(ref.q, 0.5)
        )
        assert not np.array_equal(pushed.data.q, result.data.q)
