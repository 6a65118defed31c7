"""SIGKILL during ``session add`` at random instants: nothing lost, nothing duplicated.

A driver process imports exo-ilc once, then for every kill forks a child that runs
``exo-ilc session add`` (``exo_ilc.cli.main``) and SIGKILLs it after a random delay drawn
uniformly from [0, t_add] for every other kill, from [0.7, 1.1] t_add (the end of the add,
where the files are written) for the others; t_add is the median of three unkilled adds. Fork keeps each attempt
at the cost of the add itself rather than of Python start-up and the Pinocchio import
(about 2 s on this machine), so 60 kills fit the time budget; a few kills of exec'd
``exo-ilc`` processes are added at the end. After every kill an independent reader checks
the folder: every record parses, records are numbered 1..K with distinct sha256s, none
disappears, every stored trial's content matches its name, every feedforward file and
``next_feedforward.csv`` parse completely, and ``status`` works.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.support.sessions import EXO_ILC, env, make_session, synthetic_trial

KILLS = 52

PRELUDE = r"""
import hashlib, json, os, random, signal, subprocess, sys, time
from pathlib import Path
from exo_ilc.cli import main
from exo_ilc.session.session import Session, read_feedforward
from exo_ilc.session.store import SessionStore
import exo_ilc.session.session, exo_ilc.dynamics.rigid_body, exo_ilc.control.registry  # preload
import pinocchio, scipy.sparse.linalg, scipy.interpolate, exo_ilc.config.scenario

root, files, kills, cli_kills, exo = sys.argv[1], json.loads(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
store = SessionStore(root)
rng = random.Random(20261214)
N = 501

def observe():
    try:
        return _observe()
    except Exception as exc:
        return {"errors": [f"{type(exc).__name__}: {exc}"], "killed": None}

def _observe():
    obs = {"errors": []}
    try:
        recs = store.records()
    except Exception as exc:
        obs["errors"].append(f"records: {exc}")
        return obs
    obs["shas"] = [r["sha256"] for r in recs]
    obs["numbers"] = [r["trial"] for r in recs]
    names = set()
    for r in recs:
        p = store.trial_path(r["sha256"])
        if hashlib.sha256(p.read_bytes()).hexdigest() != r["sha256"]:
            obs["errors"].append(f"trial {r['trial']}: stored file does not match its sha256")
        names.add(r["next_feedforward"]); names.add(r["ran_feedforward"])
    for n in sorted(names) + ["next_feedforward.csv"]:
        try:
            ff = read_feedforward(store.path(n))
            if ff.t.size != N:
                obs["errors"].append(f"{n}: {ff.t.size} rows")
        except Exception as exc:
            obs["errors"].append(f"{n}: {exc}")
    named = {r["sha256"] + ".csv" for r in recs}
    obs["orphans"] = sum(1 for p in (Path(root) / "trials").iterdir() if p.name not in named) if (Path(root) / "trials").is_dir() else 0
    want = recs[-1]["next_feedforward"] if recs else "feedforward/ff_000000.csv"
    prev = recs[-2]["next_feedforward"] if len(recs) > 1 else "feedforward/ff_000000.csv"
    nxt = store.next_path.read_bytes()
    obs["next_is_last"] = nxt == store.path(want).read_bytes()
    obs["next_is_previous"] = nxt == store.path(prev).read_bytes()
    try:
        st = Session.open(root, wait=5).status()   # a reader after the kill (also recovers)
        obs["status_rows"] = len(st.trials)
        obs["recovered"] = store.next_path.read_bytes() == store.path(want).read_bytes()
    except Exception as exc:
        obs["errors"].append(f"status: {exc}")
    return obs

def pending():
    have = {r["sha256"] for r in store.records()}
    for f in files:
        if hashlib.sha256(Path(f).read_bytes()).hexdigest() not in have:
            return f
    return files[-1]

def fork_add(f):
    pid = os.fork()
    if pid == 0:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1); os.dup2(devnull, 2)
        try:
            rc = main(["session", "add", root, f, "--wait", "20"])
        except BaseException:
            rc = 99
        os._exit(rc)
    return pid
"""

DRIVER = (
    PRELUDE
    + r"""

# t_add: one unkilled add (it also warms nothing in the parent: the child does all the work)
times, rcs = [], []
for _ in range(3):
    t0 = time.monotonic()
    pid = fork_add(pending())
    _, status = os.waitpid(pid, 0)
    times.append(time.monotonic() - t0)
    rcs.append(os.waitstatus_to_exitcode(status))
t_add = sorted(times)[1]
log = {"t_add": t_add, "first_rc": max(rcs), "first_records": len(store.records()), "iterations": []}
n_killed = 0
while n_killed < kills and len(log["iterations"]) < 4 * kills:  # a loaded box completes more adds
    f = pending()
    pid = fork_add(f)
    # half uniform over the whole add, half over its end, where the writes are
    delay = rng.uniform(0.0, t_add) if len(log["iterations"]) % 2 else rng.uniform(0.7 * t_add, 1.1 * t_add)
    time.sleep(delay)
    os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    it = observe()
    it.update(delay=delay, killed=os.WIFSIGNALED(status), rc=os.waitstatus_to_exitcode(status), file=f)
    n_killed += it["killed"]
    log["iterations"].append(it)
# exec'd CLI processes, killed at random instants of their own run
t0 = time.monotonic()
cp = subprocess.run([exo, "session", "add", root, pending()], capture_output=True)
t_cli = time.monotonic() - t0
it = observe()
it.update(delay=None, killed=False, rc=cp.returncode, file="cli unkilled")
log["iterations"].append(it)
log["t_cli"] = t_cli
for i in range(cli_kills):
    p = subprocess.Popen([exo, "session", "add", root, pending()], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    delay = rng.uniform(0.0, t_cli)
    time.sleep(delay)
    p.kill(); p.wait()
    it = observe()
    it.update(delay=delay, killed=p.returncode < 0, rc=p.returncode, file="cli")
    log["iterations"].append(it)
# the next command carries on: add what is pending, unkilled
last = pending()
log["final_rc"] = main(["session", "add", root, last])
log["final"] = observe()
log["last"] = last
print(json.dumps(log))
"""
)


# Deterministic kills at each write of ``add`` (fault injection in the forked child): the
# random instants above may or may not hit the short window between two writes on a given
# machine; these always do.
PHASES = (
    PRELUDE
    + r"""
def killed_after(method, when=lambda *a: True):
    original = getattr(SessionStore, method)
    def wrapper(self, *args, **kwargs):
        out = original(self, *args, **kwargs)
        if when(self, *args):
            os.kill(os.getpid(), signal.SIGKILL)
        return out
    setattr(SessionStore, method, wrapper)

def fork_add(f, phase):
    pid = os.fork()
    if pid == 0:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1); os.dup2(devnull, 2)
        if phase == "after_content":
            killed_after("put_trial")
        elif phase == "after_feedforward":
            killed_after("put", lambda self, name, data: name.startswith("feedforward/"))
        elif phase == "after_commit":
            killed_after("write_record")
        try:
            rc = main(["session", "add", root, f, "--wait", "20"])
        except BaseException:
            rc = 99
        os._exit(rc)
    _, status = os.waitpid(pid, 0)
    return os.WIFSIGNALED(status)

log = {"first_records": len(store.records()), "iterations": []}
for phase in ["after_content", "after_feedforward", "after_commit"] * 2:
    f = pending()
    killed = fork_add(f, phase)
    it = observe()
    it.update(killed=killed, phase=phase, file=f)
    log["iterations"].append(it)
log["final_rc"] = main(["session", "add", root, pending()])
log["final"] = observe()
print(json.dumps(log))
"""
)


@pytest.mark.slow
def test_sigkill_at_each_write_of_add(tmp_path):
    """Killed after the content, after the feedforward, after the commit: nothing lost."""
    s = make_session(tmp_path / "S", law="norm_optimal")
    files = [
        str(synthetic_trial(s, tmp_path / f"trial{k:03d}.csv", scale=1e-3 * (1 + k), seed=k))
        for k in range(8)
    ]
    p = subprocess.run(
        [sys.executable, "-c", PHASES, str(s.root), json.dumps(files), "0", "0", EXO_ILC],
        capture_output=True,
        text=True,
        env=env(),
        timeout=300,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    log = json.loads(p.stdout.splitlines()[-1])
    previous: list = []
    for it in log["iterations"]:
        assert it["killed"] and it["errors"] == [], it
        shas = it["shas"]
        assert it["numbers"] == list(range(1, len(shas) + 1)), it
        assert shas[: len(previous)] == previous, "a committed trial was lost"
        committed = len(shas) - len(previous)
        # before the record is renamed into place the add did not happen; after, it did
        assert committed == (it["phase"] == "after_commit"), it
        if it["phase"] == "after_content":
            assert it["orphans"] == 1, it  # the stored content no record names yet
        # the exoskeleton reads the new feedforward once committed, else the previous one
        assert it["next_is_last"] or it["next_is_previous"], it
        assert it["status_rows"] == len(shas) and it["recovered"], it
        previous = shas
    final = log["final"]
    assert log["final_rc"] == 0 and final["errors"] == [] and final["orphans"] == 0
    assert final["shas"][: len(previous)] == previous and len(final["shas"]) == len(previous) + 1


@pytest.mark.slow
def test_sigkill_during_add_loses_and_duplicates_nothing(tmp_path):
    # durability, not learning: the quick norm-optimal update keeps each add short, so that
    # kills land before, inside and after the commit
    s = make_session(tmp_path / "S", law="norm_optimal")
    files = [
        str(synthetic_trial(s, tmp_path / f"trial{k:03d}.csv", scale=1e-3 * (1 + k % 7), seed=k))
        for k in range(4 * KILLS + 20)
    ]
    p = subprocess.run(
        [sys.executable, "-c", DRIVER, str(s.root), json.dumps(files), str(KILLS), "3", EXO_ILC],
        capture_output=True,
        text=True,
        env=env(),
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    log = json.loads(p.stdout.splitlines()[-1])
    its = log["iterations"]
    assert log["first_rc"] == 0
    killed = [it for it in its if it["killed"]]
    assert len([it for it in killed if it["file"] != "cli"]) >= KILLS >= 50
    assert any(it["file"] == "cli" for it in killed)  # an exec'd exo-ilc killed, too
    previous: list = its[0]["shas"][: log["first_records"]]  # the unkilled first adds
    committed = 0
    for i, it in enumerate(its):
        assert it["errors"] == [], (i, it)
        shas = it["shas"]
        assert it["numbers"] == list(range(1, len(shas) + 1)), i
        assert len(set(shas)) == len(shas), f"iteration {i}: a trial is recorded twice"
        assert shas[: len(previous)] == previous, f"iteration {i}: a committed trial was lost"
        assert len(shas) - len(previous) <= 1, i
        # what the exoskeleton could read at any instant: the new or the previous feedforward
        assert it["next_is_last"] or it["next_is_previous"], i
        assert it["status_rows"] == len(shas) and it["recovered"], i
        committed += it["killed"] and len(shas) > len(previous)
        previous = shas
    final = log["final"]
    assert log["final_rc"] == 0 and final["errors"] == []
    assert final["shas"][: len(previous)] == previous
    assert len(final["shas"]) == len(set(final["shas"]))
    # Where the random instants fall (before the writes, between the content and the commit,
    # after the commit) depends on the machine's speed: on an idle machine the windows around
    # the commit are a few ms and may be missed. Each of them is hit deterministically by
    # test_sigkill_at_each_write_of_add; here the invariants above must hold at every kill.
    between = sum(1 for it in killed if it["orphans"])
    assert committed < len(killed), committed  # most kills land before the commit
    print(
        f"t_add = {log['t_add']:.3f} s (fork), t_cli = {log['t_cli']:.2f} s; "
        f"{len(killed)} killed: {between} between content and commit, {committed} after commit"
    )
