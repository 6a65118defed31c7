"""Options shared by the commands that run a scenario (``paper``, ``study``, ``compare``)."""

import pytest

from tests.support.cli import assert_one_line


@pytest.mark.parametrize("command", ["paper", "study", "compare"])
@pytest.mark.parametrize("value", ["0", "1000000000"])
def test_cli_iterations_obey_the_scenario_range(cli, tmp_path, command, value):
    """--iterations obeys the [1, 100000] range of run.iterations, names the option, and
    leaves nothing behind."""
    proc = cli(command, "--out", tmp_path / "o", "--iterations", value, timeout=120)
    assert_one_line(proc, f"--iterations: run.iterations: {value} is outside [1, 100000]")
    assert not (tmp_path / "o").exists()


def test_out_that_is_not_an_exo_ilc_run_is_refused(cli, tmp_path):
    """A non-empty --out that exo-ilc did not write is refused and left as it was."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    for command in ("paper", "study", "compare"):
        proc = cli(command, "--out", mine, "--iterations", "1")
        assert_one_line(proc, "is not empty and was not written by exo-ilc")
    assert [p.name for p in mine.iterdir()] == ["thesis.tex"]
