"""Latency of a session update: the warm server against ``exo-ilc session add``.

Writes JSON to the file given::

    PYTHONPATH=src python benchmarks/session_server.py OUT.json [TRIALS [DURATION]]

(TRIALS default 20, DURATION 5 s.)

The exoskeleton is the paper's nonlinear arm with segment masses +20 % and eta of eq. (19)
(as in tests/test_session_e2e.py): trials of ``DURATION`` s (default 5) at 1 kHz, logging t, q,
qd, qdd and tau. The session runs the default law.

* ``session_update_s`` (one per trial) and ``session_update_p95_s``: from the trial file being
  complete in the inbox (renamed into place with its ``.done`` marker) to the new
  ``next_feedforward.csv`` renamed into place, with ``exo_ilc.session.serve.serve`` running in
  its own process (started and warm before the first trial);
* ``session_cli_add_s`` (median) and ``session_cli_add_each_s``: the same trial files added to
  a second session of the same reference by ``exo-ilc session add`` in a subprocess each, in
  the same run; ``session_cli_add_trial2_s`` and ``session_cli_add_trial20_s`` (goal: both
  <= 2.5 s, the same);
* ``same_feedforward_as_cli``: whether the server's and the CLI's feedforwards are the same
  files (sha256) after every trial (``same_feedforward_as_cli_each``: per trial);
* ``startup``: ``exo-ilc --help`` and the commands' ``--help`` as ratios to
  ``python -c "import numpy, scipy.linalg"`` in the same run (:mod:`startup`; goal <= 2);
* ``profile``: where the time of one in-process update goes (cProfile cumulative seconds of
  the identification, the linearization and the Newton step), trial 2 of a third session.
"""

from __future__ import annotations

import cProfile
import json
import os
import pstats
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

COLUMNS = ["t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "qdd1", "qdd2", "qdd3"]
COLUMNS += ["tau1", "tau2", "tau3"]
SERVE = "import sys; from exo_ilc.session.serve import serve; sys.exit(serve(*sys.argv[1:3]))"


def _stamp(path: Path):
    st = path.stat()
    return st.st_ino, st.st_mtime_ns


def _new_session(work: Path, name: str, duration: float):
    from exo_ilc.io import csv_bytes
    from exo_ilc.reference import Reference
    from exo_ilc.session.session import Session

    ref = Reference.quintic([np.pi / 2, np.pi / 4, np.pi / 6], duration, 1e-3)
    path = work / "reference.csv"
    path.write_bytes(csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([ref.t, ref.q])))
    return Session.create(work / name, path)


def _profile(work: Path, trials: list[Path], duration: float) -> dict:
    session = _new_session(work, "profiled", duration)
    session.add(trials[0])
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    session.add(trials[1])
    prof.disable()
    total = time.perf_counter() - t0
    stats = pstats.Stats(prof).stats
    wanted = {
        "identification": ("identification.py", "estimate"),
        "linearization": ("linearize.py", "closed_loop_jacobians"),
        "newton_step": ("ltv.py", "norm_optimal_step"),
        "law_update": ("newton.py", "update"),
    }
    out = {"add_s": total}
    for key, (file, func) in wanted.items():
        out[key + "_s"] = sum(
            v[3] for (f, _, name), v in stats.items() if f.endswith(file) and name == func
        )
    return out


def main(out: str, trials: int = 20, duration: float = 5.0) -> dict:
    """Run the measurement and write the JSON.

    Parameters
    ----------
    out : str
        JSON file to write.
    trials : int
        Trials of the session.
    duration : float
        Trial length (s).
    """
    import tempfile

    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.io import atomic_write_bytes, csv_bytes
    from exo_ilc.sim.setup import build_arms, build_plant

    work = Path(tempfile.mkdtemp(prefix="session_server_"))
    session = _new_session(work, "served", duration)
    inbox = work / "inbox"
    inbox.mkdir()
    scenario = load_scenario()
    plant = build_plant(scenario, "nonlinear", build_arms(scenario, work / "arms"))
    feedback = scenario.feedback()
    t_start = time.perf_counter()
    server = subprocess.Popen(
        [sys.executable, "-c", SERVE, str(session.root), str(inbox)],
        stdout=subprocess.PIPE,
        text=True,
    )
    first = server.stdout.readline()
    # The server is warm once its .server file names the page and the law is built: wait
    # for a status to be answered through the page.
    import urllib.request

    url = first.split("page ")[1].split()[0]
    urllib.request.urlopen(url + "api/version", timeout=60).read()
    startup = time.perf_counter() - t_start
    nxt = session.store.next_path
    update, files, lines = [], [], []
    for k in range(1, trials + 1):
        ff = session.next_feedforward()
        result = plant.run_trial(ff.u_ff, session.reference, feedback)
        d = result.data
        table = np.column_stack([d.t, d.q, d.qd, d.qdd, result.torque])
        hidden = inbox / f".trial_{k:02d}.csv"
        atomic_write_bytes(hidden, csv_bytes(COLUMNS, table))
        before = _stamp(nxt)
        t0 = time.perf_counter()
        os.rename(hidden, inbox / f"trial_{k:02d}.csv")
        (inbox / f"trial_{k:02d}.csv.done").touch()
        while _stamp(nxt) == before:
            time.sleep(0.002)
        update.append(time.perf_counter() - t0)
        lines.append(server.stdout.readline().strip())
        files.append(inbox / f"trial_{k:02d}.csv")
    server.send_signal(signal.SIGTERM)
    server.communicate(timeout=60)
    exe = str(Path(sys.executable).with_name("exo-ilc"))
    cli_session = _new_session(work, "cli", duration)
    cli = []
    for f in files:
        t0 = time.perf_counter()
        subprocess.run(
            [exe, "session", "add", str(cli_session.root), str(f)],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        cli.append(time.perf_counter() - t0)
    same = [
        json.loads((session.root / "records" / f"{k:06d}.json").read_text())["next_sha256"]
        == json.loads((cli_session.root / "records" / f"{k:06d}.json").read_text())["next_sha256"]
        for k in range(1, trials + 1)
    ]
    sys.path.insert(0, str(Path(__file__).parent))
    from startup import measure

    result = {
        "session_update_p95_s": float(np.percentile(update, 95)),
        "session_update_s": update,
        "session_update_median_s": float(np.median(update)),
        "session_cli_add_s": float(np.median(cli)),
        "session_cli_add_each_s": cli,
        "session_cli_add_trial2_s": cli[1] if trials >= 2 else None,
        "session_cli_add_trial20_s": cli[19] if trials >= 20 else None,
        "session_cli_add_max_s": max(cli),
        "server_startup_s": startup,
        "same_feedforward_as_cli": all(same),
        "same_feedforward_as_cli_each": same,
        "trials": trials,
        "duration_s": duration,
        "samples": int(session.reference.t.size),
        "law": session.law_name,
        "server_log": lines,
        "profile": _profile(work, files, duration),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "goal_s": 1.0,
        "goal_cli_add_s": 2.5,
        "startup": measure(repeats=3),
    }
    Path(out).write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    args = sys.argv[1:]
    if not args:
        sys.exit(__doc__)
    r = main(
        args[0],
        *(int(args[1]),) if len(args) > 1 else (),
        *((float(args[2]),) if len(args) > 2 else ()),
    )
    print(
        json.dumps(
            {
                k: r[k]
                for k in (
                    "session_update_p95_s",
                    "session_cli_add_s",
                    "session_cli_add_trial2_s",
                    "session_cli_add_trial20_s",
                    "same_feedforward_as_cli",
                    "profile",
                    "load_average",
                )
            },
            indent=1,
        )
    )
