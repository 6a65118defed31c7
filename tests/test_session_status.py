"""exo_ilc.session.status: the status table, its figure, and reading an archived session."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from exo_ilc.cli import main
from tests.support.sessions import EXO_ILC, base_session, env, session_copy, tree_digest

#: Run as root without the capabilities that override file permissions: a read-only folder
#: is then read-only for the command, as for any user.
NO_OVERRIDE = [
    "setpriv",
    "--bounding-set=-dac_override,-dac_read_search,-fowner",
    "--inh-caps=-dac_override,-dac_read_search,-fowner",
]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return base_session(tmp_path_factory, "status", ("a|b.csv", "two\nlines.csv"))


@pytest.fixture
def session(base, tmp_path):
    return session_copy(base, tmp_path)


def test_a_pipe_or_newline_in_a_file_name_keeps_the_table_intact(session):
    table = session.status().table()
    errors = table.split("\n\n")[1]  # the error table (the movement table follows)
    rows = [ln for ln in errors.splitlines() if ln.startswith("| ")]
    assert len(rows) == 3, table  # the header and two trials, each on one line
    cells = [re.split(r"(?<!\\)\|", row) for row in rows]
    assert {len(c) for c in cells} == {10}, table
    assert r"a\|b.csv" in table and r"two\nlines.csv" in table


def test_status_figure_without_an_extension_is_refused_and_writes_nothing(session, capsys):
    target = session.root.parent / "full"
    assert main(["session", "status", str(session.root), "--figure", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "name a .png, .pdf or .svg file" in err
    assert not target.with_suffix(".png").exists() and not target.exists()


def test_status_figure_of_a_device_writes_no_file_beside_it(session):
    before = set(os.listdir("/dev"))
    p = subprocess.run(
        [EXO_ILC, "session", "status", str(session.root), "--figure", "/dev/full"],
        capture_output=True,
        text=True,
        env=env(),
    )
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1, p.stderr
    assert set(os.listdir("/dev")) == before


@pytest.mark.parametrize(
    "suffix, magic", [(".pdf", b"%PDF"), (".svg", b"<?xml"), (".png", b"\x89PNG")]
)
def test_status_figure_format_follows_the_extension(session, capsys, suffix, magic):
    target = session.root.parent / f"r{suffix}"
    assert main(["session", "status", str(session.root), "--figure", str(target)]) == 0
    assert target.read_bytes().startswith(magic)
    assert sorted(p.name for p in session.root.parent.glob("r.*")) == [target.name]


@pytest.mark.parametrize("lock_file", [True, False])
@pytest.mark.slow
def test_status_json_reads_a_read_only_session(base, tmp_path, lock_file):
    work = tmp_path / "ro"
    work.mkdir()
    root = work / "S"
    shutil.copytree(base, root)
    if not lock_file:
        (root / ".lock").unlink()
    before = tree_digest(root)
    for p in [root, *root.rglob("*")]:
        p.chmod(p.stat().st_mode & ~0o222)
    try:
        p = subprocess.run(
            [*NO_OVERRIDE, EXO_ILC, "session", "status", str(root), "--json"],
            capture_output=True,
            text=True,
            env=env(),
        )
    finally:
        for q in [root, *root.rglob("*")]:
            q.chmod(q.stat().st_mode | 0o200)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert [t["trial"] for t in doc["trials"]] == [1, 2]
    assert tree_digest(root) == before


# ---------------------------------------------------------------------------- outliers
def _run(root, plant, scenario, work, trials: int, push_at=None, exclude=None):
    """``trials`` trials of a newton_ilc session, one Session object per add (as the CLI).

    ``push_at``: the trial in which the patient pushes (2 N m on joint 1 for 0.3 s);
    ``exclude``: the therapist excludes the pushed trial right after it. Encoder noise of
    1e-6 rad (seeded by the trial number) makes every trial a file of its own.
    """
    from exo_ilc.session.session import Session
    from tests.support.sessions import plant_trial

    for k in range(1, trials + 1):
        s = Session.open(root)
        push = (0, 0.3, 0.3, 2.0) if k == push_at else None
        path = work / f"{root.name}_{k}.csv"
        s.add(plant_trial(s, plant, scenario, path, push=push, noise=(k, 1e-6)))
        if k == push_at and exclude:
            Session.open(root).exclude(k, "the patient pushed on the shoulder")
    return Session.open(root)


def _within(status, tol=1e-3) -> list[int]:
    return [r.trial for r in status.trials if max(r.max_abs_error) <= tol]


@pytest.fixture(scope="module")
def outliers(tmp_path_factory):
    from tests.support.sessions import exoskeleton, make_session

    work = tmp_path_factory.mktemp("outliers")
    plant, scenario = exoskeleton(work)
    roots = {name: make_session(work / name, duration=1.0).root for name in ("A", "B", "C")}
    return {
        "clean": _run(roots["A"], plant, scenario, work, 5),
        "rejected": _run(roots["B"], plant, scenario, work, 6, push_at=4),
        "excluded": _run(roots["C"], plant, scenario, work, 6, push_at=2, exclude=True),
    }


@pytest.mark.slow
def test_the_law_learns_only_from_accepted_trials_not_excluded(outliers):
    for name, left_out in (("rejected", 4), ("excluded", 2)):
        session = outliers[name]
        trials = session.trials()  # what session_trials and the patient model's warm start get
        assert len(trials) == 5, name
        pushed = session.trial_table(session.records()[left_out - 1])
        assert not any(
            np.array_equal(t.t, pushed.data[:, 0]) and np.array_equal(t.tau, pushed.data[:, -3:])
            for t in trials
        ), name


def test_a_rejected_push_costs_at_most_one_trial(outliers):
    clean, pushed = outliers["clean"].status(), outliers["rejected"].status()
    assert _within(clean) == [3, 4, 5], clean.table()  # the session without the push
    row = pushed.trials[3]
    # judged against what the model predicted for it: kept out, the same feedforward again
    assert not row.accepted and row.reason.startswith("kept out: departs"), pushed.table()
    # the same number of trials within 1e-3 rad with one trial more: trials 3, 5, 6
    assert _within(pushed) == [3, 5, 6], pushed.table()


def test_an_excluded_push_costs_at_most_one_trial(outliers):
    clean, pushed = outliers["clean"].status(), outliers["excluded"].status()
    row = pushed.trials[1]
    assert row.accepted and row.excluded == "the patient pushed on the shoulder"
    # too early for growth to refuse it or to judge it (the first prediction is the nominal
    # arm's, whose spread is the whole change): the therapist's exclusion keeps it out
    assert max(row.max_abs_error) > 0.1, pushed.table()
    assert _within(pushed) == [4, 5, 6], pushed.table()
    # trial 3 ran the feedforward trial 2 ran, as if trial 2 had not happened
    assert pushed.trials[2].max_abs_error == pytest.approx(clean.trials[1].max_abs_error, abs=1e-5)
    assert "excluded: the patient pushed" in pushed.table()


def test_exclusion_is_append_only_and_refuses_bad_requests(session):
    from exo_ilc.errors import ExoIlcInputError
    from exo_ilc.session.status import exclusion_message

    first = session.exclude(1, "  the patient\nsneezed ")
    assert first["new"] and first["reason"] == "the patient sneezed"
    assert exclusion_message(first).startswith("trial 1 excluded from the learning")
    again = session.exclude(1, "another reason")
    assert not again["new"] and again["reason"] == "the patient sneezed"
    assert "already excluded" in exclusion_message(again)
    files = sorted(p.name for p in (session.root / "exclusions").iterdir())
    assert files == ["000001.json"]
    for trial, reason, words in ((9, "x", r"the session has 2 trial\(s\)"), (2, " ", "--reason"),
                                 ("two", "x", "not a trial number")):  # fmt: skip
        with pytest.raises(ExoIlcInputError, match=words):
            session.exclude(trial, reason)
    rows = json.loads(json.dumps(session.status().to_json()))["trials"]
    assert [r["excluded"] for r in rows] == ["the patient sneezed", None]
    assert session.status().best_trial == 2


def test_excluding_an_earlier_trial_leaves_what_runs_next_and_its_reason(tmp_path):
    from tests.support.sessions import make_session, synthetic_trial

    s = make_session(tmp_path / "S", law="norm_optimal")
    for k in range(3):
        s.add(synthetic_trial(s, tmp_path / f"t{k}.csv", scale=1e-2 / (k + 1), seed=k))
    before = s.status()
    s.exclude(1, "pushed")
    after = s.status()
    assert after.to_json()["next_feedforward"] == before.to_json()["next_feedforward"]
    assert after.table().splitlines()[-1] == before.table().splitlines()[-1]
