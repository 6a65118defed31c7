"""``exo-ilc session``: every trial accounted for, numeric options checked, signals, pipes."""

from __future__ import annotations

import shutil
import signal
import subprocess
import time

import numpy as np
import pytest

from exo_ilc.reference import Reference
from exo_ilc.session.session import Session
from tests.support.cli import assert_one_line, cli_env, run_cli
from tests.support.sessions import EXO_ILC, Q_FINAL, make_session, synthetic_trial, tree_digest

TRIALS = 6


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A norm-optimal session on a 0.5 s reference and TRIALS valid trial files beside it."""
    root = tmp_path_factory.mktemp("base")
    s = make_session(root / "S", law="norm_optimal")
    for k in range(TRIALS):
        synthetic_trial(s, root / f"t{k}.csv", seed=k)
    (root / "bad.csv").write_text("t,q1\n0,0\n")
    return root


@pytest.fixture
def work(base, tmp_path):
    """A private copy of the session and its trial files."""
    shutil.copytree(base, tmp_path, dirs_exist_ok=True)
    return tmp_path


def _files(session_root) -> list[str]:
    return [r.file for r in Session.open(session_root).status().trials]


def test_add_of_several_trials_adds_none_when_one_is_refused(capsys, work):
    """Exit 2 means nothing changed: every trial is checked before any is added."""
    s = work / "S"
    before = tree_digest(s)  # the parse cache aside: any command that reads may add to it
    proc = run_cli(capsys, "session", "add", s, work / "t0.csv", work / "bad.csv", work / "t1.csv")
    assert proc.stdout == ""
    assert_one_line(proc, "nothing was added")
    assert "bad.csv" in proc.stderr
    assert _files(s) == [] and tree_digest(s) == before


def test_add_help_documents_its_exit_codes(capsys):
    proc = run_cli(capsys, "session", "add", "--help")
    text = " ".join(proc.stdout.split())
    assert proc.returncode == 0
    assert "nothing was added" in text and "75" in text and "130 / 143" in text


@pytest.mark.parametrize(
    "option, value",
    [
        ("--interval", "-1"),
        ("--interval", "inf"),
        ("--interval", "0"),
        ("--settle", "-2"),
        ("--wait", "-1"),
        ("--wait", "nan"),
    ],
)
def test_watch_numeric_options_are_finite_and_in_range(capsys, work, option, value):
    proc = run_cli(capsys, "session", "watch", work / "S", "--inbox", work, "--once", option, value)
    complaint = "is not finite" if value in ("inf", "nan") else "is outside"
    assert_one_line(proc, f"argument {option}: {value} {complaint}")
    assert _files(work / "S") == []


def test_watch_settle_nan_is_refused_at_once(work):
    """It never returned: ``now - start >= nan`` is never true."""
    proc = subprocess.run(
        [EXO_ILC, "session", "watch", work / "S", "--inbox", work, "--once", "--settle", "nan"],
        capture_output=True,
        text=True,
        timeout=60,
        env=cli_env(),
    )
    assert_one_line(proc, "argument --settle: nan is not finite")


def _watch(work, *extra) -> subprocess.Popen:
    inbox = work / "inbox"
    inbox.mkdir(exist_ok=True)
    cmd = [EXO_ILC, "session", "watch", str(work / "S"), "--inbox", str(inbox)]
    return subprocess.Popen(
        [*cmd, "--interval", "0.1", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=cli_env(),
    )


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.slow
def test_watch_stopped_by_a_signal_says_so_and_exits_128_plus_it(work, sig):
    proc = _watch(work)
    try:
        assert "watching" in proc.stdout.readline()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 128 + sig, err
    name = signal.Signals(sig).name
    [line] = err.strip().splitlines()
    assert line.startswith(f"exo-ilc: interrupted ({name}): the ")  # "the 0 file(s)" or not
    assert line.endswith("handled are in the session; the others stay in the inbox")


@pytest.mark.slow
def test_watch_into_a_closed_pipe_stops_after_the_current_file(work):
    """`watch --once | head -1` added one file and exited 0 without a word."""
    inbox = work / "inbox"
    inbox.mkdir()
    for k in range(TRIALS):
        shutil.copy(work / f"t{k}.csv", inbox)
        (inbox / f"t{k}.csv.done").touch()
    proc = _watch(work, "--once", "--settle", "0")
    try:
        assert "watching" in proc.stdout.readline()
        proc.stdout.close()  # the reader is gone, as `| head -1` leaves it
        err = proc.stderr.read()
        proc.wait(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 141, err
    assert err.strip().splitlines() == [
        "exo-ilc: stopped: standard output was closed; the files handled are in the session; "
        "the others stay in the inbox"
    ]
    added = _files(work / "S")  # the first (rarely two, if written before the close)
    assert 1 <= len(added) < TRIALS and added == [f"t{k}.csv" for k in range(len(added))]


@pytest.mark.slow
def test_sigterm_during_add_finishes_the_trials_and_says_so(work):
    trials = [str(work / f"t{k}.csv") for k in range(TRIALS)]
    proc = subprocess.Popen(
        [EXO_ILC, "session", "add", str(work / "S"), *trials],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=cli_env(),
    )
    records = work / "S" / "records"
    try:
        deadline = time.monotonic() + 60
        while not (records.is_dir() and any(records.iterdir())):  # the first trial is in
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.001)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("exo-ilc: interrupted (SIGTERM): "), err
    assert lines[0].endswith(f"the {TRIALS} trial(s) are in the session")
    assert len(out.splitlines()) == TRIALS and len(_files(work / "S")) == TRIALS


def _mot(path, ref: Reference) -> None:
    """An OpenSim motion whose abduction column has the opposite sign of q1."""
    deg = np.rad2deg(ref.q)
    rows = "".join(f"{t}\t{-a}\t{b}\t{c}\n" for t, (a, b, c) in zip(ref.t, deg, strict=True))
    path.write_text(
        f"motion\nversion=1\nnRows={ref.t.size}\nnColumns=4\ninDegrees=yes\nendheader\n"
        "time\tarm_add_r\tarm_flex_r\telbow_flex_r\n" + rows
    )


@pytest.mark.parametrize(
    "columns, needle",
    [
        ("--arm_add_r,arm_flex_r,elbow_flex_r", "'--arm_add_r' is not a column name"),
        ("+arm_add_r,arm_flex_r,elbow_flex_r", "'+arm_add_r' is not a column name"),
        ("arm_add_r,arm_add_r,arm_add_r", "column 'arm_add_r' is given twice"),
        ("-arm_flex_r,arm_flex_r,elbow_flex_r", "column 'arm_flex_r' is given twice"),
        ("arm_add_r,,elbow_flex_r", "'' is not a column name"),
    ],
)
def test_columns_take_one_sign_and_each_column_once(capsys, tmp_path, columns, needle):
    _mot(tmp_path / "r.mot", Reference.quintic(Q_FINAL, 0.5, 1e-2))
    s = tmp_path / "S"
    args = ["session", "new", s, "--reference", tmp_path / "r.mot", "--law", "pd_type"]
    proc = run_cli(capsys, *args, f"--columns={columns}")
    assert_one_line(proc, needle)
    assert not s.exists()
    proc = run_cli(capsys, *args, "--columns=-arm_add_r,arm_flex_r,elbow_flex_r")
    assert proc.returncode == 0, proc.stderr
