"""Playback: the exported HTML rendered in a real headless Chromium, and the loopback server."""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.studies.paper import PLAYBACK
from exo_ilc.viz.scene import PlaybackData, build_playback
from tests.support.browser import arm_pixels, chromium, screenshot
from tests.support.machine import CHROMIUM, NODE, need
from tests.support.serving import free_port, listening_addresses

EXO_ILC = str(Path(sys.executable).with_name("exo-ilc"))


@pytest.fixture(scope="module")
def run_dir(paper_run):
    return paper_run[1]  # the paper's scenario, 3 iterations, 1 and 3 kept


@pytest.mark.slow
def test_playback_scene_holds_arm_ghost_paths_and_animation(run_dir):
    assert (run_dir / PLAYBACK).stat().st_size > 500_000  # viewer JS inlined
    data = PlaybackData.from_run_dir(run_dir)
    assert data.plant == "nonlinear" and sorted(data.q) == [1, 3]
    pb = build_playback(data, speed=2.0, fps=20)
    paths = {"/".join(p) for p in _tree_paths(pb.window.tree)}
    for needed in ("meshcat/arm/visuals", "meshcat/ghost/visuals", "meshcat/paths/reference"):
        assert any(p.startswith(needed) for p in paths), needed
    assert any("paths/iteration_3" in p for p in paths)
    # two 5 s trials at double speed
    assert pb.duration == pytest.approx(5.0, abs=0.1)
    page = pb.static_html()
    assert "handle_command_bytearray" in page and "http://" not in page.split("<script>")[0]


def _tree_paths(tree, prefix=()):
    for name, child in list(tree.items()):
        yield (*prefix, name)
        yield from _tree_paths(child, (*prefix, name))


def test_bad_playback_requests(run_dir, tmp_path):
    with pytest.raises(ExoIlcInputError, match="were not kept"):
        PlaybackData.from_run_dir(run_dir, iterations=[2])
    with pytest.raises(ExoIlcInputError, match="no trajectories.npz"):
        PlaybackData.from_run_dir(tmp_path)
    with pytest.raises(ExoIlcInputError, match="speed"):
        build_playback(PlaybackData.from_run_dir(run_dir), speed=0.0)


def _cue_text(playback, animator: dict) -> str:
    """Text of the iteration cue, the page's script run in node with meshcat's animator stubbed.

    ``animator`` holds what the cue reads of ``viewer.animator``: meshcat's state at one
    moment of the animation (its clock ``time``, ``playing``, and its ``actions``).
    """
    script = playback.overlay().split("<script>", 1)[1].split("</script>", 1)[0]
    js = (
        "const vm = require('vm'); const cue = {innerHTML: ''};"
        "const ctx = {document: {getElementById: () => cue}, setInterval: () => 0,"
        f" viewer: {{animator: {json.dumps(animator)}}}}};"
        f"vm.runInNewContext({json.dumps(script)}, ctx); process.stdout.write(cue.innerHTML);"
    )
    out = subprocess.run([NODE, "-e", js], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>|&nbsp;", " ", out.stdout))


@pytest.mark.browser
def test_cue_names_the_pose_shown_while_playing_and_after_the_end(run_dir):
    need("node", NODE, "apt-get install nodejs: it runs the page's cue script")
    pb = build_playback(PlaybackData.from_run_dir(run_dir), speed=2.0, fps=20)
    # When the animation ends, meshcat pauses, resets its actions to time 0 and leaves the
    # arm at the last frame; its animator keeps the last frame's time.
    last = pb.duration - 1 / 20
    text = _cue_text(pb, {"time": last, "playing": False, "actions": [{"time": 0.0}]})
    assert "iteration 3 t = 5.0 s" in text, text
    # 1 s of animation into the second iteration, at double speed: 2 s into the trial.
    now = pb.segment + 1.0
    text = _cue_text(pb, {"time": now, "playing": True, "actions": [{"time": now}]})
    assert "iteration 3 t = 2.0 s" in text, text
    text = _cue_text(pb, {"time": 0.5, "playing": True, "actions": [{"time": 0.5}]})
    assert "iteration 1 t = 1.0 s" in text, text


@pytest.mark.browser
def test_exported_html_draws_the_arm_and_animates(run_dir, tmp_path):
    need("chromium", CHROMIUM, "apt-get install chromium")
    html = run_dir / PLAYBACK
    early = screenshot(html, tmp_path / "early.png", 1500)
    late = screenshot(html, tmp_path / "late.png", 4500)
    arm_early, arm_late = arm_pixels(early), arm_pixels(late)
    assert arm_early.sum() > 400, "the arm's colours are missing from the picture"
    assert arm_late.sum() > 400
    # The arm moved: its pixels changed place between the two times.
    moved = (arm_early ^ arm_late).sum()
    assert moved > 200, f"only {moved} arm pixels changed: the animation does not move"


@pytest.mark.browser
def test_exported_cue_shows_the_last_pose_once_the_animation_ends(run_dir, tmp_path):
    need("chromium", CHROMIUM, "apt-get install chromium")
    pb = build_playback(PlaybackData.from_run_dir(run_dir), speed=10.0, fps=10)
    html = pb.write_html(tmp_path / "fast.html")
    # 1 s of animation; the scene arrives asynchronously (virtual time passes meanwhile), so
    # the budget is generous: once the animation has ended nothing renders and time is cheap.
    # On a loaded machine the frames come slower than virtual time: a budget that ends
    # before the last frame shows a cue still on its way, so a longer one is tried then.
    for budget in (30_000, 120_000, 300_000):
        dom = chromium(html, int(pb.duration * 1000) + budget, "--dump-dom").stdout
        cue = re.search(r'<div id="exo-ilc-cue"[^>]*>(.*?)</div>', dom, re.S)
        assert cue, "no cue in the page"
        text = re.sub(r"\s+", " ", re.sub(r"<[^>]+>|&nbsp;", " ", cue.group(1)))
        if "t = 5.0 s" in text:
            break
    assert "iteration 3 t = 5.0 s" in text, text


@pytest.mark.slow
def test_serve_listens_on_loopback_only_and_stops_cleanly(run_dir):
    port = free_port()
    proc = subprocess.Popen(
        [EXO_ILC, "play", str(run_dir), "--serve", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        url = None
        deadline = time.time() + 60
        while time.time() < deadline and url is None:
            line = proc.stdout.readline()
            if line.startswith("meshcat viewer:"):
                url = line.split(": ", 1)[1].strip()
            if proc.poll() is not None:
                break
        assert url == f"http://127.0.0.1:{port}/static/", proc.stderr.read()
        addresses = listening_addresses(proc.pid)
        assert addresses, "the server listens on nothing"
        assert all(a.startswith("127.0.0.1:") for a in addresses), addresses
        with urllib.request.urlopen(url, timeout=10) as resp:
            assert resp.status == 200 and b"meshcat" in resp.read().lower()
        # a DNS-rebinding name is refused, for the page and for the scene's websocket
        import http.client

        for path, extra in (("/static/", {}), ("/", {"Upgrade": "websocket"})):
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("GET", path, headers={"Host": f"attacker.example:{port}", **extra})
            assert conn.getresponse().status == 421, path
            conn.close()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
