"""Run a scenario's learning loop on each of its plants (the paper job).

Each run is set up by :func:`exo_ilc.sim.setup.setup_run`, the one run assembly; the arms
(:func:`~exo_ilc.sim.setup.build_arms`) are built once and shared by the plants.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from exo_ilc.config.scenario import Scenario
from exo_ilc.sim.learning import LearningRun
from exo_ilc.sim.setup import ScenarioArms, build_arms, setup_run

__all__ = ["run_scenario", "ScenarioResult"]


@dataclass
class ScenarioResult:
    """Runs of every plant of a scenario, with their wall-clock times (s).

    Attributes
    ----------
    runs : dict of str to LearningRun
        The run of each plant, by plant name.
    seconds : dict of str to float
        Wall-clock time of each run (s).
    arms : ScenarioArms or None
        The arms the plants were built from.
    """

    runs: dict[str, LearningRun] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    arms: ScenarioArms | None = None

    @property
    def interrupted(self) -> bool:
        """Whether the user stopped a run."""
        return any(r.interrupted for r in self.runs.values())


def run_scenario(scenario: Scenario, workdir: str | Path, progress: bool = True) -> ScenarioResult:
    """Run the scenario's learning loop on each of its plants.

    Parameters
    ----------
    scenario : Scenario
    workdir : path-like
        Where the generated URDF files go (the paper job's playback shows them).
    progress : bool
        Progress bars in the terminal.

    Returns
    -------
    ScenarioResult
        Stops after the first plant whose run the user interrupted (Ctrl-C), keeping it.
    """
    arms = build_arms(scenario, workdir)  # files: playback shows these URDFs
    result = ScenarioResult(arms=arms)
    for name in scenario.config["run"]["plants"]:
        run = setup_run(scenario, name, arms=arms)
        start = time.perf_counter()
        result.runs[name] = run.run(
            scenario.iterations,
            keep=scenario.config["run"]["keep_iterations"],
            progress=f"{name} plant" if progress else False,
        )
        result.seconds[name] = time.perf_counter() - start
        if result.interrupted:
            break
    return result
