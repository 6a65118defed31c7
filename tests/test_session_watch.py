"""exo_ilc.session.watch: every complete trial file is taken exactly once, whatever happens."""

from __future__ import annotations

import fcntl
import os
import threading

import numpy as np
import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import csv_bytes
from exo_ilc.session.session import Session
from exo_ilc.session.watch import check_watch_arguments, watch
from tests.support.sessions import base_session, make_session, session_copy, synthetic_trial


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return base_session(tmp_path_factory, "watch", ())


@pytest.fixture
def session(base, tmp_path):
    return session_copy(base, tmp_path, wait=0.2)


def _inbox(tmp_path):
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    return inbox


@pytest.mark.slow
def test_a_trial_refused_because_the_session_is_busy_is_retried(session, tmp_path):
    inbox = _inbox(tmp_path)
    synthetic_trial(session, inbox / "busy.csv")
    (inbox / "busy.csv.done").touch()
    fd = os.open(session.root / ".lock", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)  # another command holds the session
    release = threading.Timer(1.0, os.close, (fd,))
    release.start()
    log = []
    try:
        watch(session, inbox, interval=0.1, settle=3.0, log=log.append, once=True)
    finally:
        release.join()
    assert any("busy.csv: pending, will retry" in line for line in log), log
    assert sum("pending" in line for line in log) == 1, log  # said once, not every look
    assert [t.file for t in session.status().trials] == ["busy.csv"], log
    assert log[-1] == "stopped watching; 1 file(s) handled"


def test_a_watcher_stopped_while_the_session_is_busy_says_what_it_left(session, tmp_path):
    inbox = _inbox(tmp_path)
    synthetic_trial(session, inbox / "busy.csv")
    (inbox / "busy.csv.done").touch()
    fd = os.open(session.root / ".lock", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)
    log = []
    try:
        assert watch(session, inbox, interval=0.1, settle=0.5, log=log.append, once=True) == 0
    finally:
        os.close(fd)
    assert log[-1] == "stopped watching; 0 file(s) handled; 1 file(s) left pending, not added"


def test_upper_case_extension_is_a_trial_and_other_files_are_named(session, tmp_path):
    inbox = _inbox(tmp_path)
    synthetic_trial(session, inbox / "TRIAL.CSV")
    (inbox / "TRIAL.CSV.done").touch()
    (inbox / "notes.txt").write_text("not a trial")
    (inbox / "partial.csv.part").write_text("")
    log = []
    assert watch(session, inbox, interval=0.05, settle=0.3, log=log.append, once=True) == 1
    assert [t.file for t in session.status().trials] == ["TRIAL.CSV"]
    assert [line for line in log if "notes.txt" in line] == [
        "notes.txt: ignored: a trial is a .csv file"
    ]
    assert not [line for line in log if "partial" in line]


def test_a_trial_with_impossible_values_never_stops_the_watcher(tmp_path):
    """The default law (identification from measured torques) on a trial with tau = 1e12."""
    s = make_session(tmp_path / "S")
    inbox = _inbox(tmp_path)
    ref = s.reference
    bad = np.column_stack([ref.t, ref.q, np.full_like(ref.q, 1e12)])
    (inbox / "a_huge.csv").write_bytes(
        csv_bytes(["t", "q1", "q2", "q3", "tau1", "tau2", "tau3"], bad)
    )
    synthetic_trial(s, inbox / "b_good.csv")
    for name in ("a_huge.csv", "b_good.csv"):
        (inbox / f"{name}.done").touch()
    log = []
    assert watch(s, inbox, interval=0.05, settle=0.3, log=log.append, once=True) == 2
    refused = [line for line in log if line.startswith("a_huge.csv: refused")]
    assert refused and "column tau1" in refused[0], log
    assert [t.file for t in s.status().trials] == ["b_good.csv"], log


@pytest.mark.parametrize(
    "interval, settle, message",
    [
        (float("nan"), 1.0, "--interval: must be a finite number > 0"),
        (-1.0, 1.0, "--interval: must be a finite number > 0"),
        (float("inf"), 1.0, "--interval: must be a finite number > 0"),
        (0.5, float("nan"), "--settle: must be a finite number >= 0"),
        (0.5, -2.0, "--settle: must be a finite number >= 0"),
    ],
)
def test_watch_refuses_intervals_that_are_not_finite_and_positive(
    session, tmp_path, interval, settle, message
):
    with pytest.raises(ExoIlcInputError, match=message):
        check_watch_arguments(interval, settle)
    with pytest.raises(ExoIlcInputError, match=message):
        watch(session, _inbox(tmp_path), interval=interval, settle=settle, once=True)


@pytest.mark.parametrize("wait", [float("nan"), -1.0, float("inf")])
def test_a_lock_wait_that_is_not_finite_and_positive_is_refused(base, wait):
    with pytest.raises(ExoIlcInputError, match="--wait must be a finite number >= 0"):
        Session.open(base, wait=wait)


def test_an_inbox_inside_the_session_folder_is_refused(session):
    for inbox in (session.root, session.root / "feedforward"):
        with pytest.raises(ExoIlcInputError, match="inside the session folder"):
            watch(session, inbox, once=True)
