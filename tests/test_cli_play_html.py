"""``exo-ilc play --html``: a page that cannot be written is one line, exit 2, nothing replaced."""

import pytest

from tests.support.cli import assert_one_line
from tests.support.outputs import places


@pytest.mark.slow
def test_play_html_into_bad_places_is_one_line_exit_2(cli, tmp_path, read_only, small_run):
    """--html on a folder, under a file, in /proc or in a read-only folder: one line, exit 2;
    the earlier files are intact (and paper --out in the read-only folder names it)."""
    found = places(tmp_path, ro=read_only)
    found["a file"] = (tmp_path, "exists and is not a regular file")  # --html names a folder
    for where, (target, needle) in found.items():
        html = target if where == "a file" else target / "arm.html"
        proc = cli("play", small_run, "--html", html)
        assert_one_line(proc, needle)
    proc = cli("paper", "--out", read_only / "run", "--iterations", "1")
    assert_one_line(proc, str(read_only / "run"))
    assert (read_only / "arm.html").read_text() == "earlier"
    assert (tmp_path / "a_file").read_text() == "x"
