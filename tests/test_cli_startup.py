"""What ``exo-ilc`` imports before a command needs it: nothing heavy for ``--help``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

#: Modules no ``--help`` may import (a command imports them when it runs).
HEAVY = (
    "dask",
    "distributed",
    "matplotlib",
    "pinocchio",
    "mujoco",
    "numba",
    "scipy.signal",
    "exo_ilc.studies.cohort",
    "exo_ilc.control.registry",
)

_PROBE = """
import contextlib, io, json, sys
from exo_ilc.cli import main
for argv in json.loads(sys.argv[1]):
    with contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    assert code == 0, (argv, code)
heavy = json.loads(sys.argv[2])
print(json.dumps(sorted(m for m in heavy if m in sys.modules)))
"""


def _imported_by(argvs: list[list[str]]) -> list[str]:
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(argvs), json.dumps(HEAVY)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=True,
    )
    return json.loads(out.stdout)


def test_help_of_exo_ilc_and_of_every_command_imports_nothing_heavy():
    from exo_ilc.cli import COMMANDS

    argvs = [["--help"]] + [[c, "--help"] for c in COMMANDS]
    # (``session new --help`` names the default law, ``session simulate --help`` the
    # scenarios' mismatches: they read the registry and the scenarios, as they should)
    argvs += [["session", c, "--help"] for c in ("add", "status", "watch", "serve", "report")]
    assert _imported_by(argvs) == []


def test_help_names_the_defaults_the_commands_use(capsys):
    from exo_ilc.cli import main
    from exo_ilc.cli.cohort import HELP_DEFAULT_LAWS
    from exo_ilc.control.registry import DEFAULT_COHORT_LAWS
    from exo_ilc.session import DEFAULT_LAW

    assert HELP_DEFAULT_LAWS == DEFAULT_COHORT_LAWS
    assert main(["session", "new", "--help"]) == 0
    assert f"(default {DEFAULT_LAW})" in " ".join(capsys.readouterr().out.split())
    assert main(["cohort", "--help"]) == 0
    assert ",".join(DEFAULT_COHORT_LAWS) in "".join(capsys.readouterr().out.split())
    from exo_ilc.session.simulate import RIGID_MISMATCHES

    assert main(["session", "simulate", "--help"]) == 0
    assert ", ".join(RIGID_MISMATCHES) in " ".join(capsys.readouterr().out.split())


def test_lazy_help_is_formatted_only_when_shown():
    from exo_ilc.cli import LazyHelp

    calls = []
    text = LazyHelp(lambda: calls.append(1) or "default %(default)s")
    assert calls == []
    assert text % {"default": 3} == "default 3"
    assert calls == [1]
