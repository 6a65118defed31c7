"""The session factory: sessions on a short quintic, synthetic trials and trials of a plant.

:func:`make_session` makes a session on a quintic to :data:`Q_FINAL`; :func:`synthetic_trial`
writes a valid trial file (the reference plus a smooth error); :func:`exoskeleton` and
:func:`plant_trial` run the paper's nonlinear arm on the session's next feedforward;
:func:`run_exoskeleton` runs an exoskeleton script as a process of its own against a session.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from exo_ilc.io import atomic_write_bytes, csv_bytes
from exo_ilc.reference import Reference
from exo_ilc.session.parsed import CACHE
from exo_ilc.session.session import Session
from tests.support.cli import EXO_ILC, REPO

__all__ = ["EXO_ILC", "REPO"]

Q_FINAL = [np.pi / 2, np.pi / 4, np.pi / 6]


def env() -> dict:
    """Environment for subprocesses: this worktree's code first."""
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(REPO / "src"), str(REPO), e.get("PYTHONPATH", "")])
    e["OPENBLAS_NUM_THREADS"] = "1"
    e["MPLBACKEND"] = "Agg"
    return e


def write_reference(path: Path, duration=0.5, dt=1e-3) -> Reference:
    """The quintic to :data:`Q_FINAL` over ``duration`` s, written as a reference CSV."""
    ref = Reference.quintic(Q_FINAL, duration, dt)
    path.write_bytes(csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([ref.t, ref.q])))
    return ref


def make_session(folder: Path, duration=0.5, **kwargs) -> Session:
    """A session on a short quintic reference (0.5 s at 1 ms unless told)."""
    ref_file = folder.parent / f"{folder.name}_reference.csv"
    write_reference(ref_file, duration)
    return Session.create(folder, ref_file, **kwargs)


def base_session(tmp_path_factory, name: str, trials=()) -> Path:
    """A norm-optimal session made once per test module, with the named synthetic trials."""
    work = tmp_path_factory.mktemp(name)
    s = make_session(work / "S", law="norm_optimal")
    for i, trial in enumerate(trials):
        s.add(synthetic_trial(s, work / trial, seed=i))
    return work / "S"


def session_copy(base: Path, tmp_path: Path, **kwargs) -> Session:
    """A copy of the session ``base`` in ``tmp_path / "S"``, opened: a test may change it."""
    dst = tmp_path / "S"
    shutil.copytree(base, dst)
    return Session.open(dst, **kwargs)


def synthetic_trial(session: Session, path: Path, scale=1e-2, seed=0, extra=()) -> Path:
    """A valid trial file: the reference plus a smooth error of size ``scale`` (rad)."""
    ref = session.reference
    rng = np.random.default_rng(seed)
    w = rng.uniform(1, 3, 3)
    e = scale * np.sin(np.pi * ref.t[:, None] / ref.duration * w) * [1.0, 0.7, 0.4]
    q = ref.q - e
    cols = ["t", "q1", "q2", "q3"]
    data = [ref.t, q]
    if "qd" in extra:
        cols += ["qd1", "qd2", "qd3"]
        data.append(np.gradient(q, ref.t, axis=0))
    if "tau" in extra:
        cols += ["tau1", "tau2", "tau3"]
        data.append(np.full_like(q, 1.5))
    path.write_bytes(csv_bytes(cols, np.column_stack(data)))
    return path


def stored_positions(root: Path, record: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``t`` and ``q1..qn`` of a stored trial file, read with numpy (not the session's reader)."""
    path = Path(root) / "trials" / f"{record['sha256']}.csv"
    header = path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data[:, header.index("t")], data[:, [header.index(f"q{j + 1}") for j in range(n)]]


def tree_digest(folder: Path) -> dict:
    """relative path -> sha256 of every file under ``folder`` (hidden ones included).

    A session's ``cache/`` is left out: the parsed copies of its stored files
    (:mod:`exo_ilc.session.parsed`), which any command that reads them may add.
    """
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.relative_to(folder).parts[0] == CACHE and (folder / "session.json").is_file():
            continue
        if p.is_file():
            out[str(p.relative_to(folder))] = hashlib.sha256(p.read_bytes()).hexdigest()
        else:
            out[str(p.relative_to(folder)) + "/"] = "dir"
    return out


#: The columns of a plant trial: what the exoskeleton logs.
COLUMNS = ["t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "qdd1", "qdd2", "qdd3"]
COLUMNS += ["tau1", "tau2", "tau3"]


def exoskeleton(work: Path):
    """The paper's nonlinear arm (masses +20 %, eta of eq. 19) under computed torque + PD."""
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.sim.setup import build_arms, build_plant

    scenario = load_scenario()
    return build_plant(scenario, "nonlinear", build_arms(scenario, work / "arms")), scenario


def plant_trial(session, plant, scenario, path: Path, push=None, noise=None) -> Path:
    """Run the session's next feedforward on ``plant``; log t, q, qd, qdd, tau to ``path``.

    ``push``: ``(joint, start, length, torque)``, the patient's torque (N m) on one joint for
    a while (a push: not in the exoskeleton's torque log), the trial otherwise the same.
    ``noise``: ``(seed, size)`` of the encoder's noise on q (rad).
    """
    ref = session.reference
    tau_patient = None
    if push is not None:
        j, start, length, torque = push
        tau_patient = np.zeros_like(ref.q)
        tau_patient[(ref.t >= start) & (ref.t < start + length), j] = torque
    ff = session.next_feedforward().u_ff
    result = plant.run_trial(ff, ref, scenario.feedback(), tau_patient=tau_patient)
    d = result.data
    q = d.q
    if noise is not None:
        q = q + noise[1] * np.random.default_rng(noise[0]).standard_normal(q.shape)
    table = np.column_stack([d.t, q, d.qd, d.qdd, result.torque])
    atomic_write_bytes(path, csv_bytes(COLUMNS, table))
    return path


def two_trial_session(work: Path) -> Session:
    """A 1 s session with two plant trials, the second excluded (a note with ``<`` and ``&``)."""
    s = make_session(work / "S", duration=1.0)
    plant, scenario = exoskeleton(work)
    for k in (1, 2):
        s.add(plant_trial(s, plant, scenario, work / f"trial_{k}.csv"))
    s.exclude(2, "the patient <coughed> & moved")
    return Session.open(s.root)


def add_trial(session: Path, trial: Path, as_process: bool) -> None:
    """``exo-ilc session add SESSION TRIAL`` from an exoskeleton script's process.

    As a process of its own (the console script, as a device would call it) when
    ``as_process``, else through :func:`exo_ilc.cli.main` in the caller's process: the same
    command on the same files, without an interpreter's start-up and imports per trial.
    """
    if as_process:
        subprocess.run([EXO_ILC, "session", "add", str(session), str(trial)], check=True)
        return
    from exo_ilc.cli import main

    code = main(["session", "add", str(session), str(trial)])
    assert code == 0, f"session add {trial}: exit {code}"


def run_exoskeleton(script, session: Path, work: Path, trials: int) -> tuple[dict, str]:
    """Run ``script`` as the exoskeleton's own process against ``session`` (files only).

    Returns the session's ``status --json`` afterwards and the process's output.
    """
    exo = subprocess.run(
        [sys.executable, str(script), str(session), str(work), str(trials)],
        env=env(),
        capture_output=True,
        text=True,
    )
    assert exo.returncode == 0, exo.stderr[-3000:]
    status = subprocess.run(
        [EXO_ILC, "session", "status", str(session), "--json"],
        check=True,
        env=env(),
        capture_output=True,
        text=True,
    )
    return json.loads(status.stdout), exo.stdout
