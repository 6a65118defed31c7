"""Named robustness scenarios as data: the scenarios of ``exo-ilc compare``.

They are in the shipped ``scenarios/robustness.toml``: each is the user's scenario with a few
keys overridden (a mismatched patient, weak actuators, sensor noise, ...) and validated like
any scenario file. A run on one is set up by :func:`exo_ilc.sim.setup.setup_run`.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

from exo_ilc.checks import validate
from exo_ilc.config.scenario import PLANTS, SCHEMA, Scenario
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "RobustnessScenario",
    "robustness_scenarios",
    "SCENARIOS",
    "DEFAULT_SCENARIOS",
    "case_scenario",
]

ROBUSTNESS_FILE = "robustness.toml"


@dataclass(frozen=True)
class RobustnessScenario:
    """One named scenario of ``exo-ilc compare``.

    Attributes
    ----------
    name : str
    description : str
    plant : {"linearized", "nonlinear", "musculoskeletal"}
    override : dict
        Scenario keys set on top of the user's scenario.
    default : bool
        Whether ``compare`` runs it when no ``--scenarios`` are given (the musculoskeletal
        ones need the ``myo`` extra and are named explicitly).
    """

    name: str
    description: str
    plant: str
    override: dict
    default: bool = True


@lru_cache(maxsize=1)
def _load() -> dict[str, RobustnessScenario]:
    shipped = resources.files("exo_ilc") / "scenarios" / ROBUSTNESS_FILE
    with shipped.open("rb") as fh:
        data = tomllib.load(fh)
    out = {}
    for name, entry in data.items():
        where = f"{ROBUSTNESS_FILE}: [{name}]"
        extra = set(entry) - {"description", "plant", "override", "default"}
        if extra:
            raise ExoIlcInputError(f"{where}: unknown key {sorted(extra)[0]!r}")
        if entry.get("plant") not in PLANTS:
            raise ExoIlcInputError(f"{where}.plant: must be one of {', '.join(PLANTS)}")
        override = validate(entry.get("override", {}), SCHEMA, (), f"{where}.override")
        default = entry.get("default", True)
        if not isinstance(default, bool):
            raise ExoIlcInputError(f"{where}.default: expected true or false")
        out[name] = RobustnessScenario(
            name, str(entry.get("description", "")), entry["plant"], override, default
        )
    return out


def robustness_scenarios() -> dict[str, RobustnessScenario]:
    """The named robustness scenarios, in file order.

    Returns
    -------
    dict of str to RobustnessScenario
    """
    return dict(_load())


#: Names of the robustness scenarios, in table order.
SCENARIOS = tuple(_load())
#: The scenarios ``compare`` runs when none are named.
DEFAULT_SCENARIOS = tuple(name for name, spec in _load().items() if spec.default)


def case_scenario(scenario: Scenario, name: str) -> Scenario:
    """``scenario`` with the robustness scenario ``name`` applied (a new object).

    Parameters
    ----------
    scenario : Scenario
        The user's scenario (left unchanged).
    name : str
        One of :data:`SCENARIOS`.

    Returns
    -------
    Scenario
        Runs on the robustness scenario's plant only.
    """
    scenarios = _load()
    if name not in scenarios:
        raise ExoIlcInputError(f"unknown scenario {name!r} (one of {', '.join(scenarios)})")
    spec = scenarios[name]
    override = {**spec.override, "run": {**spec.override.get("run", {}), "plants": [spec.plant]}}
    return scenario.with_config(override, f"{scenario.source} + {name}")
