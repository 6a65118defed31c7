"""A session on its own (session/safety.py): a push is kept out, proposals are checked as motions."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from exo_ilc.cli import main
from tests.support.sessions import EXO_ILC, env

TRIALS = 5
TOL = 1e-3


def _run(*args, check=True):
    """``exo-ilc ARGS`` as a process of its own."""
    run = subprocess.run([EXO_ILC, *map(str, args)], env=env(), capture_output=True, text=True)
    if check:
        assert run.returncode == 0, run.stderr[-3000:]
    return run


def _here(*args) -> str:
    """``exo-ilc ARGS`` in this process (no interpreter start-up): its stdout."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    assert code == 0, err.getvalue()[-3000:]
    return out.getvalue()


def _session(work: Path, name: str) -> Path:
    from exo_ilc.io import csv_bytes
    from exo_ilc.reference import Reference

    ref = Reference.quintic([0.6, 0.8, 1.0], 2.0, 2e-3)
    (work / "reference.csv").write_bytes(
        csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([ref.t, ref.q]))
    )
    _here("session", "new", work / name, "--reference", work / "reference.csv")
    return work / name


def _status(session: Path) -> dict:
    return json.loads(_here("session", "status", session, "--json", "--no-figure"))


def _first_within(trials) -> int | None:
    for t in trials:
        if t["accepted"] and max(t["max_abs_error"]) <= TOL:
            return t["trial"]
    return None


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """The same patient (masses +20 %, eta) with and without a push in trial 3, each driven by
    a separate process (``session simulate``) through the session's files only."""
    work = tmp_path_factory.mktemp("safety")
    out = {}
    for name, extra in (("calm", []), ("pushed", ["--push", 3])):
        s = _session(work, name)
        _run("session", "simulate", s, "--trials", TRIALS, *extra)
        out[name] = (s, _status(s))
    return out


def test_a_pushed_trial_is_kept_out_and_costs_at_most_one_trial(sessions):
    _, calm = sessions["calm"]
    s, pushed = sessions["pushed"]
    trials = pushed["trials"]
    assert [t["trial"] for t in trials] == list(range(1, TRIALS + 1))
    third = trials[2]
    assert not third["accepted"] and third["reason"].startswith("kept out: departs")
    assert all(t["accepted"] for i, t in enumerate(trials) if i != 2)
    # the trial after the push ran the same feedforward as the pushed one
    assert trials[3]["ran_feedforward"] == third["ran_feedforward"]
    calm_at, pushed_at = _first_within(calm["trials"]), _first_within(trials)
    assert calm_at is not None and pushed_at is not None
    assert pushed_at <= calm_at + 1, (calm_at, pushed_at)


def test_no_trial_but_the_pushed_one_leaves_the_joints_range(sessions):
    from exo_ilc.io import read_trial_csv
    from exo_ilc.session.session import Session

    s, pushed = sessions["pushed"]
    session = Session.open(s)
    m = session.model.model
    lo, hi = m.lowerPositionLimit, m.upperPositionLimit
    inbox = s.parent / f"{s.name}-inbox"
    for k in range(1, TRIALS + 1):
        if k == 3:
            continue
        q = read_trial_csv(inbox / f"trial_{k:03d}.csv").data[:, 1:4]
        assert np.all(q >= lo) and np.all(q <= hi), k


def test_a_kept_out_trial_can_be_readmitted_by_the_therapist(tmp_path):
    s = _session(tmp_path, "S")
    _here("session", "simulate", s, "--trials", 3, "--push", 3)  # as a process: sessions above
    assert _status(s)["trials"][2]["reason"].startswith("kept out")
    bad = _run("session", "admit", s, 2, check=False)  # the real command's refusal
    assert bad.returncode == 2 and "was not kept out" in bad.stderr
    assert "Traceback" not in bad.stderr
    _here("session", "admit", s, 3)
    trials = _status(s)["trials"]
    assert len(trials) == 4 and trials[3]["sha256"] == trials[2]["sha256"]  # the same trial
    # judged no more: learned from (here the push corrupts the rigid identification, whose
    # proposal then leaves the range in its own prediction and is refused as a motion)
    assert not (trials[3]["reason"] or "").startswith("kept out")
    if not trials[3]["accepted"]:
        assert "left the range" in trials[3]["reason"]


def test_a_proposal_is_checked_as_a_motion_against_the_urdf_ranges():
    from exo_ilc.dynamics.rigid_body import ArmModel
    from exo_ilc.reference import Reference
    from exo_ilc.session.safety import motion_excess, motion_violation
    from exo_ilc.urdf import default_urdf

    arm = ArmModel.load(default_urdf())
    ref = Reference.quintic([0.6, 0.8, 1.0], 1.0, 1e-2)
    hi = arm.model.upperPositionLimit
    e = np.zeros_like(ref.q)
    assert motion_violation(arm, ref, e) is None
    e[-1, 2] = ref.q[-1, 2] - (hi[2] + 0.1)  # the elbow 0.1 rad past its upper limit
    why = motion_violation(arm, ref, e)
    assert why is not None and "outside" in why and "t = 1 s" in why
    pos, _, _ = motion_excess(arm, ref, e)
    assert pos == pytest.approx(0.1)
    assert motion_violation(arm, ref, e, allowed=(0.1, np.inf)) is None  # what the trial did
