"""Reliability of the commands (issue 14): bad input, file-system errors, signals, reuse of
an output folder. Every test here failed before its fix."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from exo_ilc.jobs import PLAYBACK, paper_job

EXO_ILC = str(Path(sys.executable).with_name("exo-ilc"))
REPO = Path(__file__).resolve().parents[1]
SHORT = "[run]\niterations = 2\nduration = 1.0\n"


def _cli(*args, cwd=None, timeout=300):
    """The real console script in a subprocess (for signals and C-level output)."""
    return subprocess.run(
        [EXO_ILC, *map(str, args)], capture_output=True, text=True, timeout=timeout, cwd=cwd
    )


@pytest.fixture
def cli(capsys):
    """``exo-ilc ARGS`` in this process (same code path as the console script, much faster)."""
    from exo_ilc.cli import main

    def run(*args, **_):
        capsys.readouterr()
        code = main([str(a) for a in args])
        out = capsys.readouterr()
        return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)

    return run


def _one_line(proc, needle, code=2):
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == code, proc.stderr
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


# --------------------------------------------------------------------------- defect 1
def test_a_scenario_with_its_own_urdf_finishes_the_run(tmp_path):
    """`[arm] urdf = FILE` outside --out: run.json, trajectories and playback are written."""
    urdf = REPO / "urdf" / "exo_arm.urdf"
    (tmp_path / "s.toml").write_text(SHORT + f'[arm]\nurdf = "{urdf}"\n')
    out = tmp_path / "run"
    outcome = paper_job(out, config=tmp_path / "s.toml", progress=False)
    assert not outcome.interrupted
    run = json.loads((out / "run.json").read_text())
    assert run["urdf"]["nominal"] == str(urdf)
    traj = np.load(out / "trajectories.npz", allow_pickle=False)
    assert str(traj["nonlinear_urdf"]) == str(urdf)  # outside the run folder: absolute
    assert (out / PLAYBACK).stat().st_size > 10_000


# --------------------------------------------------------------------------- defect 8
def test_pinocchio_functions_name_the_function_and_the_argument():
    """mass_matrix on a batch said "the other arguments are single states"; computed_torque
    with NaN in u named qdd."""
    from exo_ilc.dynamics.rigid_body import ArmModel, computed_torque, mass_matrix
    from exo_ilc.errors import ExoIlcInputError

    arm = ArmModel.load(REPO / "urdf" / "exo_arm.urdf")
    data = arm.workspace()
    with pytest.raises(ExoIlcInputError, match=r"mass_matrix: q must be one state of shape \(3,\)"):
        mass_matrix(arm, data, np.zeros((5, 3)))
    with pytest.raises(ExoIlcInputError, match=r"^u contains NaN"):
        computed_torque(arm, data, np.zeros(3), np.zeros(3), [np.nan, 0.0, 0.0])


def test_reference_csv_errors_name_the_file(cli, tmp_path):
    """NaN in a reference CSV did not name the file; an empty one printed a numpy warning
    and said "got 1 columns"."""
    (tmp_path / "nan.csv").write_text("0,0,0,0\n0.5,nan,0,0\n1,0,0,0\n")
    (tmp_path / "empty.csv").write_text("# t, q1, q2, q3\n")
    for name, needle in (
        ("nan.csv", "nan.csv': line 2 (sample 1), column q1: nan is not a finite number"),
        ("empty.csv", "empty.csv': no data rows"),
    ):
        (tmp_path / "s.toml").write_text(f'[reference]\ntype = "file"\nfile = "{name}"\n')
        proc = cli("paper", "--out", tmp_path / "o", "--config", tmp_path / "s.toml")
        _one_line(proc, needle)
        assert "Warning" not in proc.stderr
        assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- defect 5
@pytest.mark.parametrize("command", ["paper", "study", "compare"])
@pytest.mark.parametrize("value", ["0", "1000000000"])
def test_cli_iterations_obey_the_scenario_range(cli, tmp_path, command, value):
    """--iterations skipped the [1, 100000] range of run.iterations (10^9 ran for hours);
    --iterations 0 did not name the option and left out/urdf behind."""
    proc = cli(command, "--out", tmp_path / "o", "--iterations", value, timeout=120)
    _one_line(proc, f"--iterations: run.iterations: {value} is outside [1, 100000]")
    assert not (tmp_path / "o").exists()


def test_samples_per_trial_are_bounded(cli, tmp_path):
    """duration / dt was unbounded: a 268 GiB allocation and a traceback."""
    (tmp_path / "s.toml").write_text("[run]\nduration = 3600.0\ndt = 1e-6\n")
    proc = cli("paper", "--out", tmp_path / "o", "--config", tmp_path / "s.toml")
    _one_line(proc, "samples per trial, more than 1,000,000")
    assert not (tmp_path / "o").exists()


def test_a_reference_beyond_the_safety_bound_is_refused(cli, tmp_path):
    """A reference of 1e6 rad ran 0 iterations and exited 0."""
    t = np.linspace(0.0, 1.0, 1001)
    rows = np.column_stack([t, 1e6 * t, 0 * t, 0 * t])
    np.savetxt(tmp_path / "far.csv", rows, delimiter=",")
    (tmp_path / "s.toml").write_text('[reference]\ntype = "file"\nfile = "far.csv"\n')
    proc = cli("paper", "--out", tmp_path / "o", "--config", tmp_path / "s.toml")
    _one_line(proc, "beyond safety.max_abs_q = 20: no trial could complete")


def test_a_run_that_completes_no_iteration_is_an_error(cli, tmp_path):
    """The paper's law without feedback leaves a 2 rad safety bound during trial 1."""
    (tmp_path / "s.toml").write_text(
        SHORT
        + 'plants = ["linearized"]\n[law]\ntype = "sgn_pdd2_open_loop"\n'
        + "[safety]\nmax_abs_q = 2.0\n"
    )
    proc = cli("paper", "--out", tmp_path / "o", "--config", tmp_path / "s.toml", "--no-progress")
    _one_line(proc, "the linearized plant completed no iteration (iteration 1:")
    run = json.loads((tmp_path / "o" / "run.json").read_text())  # what happened is kept
    assert run["iterations_completed"] == {"linearized": 0}


def test_compare_rows_say_why_a_run_stopped():
    from exo_ilc.scenario import load_scenario
    from exo_ilc.sim.compare import COMPARE_COLUMNS, compare, compare_csv

    config = load_scenario().config
    config["run"]["duration"] = 1.0
    config["safety"]["max_abs_q"] = 2.0
    results = compare(
        ("pd_type", "sgn_pdd2_open_loop"), ("nominal",), 2, workers=1, progress=False, config=config
    )
    rows = list(csv.DictReader(compare_csv(results, 1e-3).splitlines()))
    assert COMPARE_COLUMNS[-1] == "stopped" and COMPARE_COLUMNS[:9] == (
        "law",
        "scenario",
        "plant",
        "iterations_to_tol_j1",
        "iterations_to_tol_j2",
        "iterations_to_tol_j3",
        "final_max_abs_error",
        "monotonic",
        "peak_abs_input",
    )
    assert rows[0]["law"] == "pd_type" and rows[0]["stopped"] == ""
    assert rows[1]["stopped"].startswith("iteration 1:") and "bound" in rows[1]["stopped"]


# --------------------------------------------------------------------------- defect 4
@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("small") / "run"
    cfg = out.parent / "s.toml"
    cfg.write_text(SHORT)
    paper_job(out, config=cfg, progress=False, playback=False)
    return out


def _mount_tmpfs(path: Path, options: str) -> bool:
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
    if not _mount_tmpfs(mnt, "size=64k"):
        pytest.skip("needs root and tmpfs mounts for a real full disk")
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
    if not _mount_tmpfs(ro, "size=64k"):
        pytest.skip("root ignores permissions: needs tmpfs mounts for a read-only folder")
    (ro / "arm.html").write_text("earlier")
    subprocess.run(["mount", "-o", "remount,ro", str(ro)], check=True)
    yield ro
    subprocess.run(["umount", str(ro)], check=True)


def _places(tmp_path, full=None, ro=None):
    (tmp_path / "a_file").write_text("x")
    places = {
        "a file": (tmp_path / "a_file", "exists and is not a"),
        "under a file": (tmp_path / "a_file" / "sub", "Not a directory"),
        "/proc": (Path("/proc/exo-ilc-test/sub"), "/proc/exo-ilc-test"),
    }
    if full is not None:
        places["full disk"] = (full / "sub", "No space left on device")
    if ro is not None:
        places["read-only"] = (
            ro / "sub",
            "Read-only file system" if os.geteuid() == 0 else "Permission denied",
        )
    return places


@pytest.mark.parametrize("where", ["a file", "under a file", "/proc"])
def test_out_that_cannot_be_written_is_one_line_exit_2(cli, tmp_path, where):
    target, needle = _places(tmp_path)[where]
    proc = cli("paper", "--out", target, "--iterations", "1", "--no-progress")
    _one_line(proc, needle)
    assert str(target if where != "/proc" else "/proc/exo-ilc-test") in proc.stderr
    assert (tmp_path / "a_file").read_text() == "x"


def test_out_on_a_full_disk_or_read_only_is_one_line_exit_2(cli, tmp_path, full_disk, small_run):
    proc = cli(
        "paper",
        "--out",
        full_disk / "run",
        "--config",
        small_run.parent / "s.toml",
        "--no-progress",
    )
    _one_line(proc, "No space left on device")
    assert str(full_disk / "run") in proc.stderr
    # play --html on the full disk: the earlier file is intact, no temporary file is left
    proc = cli("play", small_run, "--html", full_disk / "arm.html")
    _one_line(proc, f"{full_disk / 'arm.html'}: No space left on device")
    assert (full_disk / "arm.html").read_text() == "earlier"
    assert not [p for p in full_disk.iterdir() if p.name.startswith(".arm.html")]


def test_play_html_into_bad_places_is_one_line_exit_2(cli, tmp_path, read_only, small_run):
    places = _places(tmp_path, ro=read_only)
    places["a file"] = (tmp_path, "exists and is not a regular file")  # --html names a folder
    for where, (target, needle) in places.items():
        html = target if where == "a file" else target / "arm.html"
        proc = cli("play", small_run, "--html", html)
        _one_line(proc, needle)
    proc = cli("paper", "--out", read_only / "run", "--iterations", "1")
    _one_line(proc, str(read_only / "run"))
    assert (read_only / "arm.html").read_text() == "earlier"
    assert (tmp_path / "a_file").read_text() == "x"


def test_atomic_write_never_replaces_a_device(tmp_path):
    """As root, renaming over /dev/full would replace the device with a file: anything that
    is not a regular file is refused (checked on a FIFO, which is safe to break)."""
    from exo_ilc.io import atomic_write_bytes

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(FileExistsError, match="not a regular file"):
        atomic_write_bytes(fifo, b"x")
    assert fifo.is_fifo()
    with pytest.raises(FileExistsError):
        atomic_write_bytes(tmp_path, b"x")  # a folder


# --------------------------------------------------------------------------- defect 6
def test_out_that_is_not_an_exo_ilc_run_is_refused(cli, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    for command in ("paper", "study", "compare"):
        proc = cli(command, "--out", mine, "--iterations", "1")
        _one_line(proc, "is not empty and was not written by exo-ilc")
    assert [p.name for p in mine.iterdir()] == ["thesis.tex"]


def test_reusing_out_replaces_the_previous_run_completely(tmp_path):
    """Old figures of a plant no longer run stayed beside the new ones."""
    from exo_ilc.io import RUN_MARKER, read_run_marker

    out = tmp_path / "run"
    (tmp_path / "both.toml").write_text(SHORT)
    (tmp_path / "lin.toml").write_text(SHORT + 'plants = ["linearized"]\n')
    paper_job(out, config=tmp_path / "both.toml", progress=False, playback=False)
    assert (out / "fig7_nonlinear.png").is_file()
    (out / "notes.txt").write_text("mine")  # not the run's: left alone
    paper_job(out, config=tmp_path / "lin.toml", progress=False, playback=False)
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if "nonlinear" in n], names
    assert "fig7_linearized.png" in names and "notes.txt" in names
    assert ".exo-ilc-previous" not in names and RUN_MARKER in names
    marker = read_run_marker(out)
    assert marker["kind"] == "paper" and marker["complete"] is True
    assert set(marker["files"]) == set(names) - {RUN_MARKER, "notes.txt"}
    run = json.loads((out / "run.json").read_text())
    assert run["kind"] == "exo-ilc paper" and list(run["iterations_completed"]) == ["linearized"]


# --------------------------------------------------------------------------- defect 3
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
from exo_ilc.sim.plants import NonlinearPlant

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


def test_sigterm_keeps_what_was_done_and_exits_143(tmp_path):
    """SIGTERM had no handler: every completed iteration was lost."""
    proc, out, flag = _start_paper(tmp_path)
    _wait_for(flag, proc, seconds=600)  # a cold numba cache compiles for a minute
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 143, stderr
    assert stderr.strip().splitlines() == [
        "exo-ilc: interrupted (SIGTERM): the outputs hold the iterations completed so far"
    ]
    _check_complete_run(out, lambda n: 0 < n < 3 * 100000)


def test_a_signal_outside_the_trial_keeps_the_completed_iterations(tmp_path):
    """Landing in the law's update or the bookkeeping, the signal once lost every iteration."""
    proc, out, _ = _start_paper(tmp_path, mode="in-update")
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 143, stderr
    assert stderr.strip().splitlines() == [
        "exo-ilc: interrupted (SIGTERM): the outputs hold the iterations completed so far"
    ]
    _check_complete_run(out, lambda n: n == 3)  # one iteration, three joints
    run = json.loads((out / "run.json").read_text())
    assert run["stopped"]["nonlinear"] == "interrupted by the user during iteration 2"


def test_a_second_signal_while_writing_does_not_corrupt_the_outputs(tmp_path):
    """A second Ctrl-C while the figures were written once ended in a matplotlib traceback."""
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
