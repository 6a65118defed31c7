"""Stop when learned: a run ends at the first trial with every joint within its tolerance.

``run_learning(stop_within=...)``, the scenario key ``run.stop_at_tolerance`` and ``--tol`` of
``paper``, ``compare`` and ``cohort``; and a progress bar over many runs that advances per
trial, in this process and from a Dask worker.
"""

from __future__ import annotations

import csv
import io
import json
import re
import time

import numpy as np
import pytest

from exo_ilc.config.scenario import load_scenario
from exo_ilc.parallel import runner
from exo_ilc.parallel.progress import listening, trial_done
from exo_ilc.parallel.runner import Task, run_tasks
from exo_ilc.sim.learning import StopReason, run_learning
from exo_ilc.sim.linearized import LinearizedPlant
from exo_ilc.sim.setup import setup_run
from tests.support.cli import assert_one_line, run_cli

TOL = 2e-3  # the paper's law on the linearized plant: every joint within it by trial ~10
SHORT = "[run]\niterations = 6\nduration = 1.0\ndt = 0.005\nplants = ['linearized']\n"


def _paper_run(iterations, **kw):
    scenario = load_scenario(None)
    plant = LinearizedPlant(3, scenario.disturbance())
    law, feedback, ref = scenario.paper_law(), scenario.feedback(), scenario.reference()
    return run_learning(plant, law, feedback, ref, iterations, **kw)


@pytest.fixture(scope="module")
def full():
    return _paper_run(14)


def test_a_run_stops_at_the_first_trial_with_every_joint_within_the_tolerance(full):
    within = np.flatnonzero(np.all(full.records["max_abs_error"] <= TOL, axis=1))
    assert within.size and within[0] + 1 < 14
    k = int(within[0]) + 1
    run = _paper_run(14, stop_within=TOL)
    assert run.iterations == k
    assert run.stop is StopReason.LEARNED and run.learned
    assert run.stopped == f"stopped at trial {k}: every joint within {TOL:g} rad"
    assert k in run.trials  # the last trial is kept, as a full run's last is
    for key, rows in run.records.items():  # the trials up to k are those of the full run
        np.testing.assert_array_equal(rows, full.records[key][:k], err_msg=key)


def test_a_tolerance_never_reached_runs_every_iteration_bit_for_bit(full):
    run = _paper_run(14, stop_within=1e-12)
    assert run.iterations == 14 and run.stop is None and run.stopped is None
    for key, rows in run.records.items():
        np.testing.assert_array_equal(rows, full.records[key], err_msg=key)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_a_stop_tolerance_that_is_not_a_positive_number_is_refused(bad):
    with pytest.raises(Exception, match="stop tolerance must be a positive number"):
        _paper_run(2, stop_within=bad)


def test_the_scenario_key_stops_the_run_and_is_off_by_default():
    scenario = load_scenario(None).overridden({"run": {"tolerance": TOL}}, "test")
    assert scenario.config["run"]["stop_at_tolerance"] is False
    assert setup_run(scenario, "linearized").run(12).iterations == 12
    on = scenario.overridden({"run": {"stop_at_tolerance": True}}, "test")
    run = setup_run(on, "linearized").run(12)
    assert run.learned and run.iterations < 12


def test_paper_tol_reports_where_it_stopped_in_the_summary(capsys, tmp_path):
    (tmp_path / "s.toml").write_text(SHORT)
    out = tmp_path / "o"
    proc = run_cli(capsys, "paper", "--out", out, "--config", tmp_path / "s.toml", "--tol", "0.15")
    assert proc.returncode == 0, proc.stderr
    summary = (out / "summary.md").read_text()
    found = re.search(
        r"- linearized: (\d) iterations.*; stopped at trial (\d): every joint within "
        r"0.15 rad",
        summary,
    )
    assert found and found[1] == found[2] and 1 < int(found[1]) < 6, summary
    assert "STOPPED EARLY" not in summary
    assert "first iter <= 0.15 rad" in summary  # --tol is the summary's tolerance too
    assert json.loads((out / "run.json").read_text())["iterations_completed"] == {
        "linearized": int(found[1])
    }


def test_compare_and_cohort_tol_stop_each_run_and_say_so(capsys, tmp_path):
    (tmp_path / "s.toml").write_text(SHORT)
    cfg = tmp_path / "s.toml"
    proc = run_cli(
        capsys, "compare", "--out", tmp_path / "c", "--config", cfg, "--laws", "norm_optimal",
        "--scenarios", "nominal", "--iterations", "6", "--workers", "1", "--tol", "1e-3",
        "--no-progress",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    (row,) = csv.DictReader(io.StringIO((tmp_path / "c" / "compare.csv").read_text()))
    assert row["stopped"].startswith("stopped at trial ") and "within 0.001 rad" in row["stopped"]
    proc = run_cli(
        capsys, "cohort", "--patients", "2", "--out", tmp_path / "h", "--config", cfg,
        "--laws", "norm_optimal", "--iterations", "8", "--workers", "1", "--tol", "0.05",
        "--no-progress",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader(io.StringIO((tmp_path / "h" / "cohort.csv").read_text())))
    assert len(rows) == 2
    for r in rows:
        k = int(r["iterations_to_tol_all"])
        assert r["stopped"] == f"stopped at trial {k}: every joint within 0.05 rad"


@pytest.mark.parametrize("command", ["paper", "compare", "cohort"])
@pytest.mark.parametrize("bad", ["-1", "nan", "11"])
def test_a_bad_tol_is_one_line_exit_2(capsys, tmp_path, command, bad):
    extra = ["--patients", "1"] if command == "cohort" else []
    proc = run_cli(capsys, command, "--out", tmp_path / "o", *extra, "--tol", bad)
    assert_one_line(proc, "--tol: run.tolerance")
    assert not (tmp_path / "o").exists()


class _Bar:
    """Stands in for tqdm: records every update."""

    updates: list = []

    def __init__(self, *_, **kw):
        self.total = kw.get("total")
        _Bar.updates = []

    def update(self, n=1):
        _Bar.updates.append(n)

    def close(self):
        pass


def trials_then_stop(n: int, pause: float = 0.0) -> int:
    """A task that runs ``n`` trials (pausing ``pause`` s before each) and returns ``n``."""
    for _ in range(n):
        time.sleep(pause)
        trial_done()
    return n


def test_the_progress_bar_advances_per_trial_of_each_task(monkeypatch):
    monkeypatch.setattr(runner, "tqdm", _Bar)
    tasks = [
        Task("a", trials_then_stop, (4,), trials=4),
        Task("b", trials_then_stop, (2,), trials=5),
    ]
    outcome = run_tasks(tasks, workers=1, progress=True)
    assert outcome.results == {"a": 4, "b": 2}
    # a: one step per trial; b stopped after 2 of 5 trials: the rest counted when it ended
    assert _Bar.updates == [1, 1, 1, 1, 1, 1, 3]
    assert sum(_Bar.updates) == 9


def test_tasks_without_trials_count_one_step_each(monkeypatch):
    monkeypatch.setattr(runner, "tqdm", _Bar)
    run_tasks([Task("a", trials_then_stop, (3,)), Task("b", int, ())], workers=1, progress=True)
    assert _Bar.updates == [1, 1]


@pytest.mark.dask
@pytest.mark.slow
def test_the_progress_bar_advances_per_trial_on_a_dask_worker(monkeypatch):
    monkeypatch.setattr(runner, "tqdm", _Bar)
    task = Task("slow", trials_then_stop, (6, 0.4), trials=6)
    outcome = run_tasks([task], workers=1, serial=False, progress=True)
    assert outcome.results == {"slow": 6} and outcome.where == "LocalCluster(1)"
    assert sum(_Bar.updates) == 6
    assert len(_Bar.updates) >= 3, _Bar.updates  # events arrived while the task ran


def test_the_learning_loop_announces_each_completed_trial():
    seen = []
    with listening(seen.append):
        run = _paper_run(4, stop_within=TOL)
    assert seen == [1] * run.iterations == [1, 1, 1, 1]
