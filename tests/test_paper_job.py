"""The main job: the paper's claims with the default options, and the files it writes."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exo_ilc.config.scenario import load_scenario
from exo_ilc.report.metrics import METRICS_COLUMNS
from exo_ilc.studies.paper import run_scenario
from tests.support.cli import run_cli

EXO_ILC = str(Path(sys.executable).with_name("exo-ilc"))


@pytest.fixture(scope="module")
def linearized_default(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("lin")
    (tmp / "lin.toml").write_text('[run]\nplants = ["linearized"]\n')
    return run_scenario(load_scenario(tmp / "lin.toml"), tmp, progress=False).runs["linearized"]


def test_default_options_meet_the_papers_claim(linearized_default):
    err = linearized_default.records["max_abs_error"]
    assert err.shape == (100, 3)
    assert np.all(err[49] < 2e-3), err[49]  # the requirement met by iteration 50
    assert np.all(err[49] < err[0] / 10)  # the error falls over the iterations
    # ... and stays in a band: the sign-based law does not drift away afterwards
    assert np.all(err[50:].max(axis=0) < 5e-3)


@pytest.mark.slow
def test_job_writes_every_output(paper_run):
    out, run_dir = paper_run  # paper_job(..., iterations=3)
    assert not out.interrupted
    for plant in ("linearized", "nonlinear"):
        for fig in ("fig6", "fig7", "fig8", "fig9"):
            for ext in ("png", "svg"):
                assert (run_dir / f"{fig}_{plant}.{ext}").stat().st_size > 1000
    with open(run_dir / "metrics.csv") as fh:
        rows = list(csv.reader(fh))
    # the paper's law records its schedule values after the error records
    assert tuple(rows[0]) == (*METRICS_COLUMNS[:6], "M", "M1", "M2", *METRICS_COLUMNS[6:])
    assert len(rows) == 1 + 2 * 3 * 3
    assert {r[0] for r in rows[1:]} == {"linearized", "nonlinear"}
    assert [int(r[1]) for r in rows[1:4]] == [1, 1, 1] and [int(r[2]) for r in rows[1:4]] == [
        1,
        2,
        3,
    ]
    run = json.loads((run_dir / "run.json").read_text())
    assert run["config"]["feedback"]["kp"] == [10.0, 25.0, 2.0]
    # the law as it ran: the paper's M' with its hole filled from the band below (hole = lower)
    assert run["law"]["M1"][0]["values"] == [0.01, 0.05, 0.05, 0.09]
    assert "pin" in run["versions"] and run["iterations_completed"]["nonlinear"] == 3
    summary = (run_dir / "summary.md").read_text()
    assert "| linearized | 1 |" in summary and "| nonlinear | 3 |" in summary
    traj = np.load(run_dir / "trajectories.npz", allow_pickle=False)
    assert traj["nonlinear_q"].shape == (2, 5001, 3)  # iterations 1 and 3 kept
    assert (run_dir / str(traj["nonlinear_urdf"])).is_file()


def _cli(*args):
    return subprocess.run([EXO_ILC, *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(
    "args,needle",
    [
        (["paper", "--out", "{tmp}/o", "--config", "{tmp}/missing.toml"], "not found"),
        (["paper", "--out", "{tmp}/o", "--config", "{tmp}/bad.toml"], "unknown key 'law.bse'"),
        (["urdf", "--out", "{tmp}/arm.urdf", "--body-mass", "-3"], "body mass"),
        (["urdf", "--out", "{tmp}/arm.xml"], "must end in .urdf"),
        (["info", "--urdf", "{tmp}/missing.urdf"], "not found"),
        (["paper"], "required"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys, args, needle):
    (tmp_path / "bad.toml").write_text('[law]\nbse = "total"\n')
    proc = run_cli(capsys, *[a.format(tmp=tmp_path) for a in args])
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr


@pytest.mark.slow
def test_cli_bad_input_through_the_console_script_is_one_line_exit_2(tmp_path):
    (tmp_path / "bad.toml").write_text('[law]\nbse = "total"\n')
    proc = _cli("paper", "--out", str(tmp_path / "o"), "--config", str(tmp_path / "bad.toml"))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "unknown key 'law.bse'" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "o").exists()


def test_cli_urdf_for_a_patient(tmp_path):
    proc = _cli("urdf", "--out", str(tmp_path / "p.urdf"), "--body-mass", "80", "--height", "1.8")
    assert proc.returncode == 0, proc.stderr
    assert "upper_arm 2.240 kg" in proc.stdout
    assert (tmp_path / "meshes" / "upper_arm.obj").is_file()


def test_cli_urdf_writes_the_seven_joint_arm_as_shipped(tmp_path):
    proc = _cli("urdf", "--out", str(tmp_path / "arm7.urdf"), "--joints", "7")
    assert proc.returncode == 0, proc.stderr
    assert "hand 0.300 kg" in proc.stdout
    shipped = Path(__file__).resolve().parents[1] / "urdf" / "exo_arm7.urdf"
    assert (tmp_path / "arm7.urdf").read_bytes() == shipped.read_bytes()


def test_option_study_runs_every_combination(tmp_path):
    from exo_ilc.studies.study import STUDY_OPTIONS, ambiguity_study, study_markdown

    s = load_scenario()
    s.config["run"]["iterations"] = 3
    rows = ambiguity_study(s, progress=False)
    assert len(rows) == 2 ** len(STUDY_OPTIONS)
    assert len({tuple(r[k] for k in STUDY_OPTIONS) for r in rows}) == len(rows)
    text = study_markdown(rows, s.paper_law().options, s.tolerance)
    assert "| base | total |" in text and "Default combination" in text


@pytest.mark.slow
def test_ctrl_c_keeps_what_was_done(tmp_path):
    """SIGINT during the nonlinear run: exit 130, and the outputs hold the iterations done.

    300 iterations on the Pinocchio engine (about 40 s, far more than the 8 s waited here; the
    compiled one may finish first) keep the nonlinear run going when the signal arrives, and
    8 s leave the linearized run (0.3 s, plus a first-call compile on a fresh machine) time to
    finish even on a loaded one.
    """
    import signal
    import time

    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            EXO_ILC,
            "paper",
            "--out",
            str(out),
            "--no-progress",
            "--engine",
            "pinocchio",
            "--iterations",
            "300",
        ],  # fmt: skip
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # The nonlinear plant's progress is invisible without bars: wait for its URDFs, then a bit.
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "urdf" / "patient").is_dir():
        time.sleep(0.2)
    time.sleep(8.0)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    with open(out / "metrics.csv") as fh:
        rows = list(csv.reader(fh))[1:]
    lin = [r for r in rows if r[0] == "linearized"]
    nl = [r for r in rows if r[0] == "nonlinear"]
    assert len(lin) == 900  # the linearized run was complete (300 iterations x 3 joints)
    assert 0 < len(nl) < 900  # the nonlinear one was cut short, and kept
    run = json.loads((out / "run.json").read_text())
    assert "interrupted" in run["stopped"]["nonlinear"]
    assert "STOPPED EARLY" in (out / "summary.md").read_text()


@pytest.mark.slow
def test_engine_option_reaches_the_plant_and_both_engines_agree(tmp_path, capsys):
    """--engine sets nonlinear.engine (recorded in run.json) and the two engines give the
    same errors (the compiled kernels are checked against Pinocchio in test_compiled_kernels.py).
    In this process: the console script's own runs are test_ctrl_c_keeps_what_was_done's."""
    rows = {}
    for engine in ("pinocchio", "compiled"):
        out = tmp_path / engine
        cfg = tmp_path / "short.toml"
        cfg.write_text('[run]\nduration = 1.0\nplants = ["nonlinear"]\n')
        proc = run_cli(
            capsys, "paper", "--out", out, "--config", cfg, "--iterations", "3",
            "--engine", engine, "--no-progress",
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        assert json.loads((out / "run.json").read_text())["config"]["nonlinear"]["engine"] == engine
        with open(out / "metrics.csv") as fh:
            rows[engine] = [float(r["max_abs_error"]) for r in csv.DictReader(fh)]
    np.testing.assert_allclose(rows["compiled"], rows["pinocchio"], rtol=1e-9)


@pytest.mark.slow
def test_run_json_records_the_reference_that_ran(tmp_path):
    """A 4 s reference file: run.json says 4 s (run.duration is the quintic's 5 s)."""
    from exo_ilc.reference import Reference
    from exo_ilc.studies.paper import paper_job

    ref = Reference.quintic([0.3, 0.2, 0.1], 4.0, 0.004)
    rows = "\n".join(
        ",".join(repr(float(x)) for x in (t, *q)) for t, q in zip(ref.t, ref.q, strict=True)
    )
    (tmp_path / "reach.csv").write_text("t,q1,q2,q3\n" + rows + "\n")  # with a header
    (tmp_path / "s.toml").write_text(
        '[run]\ndt = 0.004\niterations = 2\nplants = ["linearized"]\nkeep_iterations = [1]\n'
        '[reference]\ntype = "file"\nfile = "reach.csv"\n'
    )
    paper_job(tmp_path / "o", tmp_path / "s.toml", progress=False, playback=False)
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["reference"]["duration"] == pytest.approx(4.0)
    assert run["reference"]["samples"] == 1001 and run["reference"]["name"] == "reach"
    assert run["law"]["type"] == "sgn_pdd2"
