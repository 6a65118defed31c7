"""The task runner on a real Dask cluster: `dask scheduler` and `dask worker` as processes.

Everything binds to 127.0.0.1 on free ports; every process started here is killed in a
finally block. The cohort is tiny (a 1 s reference at 5 ms, 6 patients x 2 laws, 4 trials).
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from exo_ilc.config.scenario import load_scenario
from exo_ilc.parallel.runner import Task, TaskStore, run_tasks
from exo_ilc.sim.patients import VirtualPatient, draw_patients
from exo_ilc.studies.cohort import CohortSettings, cohort_tasks, run_cohort
from exo_ilc.studies.compare import compare

#: Every test here talks to a Dask scheduler (a real cluster, or a stand-in that is not).
pytestmark = pytest.mark.dask

SRC = Path(__file__).resolve().parents[1] / "src"
BIN = Path(sys.executable).parent
LAWS = ("pd_type", "norm_optimal")
PATIENTS, ITERATIONS, SEED = 6, 4, 5
TOTAL = PATIENTS * len(LAWS)


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(SRC)}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen, sig=signal.SIGTERM) -> None:
    """Signal the process group of ``proc`` (its own session), then make sure it is gone."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, sig)
        proc.wait(timeout=10)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        pass
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=10)


class Cluster:
    """A scheduler and workers started as separate processes (each in its own session)."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.address = f"tcp://127.0.0.1:{_free_port()}"
        self.procs: list[subprocess.Popen] = []

    def _start(self, args, log: str) -> subprocess.Popen:
        with open(self.tmp / log, "w") as fh:
            proc = subprocess.Popen(
                [str(BIN / "dask"), *args],
                stdout=fh,
                stderr=subprocess.STDOUT,
                env=_env(),
                start_new_session=True,
                cwd=self.tmp,
            )
        self.procs.append(proc)
        return proc

    def start_scheduler(self):
        port = self.address.rsplit(":", 1)[1]
        return self._start(
            ["scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard"], "sched.log"
        )

    def start_worker(self, name: str):
        args = ["worker", self.address, "--nworkers", "1", "--nthreads", "1"]
        args += ["--host", "127.0.0.1", "--no-dashboard", "--name", name]
        args += ["--local-directory", str(self.tmp / name), "--death-timeout", "60"]
        return self._start(args, f"{name}.log")

    def workers(self) -> dict:
        """Worker address -> name, as the scheduler sees them."""
        from distributed import Client

        with Client(self.address, timeout=30, set_as_default=False) as c:
            return {a: w["name"] for a, w in c.scheduler_info(n_workers=-1)["workers"].items()}

    def wait_for_workers(self, n: int, timeout=90.0) -> dict:
        from distributed import Client

        with Client(self.address, timeout=30, set_as_default=False) as c:
            c.wait_for_workers(n, timeout=timeout)
        return self.workers()

    def close(self):
        for proc in reversed(self.procs):
            _stop(proc)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dask")
    c = Cluster(tmp)
    try:
        c.start_scheduler()
        c.start_worker("a")
        c.wait_for_workers(1)
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The cohort computed serially in this process: config file, config and cohort.csv."""
    tmp = tmp_path_factory.mktemp("reference")
    path = tmp / "short.toml"
    path.write_text('[run]\nduration = 1.0\ndt = 0.005\n[nonlinear]\nengine = "pinocchio"\n')
    config = load_scenario(path).config
    result = run_cohort(
        tmp / "out", PATIENTS, LAWS, ITERATIONS, SEED, workers=1, progress=False, config=config
    )
    assert result.complete
    return path, config, result.csv_path.read_bytes()


def _cli(out: Path, config: Path, *extra) -> list[str]:
    args = [str(BIN / "exo-ilc"), "cohort", "--patients", str(PATIENTS), "--out", str(out)]
    args += ["--laws", ",".join(LAWS), "--iterations", str(ITERATIONS), "--seed", str(SEED)]
    return args + ["--config", str(config), "--no-progress", *map(str, extra)]


def _start_cli(out: Path, config: Path, *extra) -> subprocess.Popen:
    """``exo-ilc cohort`` in its own session (so that the test can kill its whole group)."""
    return subprocess.Popen(
        _cli(out, config, *extra),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        start_new_session=True,
    )


def _computed(stdout: str) -> tuple[int, int]:
    m = re.search(r"computed (\d+) tasks \((\d+) already stored\)", stdout)
    assert m, stdout
    return int(m.group(1)), int(m.group(2))


@pytest.mark.slow
def test_failing_task_on_the_cluster_is_reported(cluster, reference):
    _, config, _ = reference
    good = draw_patients(1, seed=0)[0]
    bad = VirtualPatient(1, "female", 10.0, 1.6, (1, 1), (1, 1), (0, 0))  # 10 kg
    tasks = cohort_tasks([bad, good], ["pd_type"], CohortSettings(config, 2))
    outcome = run_tasks(tasks, scheduler=cluster.address)
    assert outcome.where == cluster.address and list(outcome.results) == ["p000000_pd_type"]
    [failure] = outcome.failures
    assert failure.label == "patient 1, law pd_type" and "body mass" in failure.error


@pytest.mark.slow
def test_compare_runs_on_the_cluster(cluster):
    kw = dict(laws=("pd_type", "norm_optimal"), scenarios=("nominal",), iterations=3)
    serial = compare(**kw, workers=1, progress=False)
    remote = compare(**kw, scheduler=cluster.address, progress=False)
    assert [(r.law, r.scenario) for r in remote] == [(r.law, r.scenario) for r in serial]
    for a, b in zip(serial, remote, strict=True):
        assert np.array_equal(a.run.records["max_abs_error"], b.run.records["max_abs_error"])


@pytest.mark.slow
def test_study_runs_on_the_cluster(cluster):
    from exo_ilc.studies.study import ambiguity_study

    scenario = load_scenario()
    scenario.config["run"]["iterations"] = 2
    serial = ambiguity_study(scenario, progress=False)
    assert ambiguity_study(scenario, progress=False, scheduler=cluster.address) == serial


@pytest.mark.slow
def test_scheduler_option_gives_the_serial_csv_even_when_a_worker_is_killed(
    cluster, reference, tmp_path
):
    config, _, csv = reference
    before = set(cluster.workers())
    victim = cluster.start_worker("b")
    [b_address] = set(cluster.wait_for_workers(2)) - before
    from distributed import Client

    run = _start_cli(tmp_path, config, "--scheduler", cluster.address)
    try:
        store = TaskStore(tmp_path / "tasks")
        deadline = time.monotonic() + 90
        with Client(cluster.address, timeout=30, set_as_default=False) as client:
            # kill b while it is running a task, after the first results are in
            while time.monotonic() < deadline and run.poll() is None:
                busy = client.processing(workers=[b_address]).get(b_address)
                if busy and store.keys():
                    break
                time.sleep(0.02)
            assert busy and run.poll() is None, "worker b never got a task"
            stored_at_kill = len(store.keys())
            os.killpg(victim.pid, signal.SIGKILL)
            victim.wait(timeout=10)
        out, err = run.communicate(timeout=120)
        assert run.returncode == 0, err
        assert stored_at_kill < TOTAL
        assert (tmp_path / "cohort.csv").read_bytes() == csv
        assert _computed(out) == (TOTAL, 0) and f"on {cluster.address}" in out
        assert (tmp_path / "cohort_cdf.png").is_file()
        assert (tmp_path / "cohort_mismatch.png").is_file()
    finally:
        _stop(run, signal.SIGKILL)


@pytest.mark.slow
def test_sigterm_stops_a_local_cluster_run_and_resume_does_the_rest(cluster, reference, tmp_path):
    config, _, csv = reference
    run = _start_cli(tmp_path, config, "--workers", 2)
    try:
        store = TaskStore(tmp_path / "tasks")
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and run.poll() is None:
            if len(store.keys()) >= TOTAL // 2:
                break
            time.sleep(0.02)
        children = psutil.Process(run.pid).children(recursive=True)
        assert len(children) >= 2, "the local cluster's worker processes"
        run.send_signal(signal.SIGTERM)  # the command itself, not its process group
        out, err = run.communicate(timeout=60)
        assert run.returncode == 128 + signal.SIGTERM, err
        assert "--resume" in err
        _, alive = psutil.wait_procs(children, timeout=15)
        assert not alive, f"left behind: {alive}"
    finally:
        _stop(run, signal.SIGKILL)
    stored = len(store.keys())
    assert TOTAL // 2 <= stored < TOTAL
    with open(tmp_path / "cohort.csv") as fh:  # what was done is written, too
        assert len(fh.readlines()) == 1 + stored
    done = subprocess.run(
        _cli(tmp_path, config, "--scheduler", cluster.address, "--resume"),
        capture_output=True,
        text=True,
        timeout=120,
        env=_env(),
    )
    assert done.returncode == 0, done.stderr
    assert _computed(done.stdout) == (TOTAL - stored, stored)
    assert (tmp_path / "cohort.csv").read_bytes() == csv


@pytest.fixture
def http_server():
    """A plain HTTP server on a free 127.0.0.1 port: it accepts connections, speaks no Dask."""
    import http.server
    import threading

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.slow
def test_probe_gives_up_on_a_server_that_is_not_dask(http_server):
    from exo_ilc.errors import ExoIlcInputError
    from exo_ilc.parallel.runner import probe_scheduler

    start = time.monotonic()
    with pytest.raises(ExoIlcInputError, match="no Dask scheduler answered within 2 s"):
        probe_scheduler(http_server, timeout=2.0)
    assert time.monotonic() - start < 10


@pytest.mark.slow
def test_scheduler_that_is_not_dask_is_one_line_exit_2_within_seconds(http_server, tmp_path):
    """It hung for minutes, then ran on serial."""
    start = time.monotonic()
    proc = subprocess.run(
        [str(BIN / "exo-ilc"), "compare", "--out", str(tmp_path / "o"), "--iterations", "2"]
        + ["--laws", "pd_type", "--scenarios", "nominal", "--scheduler", http_server],
        capture_output=True,
        text=True,
        timeout=120,
        env=_env(),
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [
        f"exo-ilc: error: --scheduler {http_server}: no Dask scheduler answered within 5 s"
    ]
    assert time.monotonic() - start < 60
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "address, needle",
    [
        ("tcp://127.0.0.1:1", "--scheduler tcp://127.0.0.1:1: "),  # a closed port
        ("tcp://127.0.0.1:99999", "'tcp://127.0.0.1:99999': expected one like"),
        ("127.0.0.1:8786", "'127.0.0.1:8786': expected one like"),
        ("tcp://:8786", "'tcp://:8786': expected one like"),
    ],
)
@pytest.mark.slow
def test_bad_scheduler_addresses_are_one_line_exit_2(capsys, tmp_path, address, needle):
    from exo_ilc.cli import main

    args = ["cohort", "--patients", "2", "--out", str(tmp_path / "D"), "--scheduler", address]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "D").exists()


@pytest.mark.slow
def test_run_tasks_refuses_a_scheduler_that_is_not_dask(http_server):
    from exo_ilc.errors import ExoIlcInputError

    tasks = [Task("a", abs, (-1,))]
    with pytest.raises(ExoIlcInputError, match="no Dask scheduler answered within 1 s"):
        run_tasks(tasks, scheduler=http_server, connect_timeout=1.0)
