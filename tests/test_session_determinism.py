"""The same trial files give the same feedforwards, bit for bit, in add, watch and serve."""

from __future__ import annotations

import hashlib
import shutil
import signal
import subprocess
import sys

import pytest

from tests.support.serving import drop, start_server, wait_records
from tests.support.sessions import EXO_ILC, env, exoskeleton, make_session, plant_trial

TRIALS = 4


def _digests(root) -> list[str]:
    return [
        hashlib.sha256((root / "feedforward" / f"ff_{k:06d}.csv").read_bytes()).hexdigest()
        for k in range(1, TRIALS + 1)
    ]


@pytest.mark.slow
def test_add_watch_and_serve_write_the_same_feedforwards_from_the_same_trials(tmp_path):
    e = env()
    e.pop("OPENBLAS_NUM_THREADS", None)  # the session fixes its threads itself
    e.pop("OMP_NUM_THREADS", None)
    # The trials: an exoskeleton driven by a session in this process.
    driver = make_session(tmp_path / "driver", duration=0.5)
    plant, scenario = exoskeleton(tmp_path)
    files = []
    for k in range(1, TRIALS + 1):
        files.append(plant_trial(driver, plant, scenario, tmp_path / f"trial_{k}.csv"))
        assert driver.add(files[-1]).accepted
    # add: a new process per trial.
    added = make_session(tmp_path / "added", duration=0.5)
    for f in files:
        cmd = [EXO_ILC, "session", "add", str(added.root), str(f)]
        subprocess.run(cmd, env=e, check=True, timeout=300, stdout=subprocess.DEVNULL)
    # watch: one process for all of them.
    watched = make_session(tmp_path / "watched", duration=0.5)
    inbox = tmp_path / "inbox_watch"
    inbox.mkdir()
    for f in files:
        shutil.copy(f, inbox / f.name)
        (inbox / (f.name + ".done")).touch()
    cmd = [EXO_ILC, "session", "watch", str(watched.root), "--inbox", str(inbox), "--once"]
    subprocess.run(cmd, env=e, check=True, timeout=600, stdout=subprocess.DEVNULL)
    # serve: the warm server on 127.0.0.1, one trial at a time.
    served = make_session(tmp_path / "served", duration=0.5)
    inbox = tmp_path / "inbox_serve"
    inbox.mkdir()
    proc, url = start_server(served.root, inbox)
    try:
        assert url.startswith("http://127.0.0.1:")
        for k, f in enumerate(files, 1):
            copy = tmp_path / "to_serve" / f.name
            copy.parent.mkdir(exist_ok=True)
            shutil.copy(f, copy)
            drop(inbox, copy)
            wait_records(served.root, k, timeout=300)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)
    expected = _digests(driver.root)
    assert len(set(expected)) == TRIALS  # four different updates
    assert _digests(added.root) == expected
    assert _digests(watched.root) == expected
    assert _digests(served.root) == expected


def test_the_update_computes_with_one_blas_thread():
    import numpy as np
    from threadpoolctl import threadpool_info

    from exo_ilc.session.providers import single_threaded

    np.ones((2, 2)) @ np.ones((2, 2))  # BLAS loaded
    with single_threaded():
        assert all(p["num_threads"] == 1 for p in threadpool_info())
    assert sys.modules["threadpoolctl"]
