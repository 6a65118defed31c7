"""exo_ilc.session.status: the status table, its figure, and reading an archived session."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import pytest

from exo_ilc.cli import main
from tests.test_session import (
    EXO_ILC,
    base_session,
    env,
    session_copy,
    tree_digest,
)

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
    rows = [ln for ln in table.splitlines() if ln.startswith("| ")]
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
