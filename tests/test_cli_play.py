"""``exo-ilc play``: the address it serves on is checked before anything runs."""

from __future__ import annotations

import signal
import socket
import subprocess

import pytest

from tests.support.cli import assert_one_line, cli_env, run_cli
from tests.support.sessions import EXO_ILC


@pytest.mark.parametrize(
    "option, value, needle",
    [
        ("--port", "99999", "argument --port: 99999 is outside [0, 65535]"),
        ("--port", "-1", "argument --port: -1 is outside [0, 65535]"),
        ("--port", "http", "argument --port: expected an integer, got 'http'"),
        ("--host", "999.1.1.1", "argument --host: '999.1.1.1' is not an IP address"),
        ("--host", "127.0.0.1:80", "argument --host: '127.0.0.1:80' is not an IP address"),
    ],
)
def test_serve_address_is_checked_when_parsed(capsys, tmp_path, option, value, needle):
    # the run folder does not exist: the address must be refused before it is looked at
    proc = run_cli(capsys, "play", tmp_path / "no_run", "--serve", option, value)
    assert_one_line(proc, needle)


def test_a_port_in_use_is_one_line_before_the_run_is_read(capsys, tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = run_cli(capsys, "play", tmp_path / "no_run", "--serve", "--port", port)
    assert_one_line(proc, f"--port {port}: cannot listen on it (Address already in use)")


def test_the_default_host_is_loopback(capsys):
    from exo_ilc.cli import build_parser

    args = build_parser().parse_args(["play", "RUN", "--serve"])
    assert args.host == "127.0.0.1" and args.port is None


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from exo_ilc.studies.paper import paper_job

    out = tmp_path_factory.mktemp("run")
    short = '[run]\niterations = 2\nduration = 1.0\n[nonlinear]\nengine = "pinocchio"\n'
    (out.parent / "short.toml").write_text(short)
    paper_job(out / "run", config=out.parent / "short.toml", progress=False)
    return out / "run"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.slow
def test_port_0_serves_on_a_free_port_it_prints_and_a_signal_stops_it(run_dir, sig):
    proc = subprocess.Popen(
        [EXO_ILC, "play", str(run_dir), "--serve", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=cli_env(),
    )
    try:
        line = ""
        while not line.startswith("meshcat viewer:") and proc.poll() is None:
            line = proc.stdout.readline()
        port = int(line.rsplit(":", 1)[1].split("/")[0])
        assert port > 0
        socket.create_connection(("127.0.0.1", port), timeout=10).close()  # the port printed
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 128 + sig, err
    name = signal.Signals(sig).name
    assert err.strip().splitlines()[-1] == f"exo-ilc: interrupted ({name}): the server stopped"


def test_an_unknown_plant_is_one_line_naming_the_registered_ones(capsys, tmp_path):
    from exo_ilc.sim.plants import PLANTS

    proc = run_cli(
        capsys, "play", tmp_path / "no_run", "--html", tmp_path / "x.html", "--plant", "nope"
    )
    assert_one_line(proc, "--plant: unknown plant 'nope' (one of ")
    assert all(name in proc.stderr for name in PLANTS)


def test_every_registered_plant_is_a_plant_choice(capsys, tmp_path):
    from exo_ilc.sim.plants import PLANTS

    for name in PLANTS:  # accepted: what fails is the run folder that is not there
        proc = run_cli(
            capsys, "play", tmp_path / "no_run", "--html", tmp_path / "x.html", "--plant", name
        )
        assert "--plant" not in proc.stderr and str(tmp_path / "no_run") in proc.stderr
