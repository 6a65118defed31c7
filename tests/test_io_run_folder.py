"""exo_ilc.io.run_folder: an output folder is replaced only when it holds exo-ilc's own files."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import atomic_write_bytes, open_run_folder


def _digest(folder: Path) -> dict:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        if p.is_file()
        else "/"
        for p in sorted(folder.rglob("*"))
    }


def _finished_run(out: Path) -> None:
    run = open_run_folder(out, "cohort")
    atomic_write_bytes(out / "cohort.md", b"# results\n")
    atomic_write_bytes(out / "tasks" / "000.json", b"{}")
    run.finish([out / "cohort.md", out / "tasks"])


def test_a_users_file_inside_a_folder_the_run_wrote_is_refused_untouched(tmp_path):
    out = tmp_path / "D"
    _finished_run(out)
    (out / "tasks" / "my_notes.json").write_text('{"mine": true}')
    before = _digest(out)
    with pytest.raises(ExoIlcInputError, match="tasks/my_notes.json was not written by exo-ilc"):
        open_run_folder(out, "cohort")
    assert _digest(out) == before


def test_a_file_the_user_edited_since_the_run_is_refused_untouched(tmp_path):
    out = tmp_path / "D"
    _finished_run(out)
    (out / "cohort.md").write_text("# my own conclusions\n")
    before = _digest(out)
    with pytest.raises(ExoIlcInputError, match="cohort.md changed since exo-ilc wrote it"):
        open_run_folder(out, "cohort")
    assert _digest(out) == before


def test_a_users_file_with_a_name_the_command_writes_is_refused(tmp_path):
    out = tmp_path / "D"
    run = open_run_folder(out, "cohort")
    atomic_write_bytes(out / "tasks" / "000.json", b"{}")
    run.finish([out / "tasks"])
    (out / "cohort.md").write_text("mine")
    before = _digest(out)
    with pytest.raises(ExoIlcInputError, match="cohort.md was not written by exo-ilc and this"):
        open_run_folder(out, "cohort", will_write=["cohort.md", "tasks"])
    assert _digest(out) == before
    open_run_folder(out, "cohort", will_write=["tasks"])  # the user's other files stay
    assert (out / "cohort.md").read_text() == "mine"


def test_an_unchanged_previous_run_is_still_replaced(tmp_path):
    out = tmp_path / "D"
    _finished_run(out)
    run = open_run_folder(out, "cohort", will_write=["cohort.md", "tasks"])
    run.finish([])
    assert sorted(p.name for p in out.iterdir()) == [".exo-ilc-run"]


def test_a_session_folder_is_never_an_output_folder(tmp_path):
    for marker in ("session.json", ".lock"):
        s = tmp_path / marker.strip(".")
        s.mkdir()
        (s / marker).write_text("")
        with pytest.raises(ExoIlcInputError, match="is a session folder"):
            open_run_folder(s, "cohort")
        assert [p.name for p in s.iterdir()] == [marker]


def test_nothing_is_created_when_the_folder_is_refused(tmp_path):
    out = tmp_path / "D"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(ExoIlcInputError, match="not empty and was not written by exo-ilc"):
        open_run_folder(out, "cohort")
    assert os.listdir(out) == ["thesis.tex"]


def test_a_folder_inside_a_session_folder_is_refused(tmp_path):
    s = tmp_path / "S"
    s.mkdir()
    for marker in ("session.json", ".lock"):
        (s / marker).write_text("")
    with pytest.raises(ExoIlcInputError, match="inside the session folder"):
        open_run_folder(s / "records" / "run", "paper")
    assert sorted(p.name for p in s.iterdir()) == [".lock", "session.json"]
