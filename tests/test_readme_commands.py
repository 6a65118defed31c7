"""Every ``sh`` block of the README runs as printed, in order, from a copy of the clone.

The copy holds the repository's files (tracked and not ignored), so the work tree stays clean.
Its ``.venv`` is this interpreter's (its ``bin`` linked, its demo stamp newer than
``pyproject.toml``): ``make demo`` then only runs the paper's scenario, and ``. .venv/bin/activate``
puts this ``exo-ilc`` on PATH; ``PYTHONPATH`` points at the work tree's ``src`` (the same code
as the copy's, with its compiled numba kernels cached). ``make test`` (what
runs this test) and ``make docs`` (a CI step of its own) are left out. The README's ``python``
block runs too. Slow: the blocks take a few minutes on 2 cores.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
SKIPPED = ("make test", "make docs")


def blocks(language: str) -> list[str]:
    """The README's fenced blocks of ``language``, in order."""
    return re.findall(rf"^```{language}\n(.*?)^```", README.read_text(), flags=re.S | re.M)


def _copy_repo(dest: Path) -> None:
    listed = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"],
        cwd=REPO, capture_output=True, check=True, text=True,
    ).stdout.split("\0")  # fmt: skip
    for name in filter(None, listed):
        src = REPO / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)


def test_the_readme_has_command_blocks():
    assert len(blocks("sh")) >= 5
    assert any("make demo" in b for b in blocks("sh"))


@pytest.mark.slow
@pytest.mark.timeout(3600)  # every block in turn: about 10 minutes on 2 cores, more when shared
def test_every_sh_block_of_the_readme_runs_as_printed(tmp_path):
    if shutil.which("git") is None or shutil.which("make") is None:
        pytest.skip("needs git and make")
    clone = tmp_path / "clone"
    clone.mkdir()
    _copy_repo(clone)
    venv = clone / ".venv"
    venv.mkdir()
    (venv / "bin").symlink_to(Path(sys.executable).parent)
    future = time.time() + 3600
    for stamp in (".demo-stamp", ".installed-stamp"):
        (venv / stamp).touch()
        os.utime(venv / stamp, (future, future))
    # The package of the work tree (the copy's is the same): its numba cache is warm.
    env = {**os.environ, "PYTHONPATH": str(REPO / "src"), "MPLBACKEND": "Agg"}
    env.pop("EXO_ILC_EXECUTED_NOTEBOOKS", None)
    for block in blocks("sh"):
        lines = [ln for ln in block.splitlines() if not ln.strip().startswith(SKIPPED)]
        script = "set -e\n. .venv/bin/activate\n" + "\n".join(lines) + "\n"
        proc = subprocess.run(
            ["bash", "-c", script], cwd=clone, env=env, capture_output=True, text=True,
            timeout=900,
        )  # fmt: skip
        assert proc.returncode == 0, (
            f"{block}\nstdout:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
        )
    for block in blocks("python"):
        proc = subprocess.run(
            [sys.executable, "-c", block], cwd=clone, env=env, capture_output=True, text=True,
            timeout=900,
        )  # fmt: skip
        assert proc.returncode == 0, f"{block}\n{proc.stderr[-3000:]}"
    assert (clone / "runs" / "paper" / "summary.md").exists()
