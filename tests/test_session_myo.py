"""End to end on the musculoskeletal patient: the MyoArm talks to a session through files only.

The "exoskeleton" (this file run as a script) is MyoSuite's MyoArm coupled to the exoskeleton's
q1, q2, q3 (:class:`~exo_ilc.sim.musculoskeletal.MusculoskeletalPlant`, built by
``build_plant`` on the ``myo_passive`` robustness scenario, shortened to a 0.5 s reach at
dt = 4 ms). For every trial it reads ``DIR/reference.csv`` and ``DIR/next_feedforward.csv``,
runs the trial, writes the trial CSV (t, q, qd, qdd, tau) and calls ``exo-ilc session add``
(the console script for the first trial, :func:`exo_ilc.cli.main` in its process after).
The session is made by ``exo-ilc session new`` with a config of the myo scenarios' gains
(Kp = 2500, Kv = 100) and ``newton_ilc``. Three trials: every one is accepted, the worst
joint's error falls, and every feedforward the session wrote is within the effort limits.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from tests.support.sessions import EXO_ILC, add_trial, env, run_exoskeleton

#: MyoSuite's arm (MuJoCo) in every test here.
pytestmark = pytest.mark.myo

TRIALS = 3
DURATION, DT = 0.5, 0.004
CONFIG = """\
[feedback]
kp = 2500.0
kv = 100.0

[law]
type = "newton_ilc"
params = { r = 1e-7 }

[patient_model]
secant_pairs = 3
"""
TRIAL_COLUMNS = ["t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "qdd1", "qdd2", "qdd3"]
TRIAL_COLUMNS += ["tau1", "tau2", "tau3"]


def _scenario():
    from exo_ilc.config.robustness import case_scenario
    from exo_ilc.config.scenario import load_scenario

    myo = case_scenario(load_scenario(), "myo_passive")
    return myo.overridden({"run": {"duration": DURATION, "dt": DT}}, "test_session_myo")


def _load_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def exoskeleton(session: Path, work: Path, trials: int) -> None:
    """The exoskeleton's side: run the next feedforward on the MyoArm, log it, hand it over."""
    from exo_ilc.io import atomic_write_bytes, csv_bytes
    from exo_ilc.reference import Reference
    from exo_ilc.sim.setup import build_arms, build_plant

    scenario = _scenario()
    plant = build_plant(scenario, "musculoskeletal", build_arms(scenario, work / "arms"))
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
        table = np.column_stack([data.t, data.q, data.qd, data.qdd, result.torque])
        trial = work / f"trial_{k:02d}.csv"
        atomic_write_bytes(trial, csv_bytes(TRIAL_COLUMNS, table))
        add_trial(session, trial, as_process=k == 1)


@pytest.fixture(scope="module")
def myo_session(tmp_path_factory):
    from exo_ilc.io import csv_bytes

    work = tmp_path_factory.mktemp("myo")
    ref = _scenario().reference()
    (work / "reference.csv").write_bytes(
        csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([ref.t, ref.q]))
    )
    (work / "myo.toml").write_text(CONFIG)
    session = work / "session"
    new = [EXO_ILC, "session", "new", str(session), "--reference", str(work / "reference.csv")]
    new += ["--config", str(work / "myo.toml")]
    subprocess.run(new, check=True, env=env(), capture_output=True)
    doc, log = run_exoskeleton(__file__, session, work, TRIALS)
    return session, doc, log


def test_every_trial_is_accepted_and_the_error_falls(myo_session):
    _, doc, log = myo_session
    assert doc["law"] == "newton_ilc"
    assert [t["trial"] for t in doc["trials"]] == list(range(1, TRIALS + 1))
    assert all(t["accepted"] for t in doc["trials"]), log
    err = np.array([t["max_abs_error"] for t in doc["trials"]])
    assert np.all(np.isfinite(err))
    assert err[-1].max() < err[0].max(), err
    print("MyoArm session max |e| per trial (rad):")
    print(np.array2string(err, precision=4))


def test_every_feedforward_is_within_the_effort_limits(myo_session):
    session, _, _ = myo_session
    effort = np.asarray(json.loads((session / "session.json").read_text())["effort_limit"])
    written = sorted((session / "feedforward").glob("ff_*.csv"))
    assert len(written) == TRIALS + 1  # the first one and one per trial
    for path in written:
        header, ff = _load_csv(path)
        assert header[4:] == ["tau_ff1", "tau_ff2", "tau_ff3"], path.name
        peak = np.abs(ff[:, 4:7]).max(axis=0)
        assert np.all(np.isfinite(peak)) and np.all(peak <= effort), (path.name, peak, effort)


if __name__ == "__main__":  # the exoskeleton process
    exoskeleton(Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]))
