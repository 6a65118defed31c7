"""exo_ilc.session.ingest: values no arm or exoskeleton can produce are refused with one line;
several trials are added all or none."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import csv_bytes
from exo_ilc.session.session import Session
from tests.test_session import (
    EXO_ILC,
    base_session,
    env,
    session_copy,
    synthetic_trial,
    tree_digest,
)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return base_session(tmp_path_factory, "ingest", ())


@pytest.fixture
def session(base, tmp_path):
    return session_copy(base, tmp_path)


def _trial_with(session: Session, path, column: str, value=None, values=None):
    """A valid trial with columns qd, qdd, tau, u, one sample (or all) of ``column`` replaced."""
    ref = session.reference
    q = ref.q - 1e-3 * np.sin(np.pi * ref.t / ref.duration)[:, None]
    groups = {
        "qd": ref.qd,
        "qdd": ref.qdd,
        "tau": np.full_like(q, 1.5),
        "u": ref.qdd.copy(),
    }
    cols = ["t", "q1", "q2", "q3"] + [f"{g}{j}" for g in groups for j in (1, 2, 3)]
    data = np.column_stack([ref.t, q, *groups.values()])
    k = cols.index(column)
    if values is not None:
        data[:, k] = values
    else:
        data[100, k] = value
    path.write_bytes(csv_bytes(cols, data))
    return path


@pytest.mark.parametrize(
    "column, value, message",
    [
        ("tau2", 1e12, r"line 102 \(sample 100\), column tau2: 1e\+12 N m is beyond"),
        ("tau1", 1500.0, r"column tau1: 1500 N m is beyond .* \(2 x effort limit\)"),
        ("u3", 1e300, r"column u3: 1e\+300 rad/s\^2 is beyond 10000 rad/s\^2"),
        ("qd1", 1e200, r"column qd1: 1e\+200 rad/s is beyond 50 rad/s"),
        ("qdd2", -1e9, r"column qdd2: -1e\+09 rad/s\^2 is beyond"),
    ],
)
def test_impossible_measured_values_are_refused_naming_column_and_sample(
    session, tmp_path, column, value, message
):
    before = tree_digest(session.root)
    path = _trial_with(session, tmp_path / "bad.csv", column, value)
    with pytest.raises(ExoIlcInputError, match=message):
        session.add(path)
    assert tree_digest(session.root) == before


def test_a_torque_column_of_zeros_is_refused(session, tmp_path):
    path = _trial_with(session, tmp_path / "zeros.csv", "tau3", values=0.0)
    with pytest.raises(ExoIlcInputError, match="column tau3 is exactly 0 at every sample"):
        session.add(path)


def test_plausible_values_are_accepted(session, tmp_path):
    path = _trial_with(session, tmp_path / "ok.csv", "tau1", 3.0)
    assert session.add(path).trial == 1


def test_huge_torque_through_the_cli_is_one_line_exit_2(session, tmp_path):
    path = _trial_with(session, tmp_path / "huge.csv", "tau1", 1e12)
    before = tree_digest(session.root)
    p = subprocess.run(
        [EXO_ILC, "session", "add", str(session.root), str(path)],
        capture_output=True,
        text=True,
        env=env(),
    )
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.splitlines()) == 1 and "column tau1" in p.stderr
    assert tree_digest(session.root) == before


def test_add_many_checks_every_file_before_adding_any(session, tmp_path):
    a = synthetic_trial(session, tmp_path / "a.csv", seed=1)
    c = synthetic_trial(session, tmp_path / "c.csv", seed=2)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q1,q2,q3\n0,0,0,nan\n")
    before = tree_digest(session.root)
    with pytest.raises(ExoIlcInputError, match="bad.csv: .*; nothing was added"):
        session.add_many([a, bad, c])
    assert tree_digest(session.root) == before
    results = session.add_many([a, c, a])
    assert [(r.trial, r.duplicate) for r in results] == [(1, False), (2, False), (1, True)]
    assert [t.trial for t in session.status().trials] == [1, 2]


def test_a_file_of_the_session_folder_is_not_a_trial(session):
    before = tree_digest(session.root)
    for name in ("reference.csv", "next_feedforward.csv"):
        with pytest.raises(ExoIlcInputError, match="a file of the session folder itself"):
            session.add(session.root / name)
    assert tree_digest(session.root) == before
