"""exo_ilc.session.ingest: values no arm or exoskeleton can produce are refused with one line;
several trials are added all or none."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import csv_bytes
from exo_ilc.session.session import Session
from tests.support.sessions import (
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


@pytest.mark.slow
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


# ---------------------------------------------------------------------- arms of N joints
def _seven_joint_trial(tmp_path, named: bool, edit=None):
    """The 7-joint arm, a reference, and a trial of it with q, qd, tau (columns by name or
    number), ``edit(data, columns)`` applied before writing."""
    from pathlib import Path

    from exo_ilc.dynamics.rigid_body import ArmModel
    from exo_ilc.io import read_trial_csv
    from exo_ilc.reference import Reference

    model = ArmModel.load(Path(__file__).resolve().parents[1] / "urdf" / "exo_arm7.urdf")
    names = model.joint_names
    ref = Reference.quintic([0.5, 0.4, 0.3, 0.6, 0.2, 0.1, 0.1], 0.4, 4e-3)
    q = ref.q - 1e-3 * np.sin(np.pi * ref.t / ref.duration)[:, None]
    columns = ["t"]
    for prefix in ("q", "qd", "tau"):
        columns += [f"{prefix}_{n}" if named else f"{prefix}{j}" for j, n in enumerate(names, 1)]
    data = np.column_stack([ref.t, q, ref.qd, np.full_like(q, 0.5)])
    if edit is not None:
        edit(data, columns)
    path = tmp_path / "trial7.csv"
    path.write_bytes(csv_bytes(columns, data))
    return model, ref, read_trial_csv(path, joints=names)


@pytest.mark.parametrize("named", [False, True])
def test_a_seven_joint_trial_goes_onto_the_grid_column_by_joint(tmp_path, named):
    from exo_ilc.session.ingest import SessionLimits, check_positions, check_trial_values, on_grid

    model, ref, table = _seven_joint_trial(tmp_path, named)
    limits = SessionLimits()
    check_positions(table, model, limits, ref)
    check_trial_values(table, limits, model.effort_limit)
    signals, how = on_grid(table, ref, limits)
    assert how == "on the reference grid" and sorted(signals) == ["q", "qd", "tau"]
    assert signals["q"].shape == (ref.t.size, 7)
    np.testing.assert_array_equal(signals["q"], table.data[:, 1:8])
    np.testing.assert_array_equal(signals["qd"], ref.qd)


def test_a_seven_joint_trial_out_of_range_names_the_column_as_the_file_does(tmp_path):
    from exo_ilc.session.ingest import SessionLimits, check_positions, check_trial_values

    def edit(data, columns):
        data[10, columns.index("q_wrist_flexion")] = 3.0
        data[12, columns.index("tau_elbow_flexion")] = 1e6

    model, ref, table = _seven_joint_trial(tmp_path, True, edit)
    with pytest.raises(
        ExoIlcInputError, match=r"line 12 \(t = 0.04 s\), column q_wrist_flexion: 3 rad"
    ):
        check_positions(table, model, SessionLimits(), ref)
    with pytest.raises(
        ExoIlcInputError, match=r"line 14 \(sample 12\), column tau_elbow_flexion: 1e\+06"
    ):
        check_trial_values(table, SessionLimits(), model.effort_limit)


def test_a_reference_for_another_number_of_joints_than_the_arm_is_one_line(tmp_path):
    from exo_ilc.reference import Reference
    from exo_ilc.session.ingest import check_reference_limits

    model, _, _ = _seven_joint_trial(tmp_path, False)
    ref3 = Reference.quintic([0.5, 0.4, 0.3], 0.4, 4e-3)
    with pytest.raises(ExoIlcInputError, match=r"^ref.csv: 3 joint columns, the arm has 7 joints"):
        check_reference_limits("ref.csv", ref3, model)
