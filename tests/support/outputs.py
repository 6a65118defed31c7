"""Fixtures of the commands that write an output folder (tests/conftest.py provides them).

``cli`` runs ``exo-ilc ARGS`` in this process; ``small_run`` is a finished two-iteration
``paper`` run to play back; ``full_disk`` and ``read_only`` are folders that cannot be written
(a 64 KiB tmpfs, a read-only folder), each holding an earlier file ``arm.html``;
:func:`places` names the places a command cannot write to, with the words its error says.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from tests.support.cli import run_cli
from tests.support.machine import need

#: A short scenario: two iterations of one second.
SHORT = "[run]\niterations = 2\nduration = 1.0\n"


@pytest.fixture
def cli(capsys):
    """``exo-ilc ARGS`` in this process (same code path as the console script, much faster)."""

    def run(*args, **_):
        return run_cli(capsys, *args)

    return run


@pytest.fixture(scope="session")
def small_run(tmp_path_factory):
    """A finished ``paper`` run of :data:`SHORT` (no playback); its scenario is ``../s.toml``.

    Made once for the whole run: the tests that take it only read it.
    """
    from exo_ilc.studies.paper import paper_job

    out = tmp_path_factory.mktemp("small") / "run"
    cfg = out.parent / "s.toml"
    cfg.write_text(SHORT)
    paper_job(out, config=cfg, progress=False, playback=False)
    return out


@pytest.fixture(scope="session")
def paper_run(tmp_path_factory):
    """A finished ``paper`` run of the paper's scenario, 3 iterations (1 and 3 kept), with its
    playback: the job's result and its folder.

    Made once for the whole run: the tests that take it only read it.
    """
    from exo_ilc.studies.paper import paper_job

    out = tmp_path_factory.mktemp("paper3") / "run"
    return paper_job(out, iterations=3, progress=False), out


def mount_tmpfs(path: Path, options: str) -> bool:
    """Mount a tmpfs with ``options`` on ``path`` (made if missing); False unless root."""
    path.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        return False
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True
    )
    return proc.returncode == 0


@pytest.fixture
def full_disk(tmp_path):
    """A 64 KiB tmpfs (ENOSPC after that), with an earlier file in it."""
    mnt = tmp_path / "full"
    need("tmpfs mounts", mount_tmpfs(mnt, "size=64k"), "root, and mount allowed: a real full disk")
    (mnt / "arm.html").write_text("earlier")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=True)


@pytest.fixture
def read_only(tmp_path):
    """A folder nobody can write, with an earlier file in it."""
    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() != 0:
        (ro / "arm.html").write_text("earlier")
        ro.chmod(0o555)
        yield ro
        ro.chmod(0o755)
        return
    # root ignores permissions: only a read-only mount refuses it
    need("tmpfs mounts", mount_tmpfs(ro, "size=64k"), "mount allowed: a read-only folder for root")
    (ro / "arm.html").write_text("earlier")
    subprocess.run(["mount", "-o", "remount,ro", str(ro)], check=True)
    yield ro
    subprocess.run(["umount", str(ro)], check=True)


def places(tmp_path, full=None, ro=None) -> dict:
    """Places that cannot be written: name -> (path, words of the error); makes ``a_file``."""
    (tmp_path / "a_file").write_text("x")
    found = {
        "a file": (tmp_path / "a_file", "exists and is not a"),
        "under a file": (tmp_path / "a_file" / "sub", "Not a directory"),
        "/proc": (Path("/proc/exo-ilc-test/sub"), "/proc/exo-ilc-test"),
    }
    if full is not None:
        found["full disk"] = (full / "sub", "No space left on device")
    if ro is not None:
        found["read-only"] = (
            ro / "sub",
            "Read-only file system" if os.geteuid() == 0 else "Permission denied",
        )
    return found
