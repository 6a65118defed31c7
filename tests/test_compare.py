"""exo-ilc compare: scenarios, table columns, and the CLI."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exo_ilc.config.robustness import DEFAULT_SCENARIOS as SCENARIOS
from exo_ilc.config.scenario import load_scenario
from exo_ilc.studies.cases import run_case
from exo_ilc.studies.compare import COMPARE_COLUMNS, compare, compare_csv

EXO_ILC = str(Path(sys.executable).with_name("exo-ilc"))


@pytest.fixture(scope="module")
def short_config():
    s = load_scenario()
    s.config["run"]["duration"] = 1.0
    return s.config


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_runs_and_is_reproducible(scenario, short_config, tmp_path):
    a = run_case("pd_type", scenario, 3, seed=7, config=short_config, workdir=str(tmp_path))
    b = run_case("pd_type", scenario, 3, seed=7, config=short_config, workdir=str(tmp_path))
    assert a.run.iterations == 3
    np.testing.assert_array_equal(a.run.records["max_abs_error"], b.run.records["max_abs_error"])
    nonlinear = ("saturation", "weak_actuators", "mass_mismatch", "length_mismatch")
    nonlinear += ("recovering", "slacking", "stable_weak")  # with a patient (sim/human.py)
    nonlinear += ("combined_mismatch", "mismatch_noise")  # learning the patient
    nonlinear += ("weak_mismatch", "fatigue")  # weak patients
    assert a.plant == ("nonlinear" if scenario in nonlinear else "linearized")


def test_random_scenarios_change_with_the_seed(short_config, tmp_path):
    for scenario in ("noise", "initial_offset", "varying_disturbance"):
        a = run_case("pd_type", scenario, 3, seed=1, config=short_config)
        b = run_case("pd_type", scenario, 3, seed=2, config=short_config)
        assert not np.array_equal(a.run.records["max_abs_error"], b.run.records["max_abs_error"])


def test_weak_actuators_saturate_and_it_is_counted():
    run = run_case("pd_type", "weak_actuators", 2).run
    assert run.saturated_samples.sum() > 0
    full = run_case("pd_type", "saturation", 2).run
    assert full.saturated_samples.sum() == 0  # the URDF limits are far above the motion's needs


def test_initial_offset_sets_an_error_floor(short_config):
    run = run_case("norm_optimal", "initial_offset", 6, config=short_config).run
    # e(0) is the offset itself, which no feedforward can change
    assert run.records["max_abs_error"][-1].max() > 1e-3


def test_compare_table(short_config, tmp_path):
    results = compare(
        ("sgn_pdd2", "norm_optimal"),
        ("nominal",),
        iterations=4,
        workers=1,
        progress=False,
        config=short_config,
        workdir=str(tmp_path),
    )
    rows = list(csv.reader(compare_csv(results, 1e-3).splitlines()))
    assert tuple(rows[0]) == COMPARE_COLUMNS
    assert [r[0] for r in rows[1:]] == ["sgn_pdd2", "norm_optimal"]
    for r in rows[1:]:
        assert r[1] == "nominal" and r[2] == "linearized"
        assert all(c == "never" or 1 <= int(c) <= 4 for c in r[3:6])
        assert r[7] in ("true", "false")
        assert float(r[6]) >= 0 and float(r[8]) > 0


@pytest.mark.slow
def test_compare_cli_rejects_unknown_names(tmp_path):
    proc = subprocess.run(
        [EXO_ILC, "compare", "--out", str(tmp_path), "--laws", "sgn_pdd2,magic"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert (
        proc.returncode == 2
        and "magic" in proc.stderr
        and len(proc.stderr.strip().splitlines()) == 1
    )


def test_run_case_writes_nothing_into_the_current_folder(short_config, tmp_path, monkeypatch):
    """run_case(workdir=None) writes no ./{scenario}_{law}/ into the current folder."""
    monkeypatch.chdir(tmp_path)
    run_case("pd_type", "mass_mismatch", 1, config=short_config)
    assert list(tmp_path.iterdir()) == []


def test_run_case_leaves_the_callers_config_alone(short_config):
    """run_case leaves the caller's config (its plants, iterations, overrides) as it was."""
    import copy

    before = copy.deepcopy(short_config)
    run_case("pd_type", "weak_actuators", 1, config=short_config)
    run_case("pd_type", "noise", 1, config=short_config)
    assert short_config == before


def test_run_case_honours_with_disturbance(short_config):
    """run_case honours nonlinear.with_disturbance = false: the run differs without eta."""
    import copy

    quiet = copy.deepcopy(short_config)
    quiet["nonlinear"]["with_disturbance"] = False
    a = run_case("pd_type", "mass_mismatch", 1, config=short_config).run
    b = run_case("pd_type", "mass_mismatch", 1, config=quiet).run
    assert not np.allclose(a.records["max_abs_error"], b.records["max_abs_error"], rtol=1e-3)


def test_a_law_that_needs_the_arm_is_not_run_on_the_linearized_plant(short_config):
    """newton_ilc needs the patient model only the nonlinear plant supplies: on a linearized
    scenario compare records why it did not run instead of failing the whole command."""
    r = run_case("newton_ilc", "nominal", 3, config=short_config)
    assert r.run.iterations == 0 and "patient_model" in r.run.stopped
    row = list(csv.reader(compare_csv([r], 1e-3).splitlines()))[1]
    assert row[-1].startswith("not run") and row[3:6] == ["never"] * 3


def test_compare_rows_say_why_a_run_stopped():
    """The table's last column says why a run stopped (empty for a run that did not)."""
    config = load_scenario().config
    config["run"]["duration"] = 1.0
    config["safety"]["max_abs_q"] = 2.0
    results = compare(
        ("pd_type", "sgn_pdd2_open_loop"), ("nominal",), 2, workers=1, progress=False, config=config
    )
    rows = list(csv.DictReader(compare_csv(results, 1e-3).splitlines()))
    assert COMPARE_COLUMNS[-1] == "stopped" and COMPARE_COLUMNS[:9] == (
        "law",
        "scenario",
        "plant",
        "iterations_to_tol_j1",
        "iterations_to_tol_j2",
        "iterations_to_tol_j3",
        "final_max_abs_error",
        "monotonic",
        "peak_abs_input",
    )
    assert rows[0]["law"] == "pd_type" and rows[0]["stopped"] == ""
    assert rows[1]["stopped"].startswith("iteration 1:") and "bound" in rows[1]["stopped"]


def test_compare_iterations_csv(tmp_path):
    """compare_iterations.csv: one row per law, scenario, iteration and joint."""
    from exo_ilc.studies.compare import ITERATION_COLUMNS, compare_iterations_csv

    config = load_scenario().config
    config["run"]["duration"] = 0.5
    res = compare(
        ("pd_type", "sgn_pdd2"),
        ("nominal", "fatigue"),
        iterations=2,
        workers=1,
        progress=False,
        config=config,
    )
    rows = list(csv.reader(compare_iterations_csv(res).splitlines()))
    assert (
        rows[0]
        == list(ITERATION_COLUMNS)
        == [
            "law",
            "scenario",
            "plant",
            "iteration",
            "joint",
            "max_abs_error",
            "peak_abs_input",
            "peak_abs_feedforward",
            "saturated_samples",
        ]
    )
    assert len(rows) == 1 + 2 * 2 * 2 * 3
    r0 = res[0].run.records
    first = rows[1]
    assert first[:5] == [res[0].law, res[0].scenario, res[0].plant, "1", "1"]
    assert float(first[7]) == r0["peak_abs_feedforward"][0, 0]
    # trial 1 of pd_type runs without feedforward (u_ff = 0) but with feedback (u != 0)
    trial1 = [r for r in rows[1:] if r[0] == "pd_type" and r[3] == "1"]
    assert all(float(r[7]) == 0.0 and float(r[6]) > 0 for r in trial1)
    trial2 = [r for r in rows[1:] if r[0] == "pd_type" and r[3] == "2"]
    assert all(float(r[7]) > 0 for r in trial2)
    fat = [r for r in rows[1:] if r[1] == "fatigue"]
    assert any(int(r[8]) > 0 for r in fat) and all(r[2] == "nonlinear" for r in fat)
