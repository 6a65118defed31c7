"""End to end: the exoskeleton is a separate process that talks to the session through files.

The "exoskeleton" (this file run as a script) is the paper's nonlinear arm with segment
masses +20 % and eta of eq. (19) (``exo_ilc.studies.paper.build_arms`` / ``build_plant`` of
the paper scenario), computed torque from the nominal model plus PD inside. For every trial it
reads ``DIR/next_feedforward.csv`` and ``DIR/reference.csv``, runs the trial, writes the trial
CSV (t, q, qd, qdd, tau) and calls ``exo-ilc session add`` (the console script for the
first trial, :func:`exo_ilc.cli.main` in its own process for the others). The test compares the session's errors
per trial with an in-process :func:`~exo_ilc.sim.learning.run_learning` of the same law on the
same plant. Reference: the paper's (quintic, T = 5 s, dt = 1 ms), 5 trials: the goal "every
joint within 1e-3 rad by trial 5" is stated for that scenario.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.support.sessions import EXO_ILC, Q_FINAL, add_trial, env, run_exoskeleton

TRIALS = 5
TOLERANCE = 1e-3


def _load_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def exoskeleton(session: Path, work: Path, trials: int) -> None:
    """The exoskeleton's side: run the next feedforward, log the trial, hand it over."""
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.io import atomic_write_bytes, csv_bytes
    from exo_ilc.reference import Reference
    from exo_ilc.sim.setup import build_arms, build_plant

    scenario = load_scenario()  # the paper's: patient masses x 1.2, eta on, Kp/Kv of eq. 20
    plant = build_plant(scenario, "nonlinear", build_arms(scenario, work / "arms"))
    header, d = _load_csv(session / "reference.csv")
    assert header[:4] == ["t", "q1", "q2", "q3"]
    ref = Reference(d[:, 0], d[:, 1:4], d[:, 4:7], d[:, 7:10])
    feedback = scenario.feedback()
    for k in range(1, trials + 1):
        header, ff = _load_csv(session / "next_feedforward.csv")
        assert header == ["t", "u_ff1", "u_ff2", "u_ff3", "tau_ff1", "tau_ff2", "tau_ff3"]
        assert np.array_equal(ff[:, 0], ref.t)
        result = plant.run_trial(ff[:, 1:4], ref, feedback)
        data = result.data
        cols = ["t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "qdd1", "qdd2", "qdd3"]
        cols += ["tau1", "tau2", "tau3"]
        trial = work / f"trial_{k:02d}.csv"
        table = np.column_stack([data.t, data.q, data.qd, data.qdd, result.torque])
        atomic_write_bytes(trial, csv_bytes(cols, table))
        add_trial(session, trial, as_process=k == 1)


@pytest.fixture(scope="module")
def e2e(tmp_path_factory):
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.io import csv_bytes
    from exo_ilc.reference import Reference
    from exo_ilc.sim.learning import run_learning
    from exo_ilc.sim.providers import law_providers
    from exo_ilc.sim.setup import build_arms, build_plant
    from exo_ilc.sim.setup import scenario_law as build_law

    work = tmp_path_factory.mktemp("e2e")
    ref = Reference.quintic(Q_FINAL, 5.0, 1e-3)
    (work / "reference.csv").write_bytes(
        csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([ref.t, ref.q]))
    )
    session = work / "session"
    subprocess.run(
        [EXO_ILC, "session", "new", str(session), "--reference", str(work / "reference.csv")],
        check=True,
        env=env(),
        capture_output=True,
    )
    doc, log = run_exoskeleton(__file__, session, work, TRIALS)
    # the same law on the same plant, in this process, on the session's reference
    scenario = load_scenario()
    plant = build_plant(scenario, "nonlinear", build_arms(scenario, work / "arms_in_process"))
    _, d = _load_csv(session / "reference.csv")
    sref = Reference(d[:, 0], d[:, 1:4], d[:, 4:7], d[:, 7:10])
    providers = law_providers(plant, sref)  # the learned laws' patient model
    law, feedback = build_law(scenario, doc["law"], providers=providers)  # the session's law
    run = run_learning(plant, law, feedback, sref, TRIALS)
    return doc, run, log


@pytest.mark.slow
def test_session_errors_equal_an_in_process_run(e2e):
    doc, run, log = e2e
    from exo_ilc.session import DEFAULT_LAW

    assert doc["law"] == DEFAULT_LAW
    assert [t["trial"] for t in doc["trials"]] == list(range(1, TRIALS + 1))
    assert all(t["accepted"] for t in doc["trials"]), log
    session_err = np.array([t["max_abs_error"] for t in doc["trials"]])
    np.testing.assert_allclose(session_err, run.records["max_abs_error"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        [t["rms_error"] for t in doc["trials"]], run.records["rms_error"], rtol=0, atol=1e-9
    )
    # learning happened: the worst joint's error fell by more than 10x over 5 trials
    assert session_err[-1].max() < 0.1 * session_err[0].max()
    diff = np.abs(session_err - run.records["max_abs_error"]).max()
    print(f"session max |e| per trial (rad), {diff:.1e} from the in-process run:")
    print(np.array2string(session_err, precision=3))


@pytest.mark.slow
def test_every_joint_within_tolerance_by_trial_5(e2e):
    doc, _, _ = e2e
    err = np.array([t["max_abs_error"] for t in doc["trials"]])
    assert np.all(err[TRIALS - 1] <= TOLERANCE), err[TRIALS - 1]


if __name__ == "__main__":  # the exoskeleton process
    exoskeleton(Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]))
