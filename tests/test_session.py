"""Sessions: readers, validation, safety fallback, status, lock, watch (real files, processes)."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import threading
import time

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.cli import main
from exo_ilc.dynamics.rigid_body import mass_matrix, nonlinear_effects
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import csv_bytes, read_opensim, read_reference_file, read_trial_csv
from exo_ilc.reference import Reference
from exo_ilc.session.session import (
    FEEDFORWARD_COLUMNS,
    Session,
    SessionLimits,
    read_feedforward,
)
from exo_ilc.session.store import SessionBusy
from tests.support.sessions import (
    EXO_ILC,
    Q_FINAL,
    env,
    make_session,
    session_copy,
    synthetic_trial,
    tree_digest,
)


# ---------------------------------------------------------------------------- readers
def test_reference_csv_and_opensim_readers(tmp_path):
    ref = Reference.quintic(Q_FINAL, 0.5, 1e-2)
    deg = np.rad2deg(ref.q)
    header = "motion\nversion=1\nnRows={n}\nnColumns=5\ninDegrees={unit}\nendheader\n"
    labels = "time\tarm_add_r\telbow_flex_r\tarm_flex_r\tpelvis_tilt\n"

    def mot(unit, values, n=ref.t.size):
        rows = "".join(
            f"{t}\t{-a}\t{c}\t{b}\t0.1\n" for t, (a, b, c) in zip(ref.t, values, strict=True)
        )
        return header.format(n=n, unit=unit) + labels + rows

    (tmp_path / "d.mot").write_text(mot("yes", deg))
    (tmp_path / "r.sto").write_text(mot("no", ref.q))
    cols = ["-arm_add_r", "arm_flex_r", "elbow_flex_r"]
    for name in ("d.mot", "r.sto"):
        t, q = read_reference_file(tmp_path / name, columns=cols)
        np.testing.assert_allclose(t, ref.t, rtol=0, atol=1e-15)
        np.testing.assert_allclose(q, ref.q, rtol=1e-14, atol=1e-14)
    # without --columns, four coordinate columns are ambiguous: the error lists them
    with pytest.raises(ExoIlcInputError, match="4 coordinate columns .*arm_add_r"):
        read_reference_file(tmp_path / "d.mot")
    # header lies about the rows (truncated file)
    (tmp_path / "cut.mot").write_text(mot("yes", deg, n=ref.t.size + 3))
    with pytest.raises(ExoIlcInputError, match="nrows=54 but the file has 51"):
        read_opensim(tmp_path / "cut.mot")
    (tmp_path / "nounit.mot").write_text(mot("maybe", deg))
    with pytest.raises(ExoIlcInputError, match="inDegrees=yes or inDegrees=no"):
        read_opensim(tmp_path / "nounit.mot")
    # exactly three coordinate columns: taken in file order
    three = "inDegrees=no\nendheader\ntime\ta\tb\tc\n" + "".join(
        f"{t}\t{a}\t{b}\t{c}\n" for t, (a, b, c) in zip(ref.t, ref.q, strict=True)
    )
    (tmp_path / "three.sto").write_text(three)
    np.testing.assert_array_equal(read_reference_file(tmp_path / "three.sto")[1], ref.q)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"t,q1,q2,q3\n0,0,0,0\n0.001,0,0", "does not end with a newline"),
        (b"t,q1,q2,q3\n0,0,0,0\n0.001,0,0\n", "line 3: 3 fields, expected 4"),
        (b"t,q1,q2\n0,0,0\n", "missing column 'q3'"),
        (b"t,q1,q2,q3,q4\n0,0,0,0,0\n", "unknown column 'q4'"),
        (b"t,q1,q2,q3,qd1\n0,0,0,0,0\n", "has some qd\\* columns but not 'qd2'"),
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\n", "binary data \\(NUL byte at offset 8\\)"),
        (b"t,q1,q2,q3\n\xff\xfe,0,0,0\n", "not UTF-8 text at offset 11"),
        (b"t,q1,q2,q3\n0,0,0,0\n0.001,0,nan,0\n", "line 3 \\(sample 1\\), column q2: nan"),
        (b"t,q1,q2,q3\n0,0,0,0\n0.001,0,0,inf\n", "line 3 \\(sample 1\\), column q3: inf"),
        (b"t,q1,q2,q3\n0,0,0,0\n0.001,0,x,0\n", "line 3, column q2: 'x' is not a number"),
        (b"t,q1,q2,q3\n0,0,0,0\n0,0,0,0\n", "line 3 \\(sample 1\\), column t: time 0.0 does not"),
        (b"", "empty file"),
    ],
)
def test_trial_reader_refuses_with_one_line(tmp_path, content, message):
    path = tmp_path / "trial.csv"
    path.write_bytes(content)
    with pytest.raises(ExoIlcInputError, match=message) as info:
        read_trial_csv(path)
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------------------- a session
@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """One session, created once; tests copy it."""
    folder = tmp_path_factory.mktemp("base") / "S"
    make_session(folder, law="norm_optimal")  # the default law is checked end to end
    return folder


@pytest.fixture
def session(base, tmp_path):
    return session_copy(base, tmp_path)


def test_new_writes_the_contract_files(session):
    ff = read_feedforward(session.root / "next_feedforward.csv")
    header = (session.root / "next_feedforward.csv").read_text().splitlines()[0]
    assert header == ",".join(FEEDFORWARD_COLUMNS) == "t,u_ff1,u_ff2,u_ff3,tau_ff1,tau_ff2,tau_ff3"
    ref = session.reference
    np.testing.assert_array_equal(ff.t, ref.t)
    np.testing.assert_array_equal(ff.u_ff, 0.0)  # norm-optimal starts from u_0 = 0
    assert session.law_name == "norm_optimal"
    assert session.meta["law_params"] == {}
    # reference.csv: the quintic, derivatives from the quintic spline of q
    exact = Reference.quintic(Q_FINAL, 0.5, 1e-3)
    np.testing.assert_allclose(ref.q, exact.q, atol=1e-15)
    np.testing.assert_allclose(ref.qd, exact.qd, atol=1e-9)
    np.testing.assert_allclose(ref.qdd, exact.qdd, atol=1e-6)
    assert session.status().trials == []


def test_tau_ff_is_computed_torque_on_the_reference(session):
    """tau_ff = A(q_d) u_ff + n(q_d, qd_d), against CRBA + nonLinearEffects separately."""
    ref, arm = session.reference, session.model
    rng = np.random.default_rng(3)
    u = rng.normal(0, 2, ref.q.shape)
    tau = session.tau_ff(u)
    data = arm.workspace()
    for k in (0, 123, 250, 500):
        want = mass_matrix(arm, data, ref.q[k]) @ u[k] + nonlinear_effects(
            arm, data, ref.q[k], ref.qd[k]
        )
        np.testing.assert_allclose(tau[k], want, rtol=1e-12, atol=1e-12)
    # with u_ff = 0 on a motion at rest at t = 0 (q = 0, arm hanging): zero torque
    np.testing.assert_allclose(session.tau_ff(np.zeros_like(u))[0], 0.0, atol=1e-12)
    # at the end of the motion (at rest) with u_ff = 0: gravity alone
    g = pin.computeGeneralizedGravity(arm.model, data, ref.q[-1])
    np.testing.assert_allclose(session.tau_ff(np.zeros_like(u))[-1], g, atol=1e-9)


def test_add_learns_norm_optimal_update_and_dedups(session, tmp_path):
    f = synthetic_trial(session, tmp_path / "a.csv", extra=("qd", "tau"))
    r = session.add(f)
    assert (r.trial, r.accepted, r.duplicate) == (1, True, False)
    # the stored trial is the file unchanged, named by its sha256
    sha = hashlib.sha256(f.read_bytes()).hexdigest()
    assert (session.root / "trials" / f"{sha}.csv").read_bytes() == f.read_bytes()
    # next_feedforward = u_0 + (q P'P + r)^-1 q P' e computed independently (dense, N = 501)
    from exo_ilc.control.lifted import lifted_closed_loop

    ref = session.reference
    e = ref.q - read_trial_csv(f).data[:, 1:4]
    fb = session.feedback
    models = lifted_closed_loop(ref.dt, fb.kp, fb.kv, ref.t.size)
    ff = read_feedforward(session.root / "next_feedforward.csv")
    for j, m in enumerate(models):
        P = m.dense()
        want = np.linalg.solve(P.T @ P + 1e-10 * np.eye(P.shape[0]), P.T @ e[:, j])
        np.testing.assert_allclose(ff.u_ff[:, j], want, rtol=1e-6, atol=1e-6 * np.abs(want).max())
    np.testing.assert_allclose(ff.tau_ff, session.tau_ff(ff.u_ff), rtol=0, atol=0)
    before = tree_digest(session.root)
    again = session.add(f)
    assert again.duplicate and again.trial == 1
    copy = tmp_path / "same_content.csv"
    copy.write_bytes(f.read_bytes())
    assert session.add(copy).duplicate
    assert tree_digest(session.root) == before
    rows = session.status().trials
    assert [r.trial for r in rows] == [1]
    assert rows[0].torque_source == "measured" and rows[0].peak_torque == [1.5, 1.5, 1.5]


def test_resampled_trial_matches_the_grid_trial(session, tmp_path):
    """A trial logged at 500 Hz (cubic-spline resampled) or with clock jitter (linear)
    gives the errors of the same motion logged on the grid."""
    ref = session.reference
    e = 1e-2 * np.sin(2 * np.pi * ref.t / ref.duration)[:, None] * [1, 0.5, 0.2]
    exact = np.abs(e).max(axis=0)
    t2 = ref.t[::2]
    q2 = (ref.q - e)[::2]
    (tmp_path / "slow.csv").write_bytes(
        csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([t2, q2]))
    )
    r = session.add(tmp_path / "slow.csv")
    assert r.record["grid"].startswith("resampled from 500 Hz by cubic spline")
    np.testing.assert_allclose(r.record["max_abs_error"], exact, rtol=1e-3)
    rng = np.random.default_rng(1)
    tj = ref.t + rng.uniform(-2e-5, 2e-5, ref.t.size)
    tj[0], tj[-1] = 0.0, ref.duration
    qj = np.column_stack([np.interp(tj, ref.t, (ref.q - e)[:, j]) for j in range(3)])
    (tmp_path / "jitter.csv").write_bytes(
        csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([tj, qj]))
    )
    r = session.add(tmp_path / "jitter.csv")
    assert r.record["grid"].startswith("interpolated linearly")
    np.testing.assert_allclose(r.record["max_abs_error"], exact, rtol=2e-3)


def _trial_variants(session, tmp_path):
    ref = session.reference
    good = synthetic_trial(session, tmp_path / "good.csv").read_bytes()
    lines = good.decode().splitlines(keepends=True)
    q = ref.q.copy()
    out = {
        "truncated": (good[: len(good) // 2], "truncated file"),
        "wrong_columns": (
            b"time,a,b,c\n" + b"".join(x.encode() for x in lines[1:]),
            "unknown column 'time'",
        ),
        "garbage": (os.urandom(4096).replace(b"\n", b"") + b"\0\n", "binary data"),
        "short": (
            "".join(lines[: len(lines) // 2]).encode(),
            "must cover the reference's duration",
        ),
        "gap": (
            "".join(lines[:100] + lines[110:]).encode(),
            "line 101: a gap of 0.011 s after t = 0.098 s, longer than 5 samples",
        ),
    }
    q_bad = q.copy()
    q_bad[300, 2] = 3.5  # the elbow's limit is 150 deg = 2.618 rad
    out["limits"] = (
        csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([ref.t, q_bad])),
        "line 302 \\(t = 0.3 s\\), column q3: 3.5 rad is outside the joint's limits",
    )
    q_nan = q.copy()
    q_nan[42, 1] = np.nan
    text = "t,q1,q2,q3\n" + "".join(
        f"{t!r},{a!r},{b!r},{c!r}\n"
        for t, (a, b, c) in zip(ref.t.tolist(), q_nan.tolist(), strict=True)
    )
    out["nan"] = (text.encode(), "line 44 \\(sample 42\\), column q2: nan")
    return out


def test_bad_trials_refused_session_unchanged(session, tmp_path, capsys):
    first = synthetic_trial(session, tmp_path / "first.csv")
    session.add(first)
    before = tree_digest(session.root)
    for name, (content, message) in _trial_variants(session, tmp_path).items():
        path = tmp_path / f"{name}.csv"
        path.write_bytes(content)
        rc = main(["session", "add", str(session.root), str(path)])
        err = capsys.readouterr().err
        assert rc == 2, name
        assert err.count("\n") == 1 and err.startswith("exo-ilc: error: "), (name, err)
        import re

        assert re.search(message, err), (name, err)
        assert tree_digest(session.root) == before, name
    # over the size limit: a sparse file, refused from its size before it is read
    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:
        fh.truncate(SessionLimits().max_file_bytes + 1)
    assert main(["session", "add", str(session.root), str(big)]) == 2
    assert "over the size limit of 134217728 bytes" in capsys.readouterr().err
    assert tree_digest(session.root) == before


@pytest.mark.slow
def test_refusal_through_a_real_process(session, tmp_path):
    bad = tmp_path / "garbage.csv"
    bad.write_bytes(b"t,q1,q2,q3\n0,0,0,0\n\x00\x01\x02")
    before = tree_digest(session.root)
    p = subprocess.run(
        [EXO_ILC, "session", "add", str(session.root), str(bad)],
        capture_output=True,
        text=True,
        env=env(),
    )
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.splitlines() == [
        f"exo-ilc: error: {bad}: binary data (NUL byte at offset 19), not a text table"
    ]
    assert tree_digest(session.root) == before


def test_growth_does_not_advance_the_session(session, tmp_path):
    s = session
    a = s.add(synthetic_trial(s, tmp_path / "a.csv", scale=1e-2, seed=1))
    b = s.add(synthetic_trial(s, tmp_path / "b.csv", scale=5e-3, seed=2))
    ff_b = (s.root / "next_feedforward.csv").read_bytes()
    assert a.accepted and b.accepted
    # 2.5 x the best trial's error: refused; the next feedforward is the one trial 2 ran
    c = s.add(synthetic_trial(s, tmp_path / "c.csv", scale=1.25e-2, seed=3))
    assert not c.accepted and c.reason.startswith("error grew to")
    assert "over 2 x the best trial 2" in c.reason
    nxt = (s.root / "next_feedforward.csv").read_bytes()
    assert nxt == (s.root / b.record["ran_feedforward"]).read_bytes() != ff_b
    assert c.record["next_source"] == "fallback: the feedforward best trial 2 ran"
    # a small error never counts as growth (below growth_floor = 1e-3 rad)
    st = s.status()
    assert [r.accepted for r in st.trials] == [True, True, False]
    doc = st.to_json()
    assert [t["trial"] for t in doc["trials"]] == [1, 2, 3]
    assert all(len(t["max_abs_error"]) == 3 for t in doc["trials"])
    assert doc["trials"][2]["accepted"] is False and doc["best_trial"] == 2
    assert "rejected: error grew" in st.table()


def test_an_update_over_the_torque_limits_is_replaced_by_the_nearest_feasible_one(tmp_path):
    """No dead end: the session advances with a feedforward whose torque keeps the limits."""
    cfg = tmp_path / "weak.toml"
    cfg.write_text("[nonlinear]\neffort_limit = [6.0, 6.0, 6.0]\n")
    s = make_session(tmp_path / "S", config=cfg)
    r = s.add(synthetic_trial(s, tmp_path / "a.csv", scale=0.2))  # asks for a large update
    assert r.accepted and r.record["next_feedforward"] == "feedforward/ff_000001.csv"
    ff = read_feedforward(s.root / "next_feedforward.csv")
    # an independent check: the torque of the written feedforward along the reference (RNEA)
    ref = s.reference
    tau = np.array(
        [
            pin.rnea(s.model.model, s.model.model.createData(), a, b, c)
            for a, b, c in zip(ref.q, ref.qd, ff.u_ff, strict=True)
        ]
    )
    assert np.abs(tau).max() <= 6.0 + 1e-9
    np.testing.assert_allclose(ff.tau_ff, tau, atol=1e-9)


def test_status_cli_json_and_figure(session, tmp_path, capsys):
    session.add(synthetic_trial(session, tmp_path / "a.csv"))
    assert main(["session", "status", str(session.root), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    t = doc["trials"][0]
    assert (t["trial"], t["accepted"]) == (1, True) and len(t["max_abs_error"]) == 3
    png = (session.root / "status.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["session", "status", str(session.root)]) == 0
    assert "| 1 | a.csv |" in capsys.readouterr().out


@pytest.mark.slow
def test_busy_session_waits_then_says_so(session, tmp_path):
    import fcntl

    f = synthetic_trial(session, tmp_path / "a.csv")
    with open(session.root / ".lock") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        with pytest.raises(SessionBusy, match="is busy"):
            Session.open(session.root, wait=0.2).add(f)
        p = subprocess.run(
            [EXO_ILC, "session", "add", str(session.root), str(f), "--wait", "0.3"],
            capture_output=True,
            text=True,
            env=env(),
        )
    assert p.returncode == 75
    assert len(p.stderr.splitlines()) == 1 and "is busy" in p.stderr
    assert session.status().trials == []


@pytest.mark.slow
def test_two_adds_at_once(session, tmp_path):
    files = [synthetic_trial(session, tmp_path / f"{k}.csv", seed=k) for k in range(2)]
    files.append(files[0])  # the same file twice at once, too
    procs = [
        subprocess.Popen(
            [EXO_ILC, "session", "add", str(session.root), str(f)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env(),
        )
        for f in files
    ]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], outs
    rows = session.status().trials
    assert sorted(r.trial for r in rows) == [1, 2]
    shas = {hashlib.sha256(f.read_bytes()).hexdigest() for f in files}
    assert {r.sha256 for r in rows} == shas
    assert sum("already in the session" in o for o, _ in outs) == 1
    # each record ran the feedforward the previous one issued
    recs = [json.loads(p.read_text()) for p in sorted((session.root / "records").iterdir())]
    assert recs[1]["ran_feedforward"] == recs[0]["next_feedforward"]


@pytest.mark.slow
def test_watch_processes_each_complete_file_once(session, tmp_path):
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    cmd = [EXO_ILC, "session", "watch", str(session.root), "--inbox", str(inbox)]
    cmd += ["--interval", "0.1", "--settle", "2"]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env()
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")))
    reader.start()

    def wait_line(text):
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and not any(text in ln for ln in lines):
            time.sleep(0.1)

    def wait_for(n):
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and len(session.status().trials) < n:
            time.sleep(0.1)

    try:
        a = synthetic_trial(session, tmp_path / "a.csv", seed=1).read_bytes()
        b = synthetic_trial(session, tmp_path / "b.csv", seed=2).read_bytes()
        (inbox / "notes.txt").write_text("not a trial")
        (inbox / "a.csv").write_bytes(a)
        (inbox / "a.csv.done").touch()  # a marker: taken at once
        wait_for(1)
        assert [r.file for r in session.status().trials] == ["a.csv"]
        # b.csv is written in pieces, without a marker: taken only once its size settled
        with open(inbox / "b.csv", "wb") as fh:
            for k in range(0, len(b), 2000):
                fh.write(b[k : k + 2000])
                fh.flush()
                time.sleep(0.1)
        wait_for(2)
        (inbox / "dup.csv").write_bytes(a)  # same content as a.csv: changes nothing
        (inbox / "dup.csv.done").touch()
        (inbox / "bad.csv").write_bytes(b"t,q1\n0,0\n")
        (inbox / "bad.csv.done").touch()
        wait_line("dup.csv: already")
        wait_line("bad.csv: refused")
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
        reader.join(timeout=60)
        err = proc.stderr.read()
    out = "".join(lines)
    assert proc.returncode == 143, err  # stopped by SIGTERM, and says so
    assert [r.file for r in session.status().trials] == ["a.csv", "b.csv"]
    assert out.count("trial 1 (a.csv)") == 1 and out.count("trial 2 (b.csv)") == 1
    assert "b.csv: refused" not in out  # never taken while it was being written
    assert "dup.csv: already in the session as trial 1" in out
    assert "bad.csv: refused: " in out and "missing column 'q2'" in out
    assert out.count("notes.txt") == 1 and "notes.txt: ignored: a trial is a .csv file" in out
    assert "stopped watching; 4 file(s) handled" in out


def test_interrupted_new_can_be_redone(tmp_path):
    folder = tmp_path / "S"
    folder.mkdir()
    (folder / ".lock").touch()  # what a `new` killed before session.json leaves
    (folder / "reference.csv").write_text("half")
    with pytest.raises(ExoIlcInputError, match="not a session"):
        Session.open(folder)
    s = make_session(folder)
    assert s.status().trials == [] and (folder / "next_feedforward.csv").exists()
    with pytest.raises(ExoIlcInputError, match="a session already exists there"):
        make_session(folder)
    other = tmp_path / "full"
    other.mkdir()
    (other / "my_data.csv").write_text("x")
    with pytest.raises(ExoIlcInputError, match="exists and is not empty"):
        make_session(other)


@pytest.mark.parametrize("with_u", [False, True])
def test_sgn_pdd2_session_equals_the_law_on_the_plant_trial(tmp_path, with_u):
    """The paper's law uses u_k (base = total) and qdd: the session's update from a trial
    file (u rebuilt as u_ff + Kp e + Kv ed, or given) equals the law on the plant's data."""
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.sim.linearized import LinearizedPlant

    s = make_session(tmp_path / "S", law="sgn_pdd2")
    ref, fb = s.reference, s.feedback
    plant = LinearizedPlant(3, load_scenario().disturbance())
    u_ff = read_feedforward(s.root / "next_feedforward.csv").u_ff
    data = plant.run_trial(u_ff, ref, fb).data
    cols = ["t", *(f"{p}{j}" for p in ("q", "qd", "qdd") for j in (1, 2, 3))]
    table = [data.t, data.q, data.qd, data.qdd]
    if with_u:
        cols += ["u1", "u2", "u3"]
        table.append(data.u)
    (tmp_path / "trial.csv").write_bytes(csv_bytes(cols, np.column_stack(table)))
    assert s.add(tmp_path / "trial.csv").accepted
    want = load_scenario().paper_law().update(data).u_ff
    got = read_feedforward(s.root / "next_feedforward.csv").u_ff
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_providers_reach_the_law(tmp_path):
    """A law gets session_trials and the providers given to Session.open (as a callable of
    the session), through LawContext.providers."""
    s = make_session(tmp_path / "S", law="norm_optimal")
    synthetic_trial(s, tmp_path / "a.csv")
    s.add(tmp_path / "a.csv")
    seen = {}

    def providers(session):
        seen["session"] = session
        return {"nominal_mass": lambda: float(session.model.model.inertias[2].mass)}

    s2 = Session.open(s.root, providers=providers)
    law = s2.law  # built through the registry with these providers in its context
    assert law.name == "norm_optimal" and seen["session"] is s2
    got = s2.providers()
    assert set(got) == {
        "session_trials",
        "law_memory",
        "last_prediction",
        "patient_model",
        "linearize",
        "nominal_mass",
    }
    assert abs(got["nominal_mass"]() - 1.4) < 1e-9
    (trial,) = got["session_trials"]()
    np.testing.assert_array_equal(trial.q, read_trial_csv(tmp_path / "a.csv").data[:, 1:4])
    np.testing.assert_array_equal(trial.u_ff, 0.0)


def test_failed_new_leaves_no_folder(tmp_path):
    """A reference outside the joint limits is found only once the arm is loaded; the
    half-made folder is removed (it was ours), and a pre-existing empty one is left."""
    ref = Reference.quintic([np.pi / 2, np.pi / 4, 3.0], 0.5, 1e-3)  # elbow beyond 150 deg
    f = tmp_path / "ref.csv"
    f.write_bytes(csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([ref.t, ref.q])))
    with pytest.raises(ExoIlcInputError, match="q3 = .* rad is outside the joint's limits"):
        Session.create(tmp_path / "S", f)
    assert not (tmp_path / "S").exists()
    (tmp_path / "E").mkdir()
    with pytest.raises(ExoIlcInputError, match="outside the joint's limits"):
        Session.create(tmp_path / "E", f)
    assert not (tmp_path / "E" / "session.json").exists()


def test_a_bound_on_the_change_of_torque_between_trials_holds(tmp_path):
    """[law] max_torque_change: tau_ff of the next feedforward within that many N m of the last."""
    cfg = tmp_path / "gentle.toml"
    cfg.write_text("[law]\nmax_torque_change = 0.2\n")
    s = make_session(tmp_path / "S", config=cfg)
    before = read_feedforward(s.root / "next_feedforward.csv")
    r = s.add(synthetic_trial(s, tmp_path / "a.csv", scale=0.2))  # asks for a large update
    assert r.accepted
    after = read_feedforward(s.root / "next_feedforward.csv")
    step = np.abs(after.tau_ff - before.tau_ff).max()
    assert 0.05 < step <= 0.2 + 1e-9
