"""Virtual patients and cohorts: the draws, the true arm, the CSV on serial and local clusters.

Cohorts here are tiny (a 1 s reference at 5 ms, a few trials) so that a whole run is a few
seconds; the real Dask clusters bind to 127.0.0.1 only.
"""

from __future__ import annotations

import csv
import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exo_ilc.config.scenario import load_scenario
from exo_ilc.control.registry import LAWS as REGISTERED
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.parallel.runner import run_tasks
from exo_ilc.sim.patients import NHANES_2015_2018, Population, VirtualPatient, draw_patients
from exo_ilc.sim.setup import build_arms
from exo_ilc.studies.cohort import (
    CSV_HEAD,
    CohortSettings,
    cohort_csv,
    cohort_tasks,
    gain_mismatch,
    patient_scenario,
    percentile_table,
    read_cohort_csv,
    run_cohort,
    run_patient_law,
    torque_mismatch,
)

SRC = Path(__file__).resolve().parents[1] / "src"
EXO = Path(sys.executable).with_name("exo-ilc")
LAWS = ("pd_type", "norm_optimal")
# The Pinocchio engine: 200-sample trials cost it little, and the worker processes need no
# compilation (or numba cache) for it.
SHORT = '[run]\nduration = 1.0\ndt = 0.005\n[nonlinear]\nengine = "pinocchio"\n'


def short_config(tmp_path) -> tuple[Path, dict]:
    """A 1 s, 5 ms scenario file (200 samples per trial) and its configuration."""
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path, load_scenario(path).config


def run_cli(*args, timeout=120):
    env = {"PYTHONPATH": str(SRC), "PATH": str(EXO.parent)}
    return subprocess.run(
        [str(EXO), *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env
    )


# --------------------------------------------------------------------------- patients
def test_patient_i_does_not_depend_on_cohort_size_or_start():
    small, large = draw_patients(4, seed=7), draw_patients(40, seed=7)
    assert small == large[:4]
    assert draw_patients(40, seed=7, start=30) == large[30:]
    assert draw_patients(4, seed=8) != small
    # the stream is SeedSequence(seed).spawn(n)[i]: the same numbers from a fresh generator
    rng = np.random.default_rng(np.random.SeedSequence(7).spawn(40)[3])
    assert (rng.random() < 0.5) == (large[3].sex == "male")


def test_population_statistics_match_the_stated_distributions():
    pop = Population()
    patients = draw_patients(4000, seed=1, population=pop)
    male = [p for p in patients if p.sex == "male"]
    female = [p for p in patients if p.sex == "female"]
    assert abs(len(male) / 4000 - 0.5) < 3 * math.sqrt(0.25 / 4000)
    for group, stats in ((male, NHANES_2015_2018["male"]), (female, NHANES_2015_2018["female"])):
        h = np.array([p.height for p in group])
        m = np.array([p.body_mass for p in group])
        assert abs(h.mean() - stats.height_mean) < 4 * stats.height_sd / math.sqrt(h.size)
        assert abs(h.std() / stats.height_sd - 1) < 0.08
        # log-normal mass: mean and CV as stated (clipping at 40 / 200 kg moves them little)
        assert abs(m.mean() / stats.mass_mean - 1) < 0.03
        assert abs(m.std() / m.mean() / stats.mass_cv - 1) < 0.12
        r = np.corrcoef(h, np.log(m))[0, 1]
        assert abs(r - pop.height_mass_correlation) < 0.08
    f = np.array([p.mass_factor for p in patients])
    assert np.allclose(f.mean(axis=0), 1.0, atol=0.01)
    assert np.allclose(f.std(axis=0), pop.segment_mass_cv, rtol=0.1)
    shift = np.array([p.com_shift for p in patients])
    assert np.allclose(shift.std(axis=0), pop.com_shift_sd, rtol=0.1)
    assert all(p.strength is None and p.effort_limit is None for p in patients)


def test_strength_is_optional_and_leaves_the_other_draws_alone():
    plain = draw_patients(5, seed=3)
    strong = draw_patients(5, seed=3, population=Population(strength_cv=0.2))
    for a, b in zip(plain, strong, strict=True):
        assert (a.body_mass, a.height, a.mass_factor) == (b.body_mass, b.height, b.mass_factor)
        assert b.effort_limit == pytest.approx([b.strength * x for x in (40.0, 40.0, 30.0)])


def test_true_arm_is_the_nominal_one_with_the_patient_deviations():
    p = draw_patients(3, seed=2)[2]
    assert pickle.loads(pickle.dumps(p)) == p
    nom, true = p.nominal_parameters(), p.true_parameters()
    for i, (sn, st) in enumerate(
        ((nom.upper_arm, true.upper_arm), (nom.forearm_hand, true.forearm_hand))
    ):
        assert st.mass == pytest.approx(sn.mass * p.mass_factor[i], rel=1e-12)
        assert st.length == pytest.approx(sn.length * p.length_factor[i], rel=1e-12)
        # the frustum keeps its shape ratio, so its own mass centre scales with the length
        expected = sn.com * p.length_factor[i] + p.com_shift[i] * st.length
        assert st.com == pytest.approx(expected, rel=1e-12)


def test_patient_scenario_builds_the_true_arm_in_pinocchio(tmp_path):
    _, config = short_config(tmp_path)
    p = draw_patients(2, seed=5)[1]
    scenario = patient_scenario(CohortSettings(config, 3), p)
    arms = build_arms(scenario, tmp_path / "arms")
    true = p.true_parameters()
    masses = [float(i.mass) for i in arms.patient.model.inertias[1:]]
    assert masses == pytest.approx([0.0, true.upper_arm.mass, true.forearm_hand.mass], rel=1e-9)
    nominal = p.nominal_parameters()
    masses = [float(i.mass) for i in arms.nominal.model.inertias[1:]]
    assert masses == pytest.approx(
        [0.0, nominal.upper_arm.mass, nominal.forearm_hand.mass], rel=1e-9
    )


def test_mismatches_of_a_uniformly_heavier_arm(tmp_path):
    # density x 1.2 on both segments: masses and inertias x 1.2, so tau_true = 1.2 tau_nom,
    # ||tau_nom - tau_true|| / ||tau_true|| = 0.2 / 1.2, and A_true^-1 A_nom = I / 1.2
    _, config = short_config(tmp_path)
    base = draw_patients(1, seed=0)[0]
    for factor, expected in ((1.0, 0.0), (1.2, 0.2 / 1.2)):
        p = VirtualPatient(0, base.sex, base.body_mass, base.height, (factor,) * 2, (1, 1), (0, 0))
        scenario = patient_scenario(CohortSettings(config, 3), p)
        arms = build_arms(scenario, tmp_path / f"arms{factor}")
        ref = scenario.reference()
        assert torque_mismatch(arms, ref) == pytest.approx(expected, abs=1e-12)
        assert gain_mismatch(arms, ref, stride=1) == pytest.approx(expected, abs=1e-12)


def test_gain_mismatch_of_a_patient_against_the_mass_matrices(tmp_path):
    from exo_ilc.dynamics.rigid_body import mass_matrix

    _, config = short_config(tmp_path)
    p = draw_patients(4, seed=0)[3]
    scenario = patient_scenario(CohortSettings(config, 3), p)
    arms = build_arms(scenario, tmp_path / "arms")
    ref = scenario.reference()
    dn, dt = arms.nominal.workspace(), arms.patient.workspace()
    worst = max(
        np.linalg.norm(
            np.linalg.inv(mass_matrix(arms.patient, dt, q)) @ mass_matrix(arms.nominal, dn, q)
            - np.eye(3),
            2,
        )
        for q in ref.q[::7]
    )
    assert gain_mismatch(arms, ref, stride=7) == pytest.approx(worst, rel=1e-10)
    assert worst > 0.05  # a patient whose segments deviate in different directions


def test_row_of_one_task_against_its_learning_run(tmp_path):
    _, config = short_config(tmp_path)
    p = draw_patients(1, seed=0)[0]
    out = run_patient_law(p, "norm_optimal", CohortSettings(config, 4))
    row = out["row"]
    assert list(row)[: len(CSV_HEAD)] == list(CSV_HEAD)
    assert (row["patient"], row["law"], row["sex"], row["body_mass"]) == (
        0,
        "norm_optimal",
        p.sex,
        p.body_mass,
    )
    firsts = [row[f"iterations_to_tol_j{j}"] for j in (1, 2, 3)]
    if all(f != "never" for f in firsts):
        assert row["iterations_to_tol_all"] >= max(firsts)
    assert row["peak_abs_torque"] > 0 and row["saturated_samples"] == 0


@pytest.mark.parametrize("law", sorted(REGISTERED))
def test_every_law_runs_as_a_cohort_task(tmp_path, law):
    """The cohort's recording plant did not pass use_controller on: adaptive CT stopped."""
    _, config = short_config(tmp_path)
    out = run_patient_law(draw_patients(1, seed=0)[0], law, CohortSettings(config, 3))
    assert out["trials"] == 3 and out["row"]["stopped"] == ""


# --------------------------------------------------------------------------- cohorts
@pytest.fixture(scope="module")
def serial_cohort(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("serial")
    path, config = short_config(tmp)
    result = run_cohort(
        tmp / "out", 3, LAWS, iterations=4, seed=11, workers=1, progress=False, config=config
    )
    return config, result


def test_serial_cohort_csv(serial_cohort):
    config, result = serial_cohort
    assert result.complete and result.run.computed == 6 and result.run.where == "serial"
    with open(result.csv_path) as fh:
        header = next(csv.reader(fh))
    assert tuple(header[: len(CSV_HEAD)]) == CSV_HEAD
    rows = read_cohort_csv(result.csv_path)
    assert [(r["patient"], r["law"]) for r in rows] == [(i, law) for i in range(3) for law in LAWS]
    patients = draw_patients(3, seed=11)
    assert [r["body_mass"] for r in rows[::2]] == [p.body_mass for p in patients]
    table = percentile_table(rows, LAWS)
    assert table.count("\n") == 2 + len(LAWS)


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.dask
@pytest.mark.slow
def test_local_cluster_gives_the_serial_csv(serial_cohort, tmp_path, workers):
    config, serial = serial_cohort
    kw = dict(iterations=4, seed=11, workers=workers, progress=False, config=config)
    result = run_cohort(tmp_path, 3, LAWS, serial=False, **kw)
    assert result.run.where == f"LocalCluster({workers})"
    assert result.csv_path.read_bytes() == serial.csv_path.read_bytes()


def test_resume_computes_only_the_missing_tasks(serial_cohort, tmp_path):
    config, serial = serial_cohort
    kw = dict(iterations=4, seed=11, workers=1, progress=False, config=config)
    first = run_cohort(tmp_path, 2, LAWS, **kw)  # the first two patients only
    assert first.run.computed == 4
    again = run_cohort(tmp_path, 3, LAWS, resume=True, **kw)
    assert (again.skipped, again.run.computed) == (4, 2)
    assert again.csv_path.read_bytes() == serial.csv_path.read_bytes()
    fresh = run_cohort(tmp_path, 3, LAWS, **kw)  # no --resume: everything anew
    assert (fresh.skipped, fresh.run.computed) == (0, 6)


def test_a_failing_task_is_reported_and_the_others_go_on(tmp_path):
    _, config = short_config(tmp_path)
    good = draw_patients(1, seed=0)[0]
    bad = VirtualPatient(1, "male", 400.0, 1.8, (1, 1), (1, 1), (0, 0))  # 400 kg: not a body mass
    settings = CohortSettings(config, 2)
    outcome = run_tasks(cohort_tasks([good, bad], ["pd_type"], settings), workers=1)
    assert list(outcome.results) == ["p000000_pd_type"]
    [failure] = outcome.failures
    assert failure.label == "patient 1, law pd_type"
    assert failure.error.startswith("ExoIlcInputError: body mass")


@pytest.mark.slow
def test_cli_error_is_one_line(tmp_path):
    bad = run_cli("cohort", "--patients", 2, "--out", tmp_path / "x", "--laws", "nope")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "nope" in bad.stderr


def test_resume_with_other_settings_is_refused(serial_cohort):
    config, serial = serial_cohort
    out = serial.csv_path.parent  # written with seed 11
    with pytest.raises(ExoIlcInputError, match=r"--resume: .* \(seed\)"):
        run_cohort(out, 3, LAWS, iterations=4, seed=12, workers=1, resume=True, config=config)
    assert serial.csv_path.read_bytes() == cohort_csv(serial.rows).encode()  # untouched


def _tree(folder):
    return {
        str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None
        for p in folder.rglob("*")
    }


@pytest.mark.parametrize(
    "files",
    [
        {"tasks/my_notes.json": b'{"mine": 1}', "cohort.md": b"my own notes"},
        {"session.json": b"{}", "trials/a.csv": b"t,q1\n"},  # a session folder, say
    ],
)
def test_a_folder_that_holds_no_cohort_is_refused_and_left_alone(tmp_path, files):
    out = tmp_path / "mine"
    for name, data in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    before = _tree(out)
    _, config = short_config(tmp_path)
    with pytest.raises(ExoIlcInputError, match=r"--out .*holds no cohort"):
        run_cohort(out, 1, ["pd_type"], iterations=2, workers=1, progress=False, config=config)
    assert _tree(out) == before


@pytest.mark.parametrize("text", ["{not json", '["a list"]', '{"config": 1}', "\xff"])
def test_a_garbled_manifest_is_one_line(tmp_path, text):
    out = tmp_path / "c"
    out.mkdir()
    (out / "cohort.json").write_text(text, encoding="latin-1")
    _, config = short_config(tmp_path)
    with pytest.raises(ExoIlcInputError, match=r"cohort.json: not a cohort manifest"):
        run_cohort(out, 1, ["pd_type"], workers=1, progress=False, resume=True, config=config)
    assert (out / "cohort.json").read_text(encoding="latin-1") == text


def test_a_law_named_twice_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ExoIlcInputError, match="--laws: law 'pd_type' is named twice"):
        run_cohort(tmp_path / "c", 1, ["pd_type", "pd_type"], progress=False)
    assert not (tmp_path / "c").exists()


def test_a_stored_task_edited_into_another_shape_is_computed_again(tmp_path):
    _, config = short_config(tmp_path)
    kw = dict(iterations=2, seed=3, workers=1, progress=False, config=config)
    first = run_cohort(tmp_path / "c", 2, ["pd_type"], **kw)
    damaged = sorted((tmp_path / "c" / "tasks").glob("*.json"))[0]
    damaged.write_text('{"row": "a string", "seconds": "x"}')
    again = run_cohort(tmp_path / "c", 2, ["pd_type"], resume=True, **kw)
    assert (again.skipped, again.run.computed) == (1, 1)
    assert again.csv_path.read_bytes() == first.csv_path.read_bytes()
