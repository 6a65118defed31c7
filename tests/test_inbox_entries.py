"""What the inbox takes: regular ``.csv`` files only; anything else named ``*.csv`` is said once.

A folder, a FIFO, a dangling link or a link to a file elsewhere (``passwd.csv ->
/etc/passwd``) is never read; a server whose inbox is inside the session says so before
it serves anything.
"""

from __future__ import annotations

import os

import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.session.serve import serve
from exo_ilc.session.watch import watch
from tests.support.sessions import make_session, synthetic_trial


def test_only_regular_csv_files_are_taken_and_the_rest_is_named_once(tmp_path):
    s = make_session(tmp_path / "S")
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    (inbox / "folder.csv").mkdir()
    os.mkfifo(inbox / "fifo.csv")
    (inbox / "dangling.csv").symlink_to(tmp_path / "nowhere.csv")
    (inbox / "passwd.csv").symlink_to("/etc/passwd")
    real = synthetic_trial(s, tmp_path / "elsewhere.csv")
    (inbox / "linked.csv").symlink_to(real)
    synthetic_trial(s, inbox / "trial_1.csv")
    lines: list[str] = []
    handled = watch(s, inbox, interval=0.05, settle=0.2, log=lines.append, once=True)
    assert handled == 1 and len(s.records()) == 1, lines
    text = "\n".join(lines)
    assert "root:" not in text  # /etc/passwd was not read
    for name, why in [
        ("folder.csv", "a folder"),
        ("fifo.csv", "not a regular file"),
        ("dangling.csv", "a symbolic link"),
        ("passwd.csv", "a symbolic link"),
        ("linked.csv", "a symbolic link"),
    ]:
        said = [x for x in lines if x.startswith(f"{name}: ignored: {why}")]
        assert len(said) == 1, (name, lines)


def test_a_server_with_its_inbox_in_the_session_refuses_before_serving(tmp_path):
    s = make_session(tmp_path / "S")
    lines: list[str] = []
    with pytest.raises(ExoIlcInputError, match="inside the session folder"):
        serve(s.root, s.root / "arm", log=lines.append)
    assert lines == []
