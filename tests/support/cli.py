"""``exo-ilc`` in this process (:func:`run_cli`) or as the console script (:data:`EXO_ILC`)."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from types import SimpleNamespace

from exo_ilc.cli import main

REPO = Path(__file__).resolve().parents[2]
EXO_ILC = str(Path(sys.executable).with_name("exo-ilc"))


def cli_env() -> dict:
    """Environment for the real console script: this tree's code first."""
    return {**os.environ, "PYTHONPATH": str(REPO / "src"), "MPLBACKEND": "Agg"}


def run_cli(capsys, *args) -> SimpleNamespace:
    """``exo-ilc ARGS`` in this process: returncode, stdout, stderr."""
    capsys.readouterr()
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)


def assert_one_line(proc, needle: str, code: int = 2) -> None:
    """Exit ``code`` and exactly one line on stderr that contains ``needle``."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == code, proc.stderr
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
