"""The command line as a whole: help, `exo-ilc laws`, option checks shared by the commands."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from tests.support.cli import REPO, assert_one_line, run_cli

COMMANDS = ("paper", "compare", "study", "cohort", "analyze", "laws", "session", "play", "urdf")
COMMANDS += ("info",)


def test_top_level_help_lists_every_command_with_one_line(capsys):
    proc = run_cli(capsys, "--help")
    assert proc.returncode == 0
    listed = {
        line.split()[0]
        for line in proc.stdout.splitlines()
        if line.startswith("    ") and not line.startswith("     ")
    }
    assert set(COMMANDS) <= listed, proc.stdout
    assert "130 / 143" in proc.stdout  # the exit codes are documented


def test_every_command_has_its_own_help(capsys):
    for name in COMMANDS:
        proc = run_cli(capsys, name, "--help")
        assert proc.returncode == 0 and f"usage: exo-ilc {name}" in proc.stdout, name


def test_laws_lists_every_registered_law_with_its_parameters(capsys):
    from exo_ilc.control.registry import REGISTRY

    proc = run_cli(capsys, "laws")
    assert proc.returncode == 0, proc.stderr
    heads = [ln.split(":")[0] for ln in proc.stdout.splitlines() if ln and not ln[0].isspace()]
    assert set(REGISTRY) <= set(heads)
    pd_type = proc.stdout.split("\npd_type:", 1)[1].split("\n")[:3]
    assert pd_type[1:] == [
        "    gp = kp  [0, 1e+06], per joint",
        "    gd = kv  [0, 1e+06], per joint",
    ]
    assert "\n    q = 1  (0, 1e+12]" in proc.stdout  # norm_optimal's weight and its range


def test_laws_reads_a_spec_by_whichever_fields_it_has():
    """A spec with ``description`` and plain ``defaults`` is listed as well as a LawSpec."""
    from exo_ilc.cli.laws import describe_law, laws_text

    newer = SimpleNamespace(name="x", description="one  line", defaults={"gain": 0.5})
    assert describe_law(newer) == ("x", "one line", [("gain", "0.5", "")])
    text = laws_text({"x": newer, "y": SimpleNamespace(name="y")})
    assert "x: one line\n    gain = 0.5" in text and "y\n    (no parameters)" in text


def test_the_paper_scenario_names_an_existing_command():
    from exo_ilc import cli

    toml = (REPO / "src" / "exo_ilc" / "scenarios" / "paper.toml").read_text()
    assert (
        "`exo-ilc laws`" in toml and "laws" in cli.COMMANDS and set(cli.COMMANDS) == set(COMMANDS)
    )


def test_seed_is_checked_alike_by_every_command(capsys, tmp_path):
    # a bad --laws too: the seed is checked first, when the line is parsed
    for command in ("compare", "cohort"):
        extra = ("--patients", "2") if command == "cohort" else ()
        proc = run_cli(
            capsys, command, "--out", tmp_path / "o", "--seed", "-5", "--laws", "bogus", *extra
        )
        assert_one_line(proc, "argument --seed: -5 is outside [0, 4294967295]")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["cohort", "--patients", "2", "--workers", "0"], "argument --workers: 0 is outside"),
        # with a missing --config: the unbounded command would stop there instead of running
        (["cohort", "--patients", "1000000000", "--config", "no.toml"], "--patients: 1000000000"),
        (
            ["cohort", "--patients", "2", "--laws", "pd_type,pd_type"],
            "--laws: law 'pd_type' is named twice",
        ),
        (["compare", "--laws", "pd_type,norm_optimal,pd_type"], "--laws: law 'pd_type' is named"),
        (["compare", "--scenarios", "nominal,nominal"], "--scenarios: scenario 'nominal' is named"),
        (["compare", "--laws", "pd_type,"], "--laws: unknown law ''"),
        (["study", "--workers", "-3"], "argument --workers: -3 is outside"),
    ],
)
def test_bad_options_are_one_line_before_anything_is_created(capsys, tmp_path, args, needle):
    proc = run_cli(capsys, *args, "--out", tmp_path / "D", "--no-progress")
    assert_one_line(proc, needle)
    assert not (tmp_path / "D").exists()


def test_cohort_help_states_the_bound_on_patients(capsys):
    from exo_ilc.cli.cohort import MAX_PATIENTS

    proc = run_cli(capsys, "cohort", "--help")
    assert f"1 to {MAX_PATIENTS:,}" in proc.stdout
