"""``exo-ilc paper``: bad input, outputs that cannot be written, and signals.

Bad input and unwritable outputs end in one line on stderr, exit 2, and nothing written; a
SIGINT / SIGTERM keeps the iterations completed so far, says so, and exits 130 / 143.
"""

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from exo_ilc.studies.paper import PLAYBACK
from tests.support.cli import assert_one_line
from tests.support.outputs import SHORT, places


def test_reference_csv_errors_name_the_file(cli, tmp_path):
    """A NaN in a reference CSV names the file, line, sample and column; a file with no data
    rows says so, without a numpy warning."""
    (tmp_path / "nan.csv").write_text("0,0,0,0\n0.5,nan,0,0\n1,0,0,0\n")
    (tmp_path / "empty.csv").write_text("# t, q1, q2, q3\n")
    for name, needle in (
        ("nan.csv", "nan.csv': line 2 (sample 1), column q1: nan is not a finite number"),
        ("empty.csv", "empty.csv': no data rows"),
    ):
        (tmp_path / "s.toml").write_text(f'[reference]\ntype = "file"\nfile = "{name}"\n')
        proc = cli("paper", "--out", tmp_path / "o", "--config", tmp_path / "s.toml")
        assert_one_line(proc, needle)
        assert "Warning" not in proc.stderr
        assert not (tmp_path / "o").exists()


def test_samples_per_trial_are_bounded(cli, tmp_path):
    """duration / dt above a million samples is refused before anything is allocated."""
    (tmp_path / "s.toml").write_text("[run]\nduration = 3600.0\ndt = 1e-6\n")
    proc = cli("paper", "--out", tmp_path / "o", "--config", tmp_path / "s.toml")
    assert_one_line(proc, "samples per trial, more than 1,000,000")
    assert not (tmp_path / "o").exists()


def test_a_reference_beyond_the_safety_bound_is_refused(cli, tmp_path):
    """A reference of 1e6 rad, beyond safety.max_abs_q, is an error, not a run of 0 iterations."""
    t = np.linspace(0.0, 1.0, 1001)
    rows = np.column_stack([t, 1e6 * t, 0 * t, 0 * t])
    np.savetxt(tmp_path / "far.csv", rows, delimiter=",")
    (tmp_path / "s.toml").write_text('[reference]\ntype = "file"\nfile = "far.csv"\n')
    proc = cli("paper", "--out", tmp_path / "o", "--config", tmp_path / "s.toml")
    assert_one_line(proc, "beyond safety.max_abs_q = 20: no trial could complete")


def test_a_run_that_completes_no_iteration_is_an_error(cli, tmp_path):
    """The paper's law without feedback leaves a 2 rad safety bound during trial 1: exit 2,
    and run.json keeps what happened."""
    (tmp_path / "s.toml").write_text(
        SHORT
        + 'plants = ["linearized"]\n[law]\ntype = "sgn_pdd2_open_loop"\n'
        + "[safety]\nmax_abs_q = 2.0\n"
    )
    proc = cli("paper", "--out", tmp_path / "o", "--config", tmp_path / "s.toml", "--no-progress")
    assert_one_line(proc, "the linearized plant completed no iteration (iteration 1:")
    run = json.loads((tmp_path / "o" / "run.json").read_text())  # what happened is kept
    assert run["iterations_completed"] == {"linearized": 0}


@pytest.mark.parametrize("where", ["a file", "under a file", "/proc"])
def test_out_that_cannot_be_written_is_one_line_exit_2(cli, tmp_path, where):
    """--out on a file, under a file, or in /proc: one line naming the path, exit 2."""
    target, needle = places(tmp_path)[where]
    proc = cli("paper", "--out", target, "--iterations", "1", "--no-progress")
    assert_one_line(proc, needle)
    assert str(target if where != "/proc" else "/proc/exo-ilc-test") in proc.stderr
    assert (tmp_path / "a_file").read_text() == "x"


@pytest.mark.slow
def test_out_on_a_full_disk_or_read_only_is_one_line_exit_2(cli, tmp_path, full_disk, small_run):
    """paper --out and play --html on a full disk: one line, exit 2; the earlier file is
    intact and no temporary file is left."""
    proc = cli(
        "paper",
        "--out",
        full_disk / "run",
        "--config",
        small_run.parent / "s.toml",
        "--no-progress",
    )
    assert_one_line(proc, "No space left on device")
    assert str(full_disk / "run") in proc.stderr
    # play --html on the full disk: the earlier file is intact, no temporary file is left
    proc = cli("play", small_run, "--html", full_disk / "arm.html")
    assert_one_line(proc, f"{full_disk / 'arm.html'}: No space left on device")
    assert (full_disk / "arm.html").read_text() == "earlier"
    assert not [p for p in full_disk.iterdir() if p.name.startswith(".arm.html")]


def _wait_for(path: Path, proc, seconds=120):
    deadline = time.time() + seconds
    while time.time() < deadline and not path.exists():
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)


def _check_complete_run(out: Path, nonlinear_rows):
    from PIL import Image

    from exo_ilc.io import read_run_marker, read_trajectories

    with open(out / "metrics.csv") as fh:
        rows = list(csv.reader(fh))[1:]
    nl = [r for r in rows if r[0] == "nonlinear"]
    assert nonlinear_rows(len(nl)), len(nl)
    run = json.loads((out / "run.json").read_text())
    assert "interrupted" in run["stopped"]["nonlinear"]
    for png in out.glob("*.png"):
        with Image.open(png) as im:
            im.verify()  # a complete PNG
    traj = read_trajectories(out)
    assert traj.plants["nonlinear"].q.shape[0] >= 1
    assert (out / PLAYBACK).read_text().rstrip().endswith("</html>")
    assert read_run_marker(out)["complete"] is True
    assert not list(out.glob(".*.tmp")) and not (out / ".exo-ilc-previous").exists()


# Far more iterations than can run before the signal, whatever the engine's speed.
NONLINEAR_ONLY = '[run]\niterations = 100000\nduration = 2.0\nplants = ["nonlinear"]\n'

# ``exo-ilc paper`` as the console script runs it, observed from inside: the test sends its
# signal once an iteration has completed (the second trial starts), however long the kernels
# take to compile or load on this machine; or (``in-update``) the process signals itself while
# the law computes the second update, outside the trial.
PAPER_DRIVER = r"""
import os, signal, sys
from pathlib import Path
from exo_ilc.cli import main
from exo_ilc.control.sgn_pdd2 import SgnPDD2
from exo_ilc.sim.nonlinear import NonlinearPlant

mode, flag, calls = sys.argv[1], Path(sys.argv[2]), {"trial": 0, "update": 0}
run_trial, update = NonlinearPlant.run_trial, SgnPDD2.update

def observed_trial(self, *args, **kwargs):
    calls["trial"] += 1
    if calls["trial"] == 2:
        flag.touch()
    return run_trial(self, *args, **kwargs)

def observed_update(self, trial):
    calls["update"] += 1
    if mode == "in-update" and calls["update"] == 2:
        os.kill(os.getpid(), signal.SIGTERM)
    return update(self, trial)

NonlinearPlant.run_trial, SgnPDD2.update = observed_trial, observed_update
sys.exit(main(sys.argv[3:]))
"""


def _start_paper(tmp_path, mode="observe"):
    out = tmp_path / "run"
    (tmp_path / "s.toml").write_text(NONLINEAR_ONLY)
    flag = tmp_path / "one-iteration-done"
    args = ["paper", "--out", str(out), "--config", str(tmp_path / "s.toml"), "--no-progress"]
    proc = subprocess.Popen(
        [sys.executable, "-c", PAPER_DRIVER, mode, str(flag), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    return proc, out, flag


@pytest.mark.slow
def test_sigterm_keeps_what_was_done_and_exits_143(tmp_path):
    """SIGTERM after an iteration: the outputs hold the iterations done, one line, exit 143."""
    proc, out, flag = _start_paper(tmp_path)
    _wait_for(flag, proc, seconds=600)  # a cold numba cache compiles for a minute
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 143, stderr
    assert stderr.strip().splitlines() == [
        "exo-ilc: interrupted (SIGTERM): the outputs hold the iterations completed so far"
    ]
    _check_complete_run(out, lambda n: 0 < n < 3 * 100000)


@pytest.mark.slow
def test_a_signal_outside_the_trial_keeps_the_completed_iterations(tmp_path):
    """A signal in the law's update (outside the trial) keeps the iterations completed."""
    proc, out, _ = _start_paper(tmp_path, mode="in-update")
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 143, stderr
    assert stderr.strip().splitlines() == [
        "exo-ilc: interrupted (SIGTERM): the outputs hold the iterations completed so far"
    ]
    _check_complete_run(out, lambda n: n == 3)  # one iteration, three joints
    run = json.loads((out / "run.json").read_text())
    assert run["stopped"]["nonlinear"] == "interrupted by the user during iteration 2"


@pytest.mark.slow
def test_a_second_signal_while_writing_does_not_corrupt_the_outputs(tmp_path):
    """More signals while the outputs are written: the first decides, no traceback, and the
    outputs are complete."""
    proc, out, flag = _start_paper(tmp_path)
    _wait_for(flag, proc, seconds=600)
    proc.send_signal(signal.SIGINT)
    _wait_for(out / "metrics.csv", proc)  # the final writes have begun
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGTERM):
        if proc.poll() is not None:
            break
        proc.send_signal(sig)
        time.sleep(0.05)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr  # the first signal decides
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1
    _check_complete_run(out, lambda n: 0 < n < 3 * 100000)
