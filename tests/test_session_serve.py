"""exo_ilc.session.serve: one warm server per session, its inbox, its page, its stop."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from exo_ilc.session.session import Session
from tests.support.browser import Browser
from tests.support.machine import CHROMIUM, need
from tests.support.serving import (
    SERVE,
    drop,
    get_json,
    listening_addresses,
    start_server,
    until,
    wait_records,
)
from tests.support.sessions import EXO_ILC, env, exoskeleton, make_session, plant_trial


@pytest.fixture
def served(tmp_path):
    session = make_session(tmp_path / "S", duration=0.5)
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    plant, scenario = exoskeleton(tmp_path)
    proc, url = start_server(session.root, inbox)
    try:
        yield session, inbox, plant, scenario, proc, url
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.slow
def test_server_takes_inbox_trials_once_beside_the_cli_and_stops_on_sigterm(served, tmp_path):
    session, inbox, plant, scenario, proc, url = served
    out = tmp_path / "out"
    out.mkdir()
    drop(inbox, plant_trial(session, plant, scenario, out / "trial_1.csv"))
    wait_records(session.root, 1)
    # a trial added by the CLI beside the server: serialized by the lock, seen by the server
    cli = plant_trial(session, plant, scenario, out / "trial_2.csv")
    subprocess.run([EXO_ILC, "session", "add", str(session.root), str(cli)], check=True, env=env())
    drop(inbox, plant_trial(session, plant, scenario, out / "trial_3.csv"))
    wait_records(session.root, 3)
    (inbox / "trial_3.csv").touch()  # touched again, same content: not added twice
    time.sleep(1.0)
    addresses = listening_addresses(proc.pid)
    assert addresses and all(a.startswith("127.0.0.1:") for a in addresses), addresses
    state = get_json(url + "api/state")
    assert [t["file"] for t in state["trials"]] == ["trial_1.csv", "trial_2.csv", "trial_3.csv"]
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 143
    lines = proc.stdout.read().splitlines()
    assert lines[-1].startswith("server stopped (3 trial file(s) handled)"), lines
    assert "already in the session as trial 3" in lines[-2], lines
    assert len(session.records()) == 3
    assert not any("internal error" in line for line in lines), lines
    # the same trials added by one process each (the CLI) give the same feedforwards: the
    # server's law was rebuilt from the records after the CLI's add
    fresh = make_session(tmp_path / "F", duration=0.5).root
    for name in ("trial_1.csv", "trial_2.csv", "trial_3.csv"):
        Session.open(fresh).add(inbox / name if (inbox / name).exists() else out / name)
    assert [r["next_sha256"] for r in session.records()] == [
        r["next_sha256"] for r in Session.open(fresh).records()
    ]


@pytest.mark.slow
def test_a_second_server_on_the_same_session_is_refused_with_one_line(served):
    session, inbox, _, _, proc, url = served
    second = subprocess.run(
        [sys.executable, "-c", SERVE, str(session.root), str(inbox)],
        capture_output=True,
        text=True,
        env=env(),
        timeout=120,
    )
    assert second.returncode == 2, second.stderr
    err = second.stderr.strip().splitlines()
    assert len(err) == 1 and "already served" in err[0] and str(proc.pid) in err[0], err
    assert get_json(url + "api/version")["version"] == "0-0"  # the first one carries on
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130


@pytest.mark.slow
def test_exclusion_from_the_page(served, tmp_path):
    session, inbox, plant, scenario, proc, url = served
    drop(inbox, plant_trial(session, plant, scenario, tmp_path / "trial_1.csv"))
    wait_records(session.root, 1)
    body = json.dumps({"trial": 1, "reason": "shoulder spasm"}).encode()
    req = urllib.request.Request(
        url + "api/exclude", data=body, method="POST", headers={"Content-Type": "application/json"}
    )
    with urllib.request.urlopen(req, timeout=60) as resp:
        x = json.loads(resp.read())
    assert x["trial"] == 1 and x["reason"] == "shoulder spasm" and x["new"]
    state = get_json(url + "api/state")
    assert state["trials"][0]["verdict"] == "excluded"
    assert state["trials"][0]["reason"] == "shoulder spasm"
    assert state["next"]["file"] == session.meta["initial_feedforward"]
    bad = urllib.request.Request(
        url + "api/exclude",
        data=b'{"trial": 9, "reason": "x"}',
        method="POST",
        headers={"Content-Type": "application/json"},
    )
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(bad, timeout=60)
    assert err.value.code == 400
    assert "9" in json.loads(err.value.read())["error"]


# ---------------------------------------------------------------------------- the page
@pytest.mark.browser
def test_the_page_shows_a_trial_added_by_another_process_without_a_reload(served, tmp_path):
    need("chromium", CHROMIUM, "apt-get install chromium")
    session, inbox, plant, scenario, proc, url = served
    out = tmp_path / "out"
    out.mkdir()
    drop(inbox, plant_trial(session, plant, scenario, out / "trial_1.csv"))
    wait_records(session.root, 1)
    browser = Browser(CHROMIUM, tmp_path / "profile")
    try:
        for domain in ("Runtime", "Log", "Page"):
            browser.call(f"{domain}.enable")
        browser.call("Page.navigate", url=url)
        rows = "document.querySelectorAll('#trials tbody tr').length"
        assert until(lambda: browser.js(rows) == 1, 30), browser.errors()
        browser.js("window.exoMark = 1")  # gone if the page reloads
        trial = plant_trial(session, plant, scenario, out / "trial_2.csv")
        subprocess.run([EXO_ILC, "session", "add", str(session.root), str(trial)], check=True,
                       env=env())  # fmt: skip
        t0 = time.monotonic()
        assert until(lambda: browser.js(rows) == 2, 3.0), "trial 2 not shown within 3 s"
        assert time.monotonic() - t0 <= 3.0
        assert browser.js("window.exoMark") == 1, "the page reloaded"
        text = browser.js("document.body.innerText")
        for words in ("trial_2.csv", "Joint angles (degrees)", "tolerance", "assist band",
                      "limit", "robot share", "next trial runs", "accepted"):  # fmt: skip
            assert words in text, words
        assert browser.js("document.querySelectorAll('svg path').length") > 10
        # the exclude button: the therapist's reason, then the row says so by itself
        browser.js("window.prompt = function () { return 'coughed'; }")
        browser.js("document.querySelector('button[data-trial=\"2\"]').click()")
        excluded = "document.querySelector('#trials tbody tr:nth-child(2)').className"
        assert until(lambda: browser.js(excluded) == "excluded", 10)
        assert session.store.exclusions()[0]["reason"] == "coughed"
        # the playback of the last trial is in the page
        frame = "document.getElementById('playback').src"
        assert until(lambda: "playback" in (browser.js(frame) or ""), 10)
        assert browser.errors() == []
    finally:
        browser.close()


@pytest.mark.slow
def test_a_server_killed_at_random_instants_loses_nothing_and_the_next_carries_on(tmp_path):
    import hashlib

    session = make_session(tmp_path / "S", duration=0.5)
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    plant, scenario = exoskeleton(tmp_path)
    files = [
        plant_trial(session, plant, scenario, out / f"trial_{k}.csv", noise=(k, 1e-6))
        for k in range(1, 5)
    ]
    shas = {hashlib.sha256(f.read_bytes()).hexdigest() for f in files}
    rng = np.random.default_rng(20)
    for f in files:
        proc, _ = start_server(session.root, inbox)
        drop(inbox, f)
        time.sleep(rng.uniform(0.0, 1.5))
        proc.kill()  # SIGKILL: no handler runs
        proc.wait()
        reader = Session.open(session.root)  # an independent reader
        records = reader.records()  # recovers the derived files under the lock
        assert [r["trial"] for r in records] == list(range(1, len(records) + 1))
        assert len({r["sha256"] for r in records}) == len(records)
        assert {r["sha256"] for r in records} <= shas
        last = reader.store.current_feedforward(reader.meta, records)
        assert reader.store.next_path.read_bytes() == (session.root / last).read_bytes()
    proc, url = start_server(session.root, inbox)  # the next start takes what is left
    try:
        wait_records(session.root, 4)
        time.sleep(0.5)
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 143
    records = Session.open(session.root).records()
    assert {r["sha256"] for r in records} == shas and len(records) == 4


def test_bad_server_arguments_are_one_line(tmp_path):
    import socket

    from exo_ilc.errors import ExoIlcInputError
    from exo_ilc.session.serve import serve

    session = make_session(tmp_path / "S")
    inbox = tmp_path / "inbox"
    inbox.mkdir()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ExoIlcInputError, match=f"--port {port}: cannot listen") as err:
            serve(session.root, inbox, port=port, log=lambda line: None)
    assert "\n" not in str(err.value)
    with pytest.raises(ExoIlcInputError, match="--inbox .*: folder not found"):
        serve(session.root, tmp_path / "nowhere", log=lambda line: None)
    with pytest.raises(ExoIlcInputError, match="--interval"):
        serve(session.root, inbox, interval=0, log=lambda line: None)
