"""No command writes inside a session folder except through the session's own store.

``session report --html``, ``play --html`` and ``urdf --out`` pointed at a session's own files
(or anywhere under the session folder, or through a symbolic link into it) are refused with
one line and exit 2, and every file of the session is left byte for byte as it was.
"""

from __future__ import annotations

import hashlib

import pytest

from exo_ilc.cli import main
from tests.support.sessions import make_session, synthetic_trial


def _digest(root):
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name not in (".lock", ".server")
    }


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory):
    work = tmp_path_factory.mktemp("outside")
    s = make_session(work / "S")
    s.add(synthetic_trial(s, work / "trial_1.csv"))
    return s.root


@pytest.mark.parametrize(
    "argv",
    [
        ["session", "report", "{S}", "--html", "{S}/records/000001.json"],
        ["session", "report", "{S}", "--html", "{S}/reference.csv"],
        ["session", "report", "{S}", "--html", "{S}/new_page.html"],
        ["session", "report", "{S}", "--html", "{link}/page.html"],
        ["play", "{S}", "--html", "{S}/session.json"],
        ["play", "{S}", "--html", "{S}/trials/page.html"],
        ["urdf", "--out", "{S}/arm/arm.urdf"],
        ["cohort", "--patients", "1", "--workers", "1", "--out", "{S}/cohort"],
        ["session", "new", "{S}/inner", "--reference", "{S}/reference.csv"],
        ["paper", "--out", "{S}/run"],
    ],
    ids=lambda a: " ".join(a[:2]) + " " + a[-1].split("}")[-1],
)
def test_an_output_inside_a_session_folder_is_refused_and_nothing_changes(
    session_dir, tmp_path, capsys, argv
):
    link = tmp_path / "link"
    link.symlink_to(session_dir / "records")
    before = _digest(session_dir)
    args = [a.format(S=session_dir, link=link) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "inside the session folder" in err[0], err
    assert not any(p.name in ("cohort", "inner", "run") for p in session_dir.iterdir())
    assert _digest(session_dir) == before


def test_a_report_outside_the_session_is_written(session_dir, tmp_path):
    assert main(["session", "report", str(session_dir), "--html", str(tmp_path / "p.html")]) == 0
    assert (tmp_path / "p.html").stat().st_size > 1000
