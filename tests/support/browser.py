"""Headless Chromium: a page's screenshot or DOM (:func:`chromium`), or a live page driven
through the DevTools protocol (:class:`Browser`)."""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

from tests.support.machine import CHROMIUM
from tests.support.serving import get_json


def chromium(html: Path, budget_ms: int, *extra: str) -> subprocess.CompletedProcess:
    """Headless Chromium on the page ``html`` for ``budget_ms`` of virtual time, ``extra`` flags."""
    profile = tempfile.mkdtemp()
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--window-size=800,600",
        f"--virtual-time-budget={budget_ms}",
        *extra,
        html.resolve().as_uri(),
    ]
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def screenshot(html: Path, out: Path, budget_ms: int) -> np.ndarray:
    """The page ``html`` after ``budget_ms`` of virtual time, as RGB pixels (saved to ``out``)."""
    chromium(html, budget_ms, f"--screenshot={out}")
    assert out.is_file(), "chromium wrote no screenshot"
    return np.asarray(Image.open(out).convert("RGB")).astype(int)


def arm_pixels(img: np.ndarray) -> np.ndarray:
    """Pixels in the forearm's orange (URDF rgba 0.9 0.45 0.15).

    Only the orange counts: the upper arm's blue is too close to meshcat's sky gradient to tell
    apart reliably, and nothing else in the scene is orange (an arm-free scene has none).
    """
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 150) & (g > 50) & (g < 170) & (b < 100) & (r - b > 100)


class Browser:
    """Headless Chromium driven through the DevTools protocol (tornado's websocket client)."""

    def __init__(self, chromium: str, profile: Path):
        import asyncio

        from tornado.websocket import websocket_connect

        self.proc = subprocess.Popen(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--remote-debugging-port=0",
             "--window-size=1200,900", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        deadline = time.monotonic() + 60
        while not (profile / "DevToolsActivePort").is_file():
            assert time.monotonic() < deadline, "chromium did not start"
            time.sleep(0.1)
        time.sleep(0.2)
        port = (profile / "DevToolsActivePort").read_text().split()[0]
        pages = get_json(f"http://127.0.0.1:{port}/json/list")
        ws = next(p["webSocketDebuggerUrl"] for p in pages if p["type"] == "page")
        self.loop = asyncio.new_event_loop()

        async def connect():
            return await websocket_connect(ws, max_message_size=2**27)

        self.conn = self.loop.run_until_complete(connect())
        self.events: list = []
        self.n = 0

    def call(self, method: str, **params):
        self.n += 1
        msg = json.dumps({"id": self.n, "method": method, "params": params})
        self._run(self.conn.write_message, msg)
        while True:
            reply = json.loads(self._run(self.conn.read_message))
            if reply.get("id") == self.n:
                assert "error" not in reply, reply
                return reply["result"]
            self.events.append(reply)

    def _run(self, method, *args):
        async def go():
            return await method(*args)

        return self.loop.run_until_complete(go())

    def js(self, expression: str):
        out = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return out["result"].get("value")

    def errors(self) -> list:
        self.js("1")  # collect the events sent so far
        out = []
        for e in self.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.exceptionThrown":
                out.append(p["exceptionDetails"].get("text"))
            elif m == "Runtime.consoleAPICalled" and p.get("type") == "error":
                out.append(str(p.get("args")))
            elif m == "Log.entryAdded" and p["entry"].get("level") == "error":
                out.append(p["entry"].get("text"))
        return out

    def close(self):
        self.conn.close()
        self.loop.close()
        self.proc.kill()
        self.proc.wait()
