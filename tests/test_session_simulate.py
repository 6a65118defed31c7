"""``exo-ilc session simulate`` and ``export``: a simulated exoskeleton through the session's files.

A session made by ``exo-ilc session new`` on a short quintic reference (1 s at 5 ms); the
simulated exoskeleton runs as its own ``exo-ilc`` process. Its errors per trial must equal an
in-process ``run_learning`` of the session's law on the same plant (the paper's patient:
masses +20 %, eta of eq. 19), which checks that it reads the feedforward the session wrote
and logs what the plant did. ``export`` must give OpenSim tables that OpenSim reads.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from tests.support.sessions import EXO_ILC, env

TRIALS = 3
Q_FINAL = [0.6, 0.4, 0.5]


def _run(*args, check=True):
    run = subprocess.run([EXO_ILC, *map(str, args)], env=env(), capture_output=True, text=True)
    if check:
        assert run.returncode == 0, run.stderr[-3000:]
    return run


def _new_session(work: Path, name: str, config: str | None = None) -> Path:
    from exo_ilc.io import csv_bytes
    from exo_ilc.reference import Reference

    ref = Reference.quintic(Q_FINAL, 1.0, 5e-3)
    (work / "reference.csv").write_bytes(
        csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([ref.t, ref.q]))
    )
    extra = []
    if config:
        (work / f"{name}.toml").write_text(config)
        extra = ["--config", work / f"{name}.toml"]
    _run("session", "new", work / name, "--reference", work / "reference.csv", *extra)
    return work / name


def _status(session: Path) -> dict:
    return json.loads(_run("session", "status", session, "--json", "--no-figure").stdout)


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    work = tmp_path_factory.mktemp("simulate")
    session = _new_session(work, "session")
    log = _run("session", "simulate", session, "--trials", TRIALS).stdout
    return work, session, _status(session), log


@pytest.mark.slow
def test_the_simulated_trials_equal_an_in_process_run(simulated):
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.session.session import Session
    from exo_ilc.sim.learning import run_learning
    from exo_ilc.sim.providers import law_providers
    from exo_ilc.sim.setup import ScenarioArms, build_plant, scenario_law

    work, session, doc, log = simulated
    assert [t["trial"] for t in doc["trials"]] == list(range(1, TRIALS + 1)), log
    assert (work / "session-inbox" / "trial_003.csv.done").exists()
    s = Session.open(session)
    scenario = load_scenario()  # the paper's: masses x 1.2, eta on
    arms = ScenarioArms(s.model, s.model.with_scaled_masses(1.2))
    plant = build_plant(scenario, "nonlinear", arms)
    law, feedback = scenario_law(scenario, doc["law"], providers=law_providers(plant, s.reference))
    run = run_learning(plant, law, feedback, s.reference, TRIALS)
    err = np.array([t["max_abs_error"] for t in doc["trials"]])
    np.testing.assert_allclose(err, run.records["max_abs_error"], rtol=0, atol=1e-9)
    assert err[-1].max() < 0.2 * err[0].max()  # it learned
    print("max |e| per trial (rad):", np.array2string(err, precision=3))


@pytest.mark.slow
def test_a_push_and_encoder_noise_in_one_trial(simulated, tmp_path):
    from exo_ilc.session.simulate import simulate

    work, _, doc, _ = simulated
    session = _new_session(tmp_path, "pushed")
    lines = []
    simulate(session, 2, push=2, noise=1e-4, seed=3, log=lines.append)
    assert "(the patient pushes)" in lines[-1]
    header = (tmp_path / "pushed-inbox" / "trial_002.csv").read_text().splitlines()[0]
    assert header == "t,q1,q2,q3,tau1,tau2,tau3"  # an encoder: q only, the session derives qd
    pushed = _status(session)["trials"]
    # trial 1 is the same trial up to the noise; trial 2 the push made worse
    np.testing.assert_allclose(
        pushed[0]["max_abs_error"], doc["trials"][0]["max_abs_error"], atol=5e-4
    )
    assert pushed[1]["max_abs_error"][1] > 2 * doc["trials"][1]["max_abs_error"][1]  # joint 2


@pytest.mark.slow
def test_inbox_only_waits_for_a_watching_server(simulated, tmp_path):
    session = _new_session(tmp_path, "watched")
    inbox = tmp_path / "lab-inbox"
    inbox.mkdir()
    watch = subprocess.Popen(
        [EXO_ILC, "session", "watch", str(session), "--inbox", str(inbox), "--interval", "0.2"],
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        run = _run(
            "session",
            "simulate",
            session,
            "--trials",
            1,
            "--inbox",
            inbox,
            "--inbox-only",
            "--timeout",
            120,
        )
    finally:
        watch.terminate()
        watch.communicate(timeout=60)
    assert "recorded by the session's server" in run.stdout
    assert [t["trial"] for t in _status(session)["trials"]] == [1]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--mismatch", "recovering"], "--mismatch: 'recovering' is not a rigid patient"),
        (["--patient", "myo", "--mismatch", "mass_mismatch"], "is not a myo patient"),
    ],
)
@pytest.mark.slow
def test_bad_options_are_one_line_and_write_nothing(simulated, args, message):
    work, session, _, _ = simulated
    before = sorted(p.name for p in (work / "session-inbox").iterdir())
    run = _run("session", "simulate", session, "--trials", 1, *args, check=False)
    assert run.returncode == 2 and message in run.stderr and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in (work / "session-inbox").iterdir()) == before


@pytest.mark.slow
def test_not_a_session(tmp_path):
    run = _run("session", "simulate", tmp_path / "none", "--trials", 1, check=False)
    assert run.returncode == 2 and "not a session" in run.stderr
    assert not (tmp_path / "none-inbox").exists()


@pytest.mark.slow
def test_export_writes_sto_tables_that_opensim_reads(simulated, tmp_path):
    from exo_ilc.io import read_opensim
    from exo_ilc.session.session import Session

    _, session, doc, _ = simulated
    out = tmp_path / "sto"
    _run("session", "export", session, "--sto", out)
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        ["reference.sto"]
        + [f"trial_{k:03d}.sto" for k in range(1, TRIALS + 1)]
        + [f"feedforward_{k:03d}.sto" for k in range(TRIALS + 1)]
    )
    s = Session.open(session)
    joints = list(s.joints)
    table, in_degrees = read_opensim(out / "reference.sto")  # exo-ilc's own reader
    assert in_degrees and list(table.columns) == ["t", *joints]
    np.testing.assert_array_equal(
        np.radians(table.data[:, 1:]), np.radians(np.degrees(s.reference.q))
    )
    osim = pytest.importorskip("opensim")
    trial = osim.TimeSeriesTable(str(out / "trial_002.sto"))
    assert list(trial.getColumnLabels()) == joints
    assert trial.getTableMetaDataAsString("inDegrees") == "yes"
    raw = np.loadtxt(session.parent / "session-inbox" / "trial_002.csv", delimiter=",", skiprows=1)
    got = np.array([trial.getRowAtIndex(i).to_numpy() for i in range(trial.getNumRows())])
    np.testing.assert_allclose(got, np.degrees(raw[:, 1:4]), rtol=1e-15)
    np.testing.assert_allclose(np.array(trial.getIndependentColumn()), raw[:, 0], rtol=0)
    ff = osim.TimeSeriesTable(str(out / f"feedforward_{TRIALS:03d}.sto"))
    assert list(ff.getColumnLabels()) == [f"{j}_u_ff" for j in joints] + [
        f"{j}_moment" for j in joints
    ]
    assert ff.getTableMetaDataAsString("inDegrees") == "no"
    want = s.next_feedforward()
    got = np.array([ff.getRowAtIndex(i).to_numpy() for i in range(ff.getNumRows())])
    np.testing.assert_array_equal(got, np.column_stack([want.u_ff, want.tau_ff]))


MYO_CONFIG = """\
[feedback]
kp = 2500.0
kv = 100.0

[law]
type = "newton_ilc"
params = { r = 1e-7 }
"""


@pytest.mark.myo
def test_a_myoarm_trial(tmp_path):
    pytest.importorskip("myosuite")
    session = _new_session(tmp_path, "myo", MYO_CONFIG)
    t0 = time.monotonic()
    _run("session", "simulate", session, "--trials", 1, "--patient", "myo")
    trials = _status(session)["trials"]
    assert len(trials) == 1 and trials[0]["accepted"]
    assert max(trials[0]["max_abs_error"]) < 0.2
    print(f"one 1 s MyoArm trial in {time.monotonic() - t0:.0f} s:", trials[0]["max_abs_error"])
