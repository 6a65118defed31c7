"""The main job: the paper's scenario on both plants, with every output in one folder.

:func:`run_scenario` runs the scenario's learning loop on each of its plants, each set up by
:func:`exo_ilc.sim.setup.setup_run` (the one run assembly) from arms built once and shared;
:func:`paper_job` writes the figures, tables, trajectories and playback of such a run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_ilc.config.scenario import Scenario, load_run_scenario
from exo_ilc.interrupt import deferred_signals, received
from exo_ilc.io import (
    TRAJECTORIES,
    PlantTrajectories,
    Trajectories,
    atomic_write_bytes,
    open_run_folder,
    write_trajectories,
)
from exo_ilc.report.figures import (
    fig6_gains,
    fig7_max_error,
    fig8_tracking,
    fig9_errors,
    save_figure,
)
from exo_ilc.report.metrics import metrics_csv, run_json, summary_markdown
from exo_ilc.sim.learning import LearningRun
from exo_ilc.sim.plants import plant_spec
from exo_ilc.sim.setup import ScenarioArms, build_arms, setup_run

__all__ = [
    "paper_job",
    "write_outputs",
    "run_scenario",
    "ScenarioResult",
    "TRAJECTORIES",
    "PLAYBACK",
    "JobOutcome",
]

#: The offline meshcat playback written beside the figures.
PLAYBACK = "playback.html"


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


@dataclass
class JobOutcome:
    """What the paper job did: its result, the files it wrote, and whether it was cut short.

    Attributes
    ----------
    result : ScenarioResult
    files : list of Path
    interrupted : bool
        A SIGINT or SIGTERM stopped a run (or arrived while the outputs were written).
    """

    result: ScenarioResult
    files: list[Path]
    interrupted: bool

    @property
    def empty_runs(self) -> dict[str, str]:
        """Plants whose run completed no iteration, with the reason (an error, not a result)."""
        return {
            plant: run.stopped or "no iteration completed"
            for plant, run in self.result.runs.items()
            if run.iterations == 0
        }


def _save_trajectories(out_dir: Path, result: ScenarioResult) -> Path:
    plants = {}
    t = q_ref = None
    for plant, run in result.runs.items():
        kept = sorted(run.trials)
        if not kept:
            continue
        first = run.trials[kept[0]]
        if t is None:
            t, q_ref = first.t, first.q_ref
        arm = getattr(result.arms, plant_spec(plant).playback_arm)
        urdf = getattr(arm, "urdf_path", None)
        plants[plant] = PlantTrajectories(
            np.array(kept, dtype=int), np.stack([run.trials[k].q for k in kept]), urdf
        )
    names = tuple(result.arms.nominal.joint_names)
    return write_trajectories(out_dir, Trajectories(t, q_ref, plants, names))


def write_outputs(
    out_dir: Path, scenario: Scenario, result: ScenarioResult, started: float
) -> list[Path]:
    """Write metrics.csv, figures, summary.md, run.json and the trajectories.

    Parameters
    ----------
    out_dir : Path
        Output folder (created by the caller).
    scenario : Scenario
        The scenario that was run.
    result : ScenarioResult
        Its runs.
    started : float
        Start time (``time.time()``) for run.json.
    """
    files = []
    path = out_dir / "metrics.csv"
    atomic_write_bytes(path, metrics_csv(result.runs).encode())
    files.append(path)
    tol = scenario.tolerance
    for plant, run in result.runs.items():
        if not run.iterations:
            continue
        for stem, fig in (
            ("fig6", fig6_gains(run)),
            ("fig7", fig7_max_error(run, tol)),
            ("fig8", fig8_tracking(run)),
            ("fig9", fig9_errors(run)),
        ):
            files += save_figure(fig, out_dir / f"{stem}_{plant}")
    checkpoints = sorted({1, 10, 50, scenario.iterations} & set(range(1, scenario.iterations + 1)))
    summary = summary_markdown(result.runs, tol, checkpoints, result.seconds)
    path = out_dir / "summary.md"
    atomic_write_bytes(path, summary.encode())
    files.append(path)
    if result.arms is not None and any(r.trials for r in result.runs.values()):
        files.append(_save_trajectories(out_dir, result))
    reference = scenario.reference()
    law = {"type": scenario.law_name, "params": scenario.law_params}
    if scenario.law_name.startswith("sgn_pdd2"):
        law.update(scenario.paper_law().describe())
    extra = {
        "kind": "exo-ilc paper",
        "scenario_source": scenario.source,
        "law": law,
        # What ran, which a reference file decides (run.duration is the quintic's).
        "reference": {
            "name": reference.name,
            "duration": reference.duration,
            "dt": reference.dt,
            "samples": len(reference.t),
        },
        "run_seconds": result.seconds,
        "total_seconds": time.perf_counter() - started,
        "iterations_completed": {p: r.iterations for p, r in result.runs.items()},
        "stopped": {p: r.stopped for p, r in result.runs.items()},
        "saturated_samples": {p: int(r.saturated_samples.sum()) for p, r in result.runs.items()},
    }
    if result.arms is not None:
        extra["urdf"] = {
            "nominal": str(getattr(result.arms.nominal, "urdf_path", None)),
            "patient": str(getattr(result.arms.patient, "urdf_path", None)),
        }
    path = out_dir / "run.json"
    atomic_write_bytes(path, run_json(scenario.config, extra).encode())
    files.append(path)
    return files


def paper_job(
    out_dir: str | Path,
    config: str | Path | None = None,
    progress: bool = True,
    iterations: int | None = None,
    playback: bool = True,
    engine: str | None = None,
    arm: dict | None = None,
    tol: float | None = None,
) -> JobOutcome:
    """Run the paper's scenario (or the one in ``config``) and write every output.

    Parameters
    ----------
    out_dir : path-like
        Output folder: created, or a previous exo-ilc run in it replaced completely.
    config : path-like, optional
        TOML overriding the shipped paper scenario.
    progress : bool
        Progress bars.
    iterations : int, optional
        Override run.iterations.
    playback : bool
        Also write ``playback.html`` (meshcat, offline) of the kept iterations.
    engine : {"compiled", "pinocchio"}, optional
        Override ``nonlinear.engine``: the compiled (numba) kernels or the Pinocchio loop.
    arm : dict, optional
        ``[arm]`` keys set before the scenario's defaults are chosen (``--urdf`` /
        ``--joints``).
    tol : float, optional
        ``--tol``: each plant's run stops at the first trial with every joint within this
        (rad); it sets ``run.tolerance`` and ``run.stop_at_tolerance``.

    Returns
    -------
    JobOutcome
        Outputs are written even when a run is interrupted (Ctrl-C or SIGTERM): what was done
        is kept, and ``interrupted`` is set.

    Raises
    ------
    ExoIlcInputError
        A bad scenario or option (``iterations`` outside [1, 100000]), or an ``out_dir`` that
        exists and is not an exo-ilc run folder (see :func:`~exo_ilc.io.open_run_folder`);
        nothing is written then.
    """
    started = time.perf_counter()
    scenario = load_run_scenario(config, iterations, engine, arm)
    if tol is not None:
        stop = {"run": {"tolerance": tol, "stop_at_tolerance": True}}
        scenario = scenario.overridden(stop, "--tol")
    out_dir = Path(out_dir)
    folder = open_run_folder(out_dir, "paper")
    result = run_scenario(scenario, out_dir / "urdf", progress=progress)
    with deferred_signals():  # a second signal must not cut a file or figure in half
        files = write_outputs(out_dir, scenario, result, started)
        if playback and result.arms is not None and any(r.trials for r in result.runs.values()):
            from exo_ilc.viz.scene import PlaybackData, build_playback

            data = PlaybackData.from_run_dir(out_dir)
            files.append(build_playback(data).write_html(out_dir / PLAYBACK))
        folder.finish([*files, out_dir / "urdf"])
    return JobOutcome(result, files, result.interrupted or received() is not None)
