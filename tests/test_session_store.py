"""exo_ilc.session.store and schema: stored files checked by their sha256, records checked key by
key, nothing read or written outside the session folder."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from exo_ilc.cli import main
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.session.session import Session
from tests.support.sessions import base_session, session_copy, synthetic_trial, tree_digest


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return base_session(tmp_path_factory, "store", ("first.csv",))


@pytest.fixture
def session(base, tmp_path):
    return session_copy(base, tmp_path)


def _cli(capsys, *args):
    """``exo-ilc session ARGS`` in this process: (exit code, stdout, stderr)."""
    capsys.readouterr()
    rc = main(["session", *map(str, args)])
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(args, rc, out, err)


def _edit_one_number(path):
    lines = path.read_text().splitlines(keepends=True)
    fields = lines[10].split(",")
    fields[1] = repr(float(fields[1]) + 1e-3)
    lines[10] = ",".join(fields)
    path.write_text("".join(lines))


def _one_line_refusal(p, needle):
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert len(p.stderr.splitlines()) == 1 and "Traceback" not in p.stderr, p.stderr
    assert needle in p.stderr, p.stderr


@pytest.mark.parametrize("stored", ["trial", "reference.csv", "feedforward"])
def test_an_edited_stored_file_is_refused_naming_it(session, tmp_path, stored, capsys):
    """Identification-free law: the edited trial is read by the patient model of newton_ilc; here
    the trial and its feedforward are read back by ``trials()`` and the reference by ``add``."""
    rec = session.records()[0]
    name = {
        "trial": f"trials/{rec['sha256']}.csv",
        "reference.csv": "reference.csv",
        "feedforward": rec["next_feedforward"],
    }[stored]
    nxt = synthetic_trial(session, tmp_path / "next.csv", seed=3)
    _edit_one_number(session.root / name)
    before = tree_digest(session.root)
    fresh = Session.open(session.root)
    with pytest.raises(ExoIlcInputError, match="does not match the sha256 recorded for it"):
        if stored == "trial":
            fresh.trials()
        else:
            fresh.add(nxt)
    assert tree_digest(session.root) == before
    p = _cli(capsys, "add", session.root, nxt)
    if stored != "trial":  # norm-optimal never reads the stored trials back
        _one_line_refusal(p, str(session.root / name))
        assert tree_digest(session.root) == before


def test_a_record_naming_a_file_outside_the_session_is_refused(session, tmp_path, capsys):
    path = session.root / "records" / "000001.json"
    rec = json.loads(path.read_text())
    trial = synthetic_trial(session, tmp_path / "x.csv", seed=6)
    for evil in ("/etc/passwd", "../../etc/passwd", "feedforward/../../../etc/passwd"):
        rec["next_feedforward"] = evil
        path.write_text(json.dumps(rec))
        for command in ("status", "add"):
            args = ["--json"] if command == "status" else [trial]
            p = _cli(capsys, command, session.root, *args)
            _one_line_refusal(p, "key 'next_feedforward'")
            assert "root:" not in p.stdout + p.stderr


@pytest.mark.parametrize("folder", ["records", "trials", "feedforward"])
def test_a_symlinked_folder_inside_a_session_is_refused(session, tmp_path, folder, capsys):
    outside = tmp_path / "elsewhere"
    shutil.move(session.root / folder, outside)
    (session.root / folder).symlink_to(outside)
    before = tree_digest(outside)
    trial = synthetic_trial(session, tmp_path / "b.csv", seed=5)
    p = _cli(capsys, "add", session.root, trial)
    _one_line_refusal(p, f"{session.root / folder}: a symbolic link inside the session folder")
    assert tree_digest(outside) == before


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda text: text[: len(text) // 2], "000001.json: damaged record: not valid JSON"),
        (
            lambda text: json.dumps({**json.loads(text), "max_abs_error": ["big", 1, 2]}),
            "000001.json: damaged record: key 'max_abs_error' must be a list of 3",
        ),
        (
            lambda text: json.dumps({**json.loads(text), "accepted": "yes"}),
            "key 'accepted' must be true or false",
        ),
        (lambda text: "[1, 2]", "000001.json: damaged record: not a JSON object"),
    ],
)
def test_a_damaged_record_is_one_line_naming_file_and_key(session, edit, needle, capsys):
    path = session.root / "records" / "000001.json"
    path.write_text(edit(path.read_text()))
    _one_line_refusal(_cli(capsys, "status", session.root, "--json"), needle)


def test_a_damaged_session_json_is_one_line_naming_the_key(session, capsys):
    path = session.root / "session.json"
    meta = json.loads(path.read_text())
    meta["effort_limit"] = "40"
    path.write_text(json.dumps(meta))
    _one_line_refusal(
        _cli(capsys, "status", session.root), "session.json: damaged session.json: key"
    )
    meta["effort_limit"] = [40, 40, 40]
    meta["limits"]["surprise"] = 1
    path.write_text(json.dumps(meta))
    _one_line_refusal(_cli(capsys, "status", session.root), "damaged key 'limits'")
    del meta["limits"]["surprise"]
    meta["limits"]["growth_factor"] = "2"
    path.write_text(json.dumps(meta))
    _one_line_refusal(
        _cli(capsys, "status", session.root), "'limits': growth_factor must be a number, got '2'"
    )


def test_a_session_stored_without_hashes_still_opens_and_learns(session, tmp_path):
    """Sessions written before the hashes were recorded: their files are read unchecked."""
    meta_path = session.root / "session.json"
    meta = json.loads(meta_path.read_text())
    del meta["hashes"], meta["arm"]["sha256"]
    meta_path.write_text(json.dumps(meta))
    rec_path = session.root / "records" / "000001.json"
    rec = json.loads(rec_path.read_text())
    del rec["next_sha256"]
    rec_path.write_text(json.dumps(rec))
    result = Session.open(session.root).add(synthetic_trial(session, tmp_path / "b.csv", seed=7))
    assert result.trial == 2 and result.accepted


def test_an_add_whose_record_cannot_be_written_leaves_no_orphan_file(tmp_path):
    """A write that fails (here the new feedforward's place is taken by a folder; a full disk
    does the same) leaves the session as it was: the trial file written before it is removed
    again, no record is made, and the next add works once the fault is gone."""
    from tests.support.sessions import make_session

    s = make_session(tmp_path / "S")
    s.add(synthetic_trial(s, tmp_path / "a.csv", seed=1))
    before = tree_digest(s.root)
    blocked = s.root / "feedforward" / "ff_000002.csv"
    blocked.mkdir()  # the update's feedforward cannot be written
    with pytest.raises(OSError):
        s.add(synthetic_trial(s, tmp_path / "b.csv", seed=2))
    blocked.rmdir()
    assert tree_digest(s.root) == before
    again = Session.open(s.root).add(tmp_path / "b.csv")
    assert again.trial == 2 and not again.duplicate
