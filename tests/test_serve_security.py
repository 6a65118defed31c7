"""The session server against other web pages and hostile clients (a real server on loopback).

Another site's page in the therapist's browser (a cross-site form, a ``no-cors`` fetch, a
DNS-rebinding name), odd exclusion bodies, lying or missing ``Content-Length``, idle and
vanishing connections: each is refused or closed, nothing is excluded, and the server's
console says at most one line per client.
"""

from __future__ import annotations

import http.client
import json
import socket
import struct
import subprocess
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from tests.support.browser import Browser
from tests.support.machine import CHROMIUM, need
from tests.support.serving import start_server, until
from tests.support.sessions import EXO_ILC, env, make_session, synthetic_trial

#: A server whose connections time out after 1 s of silence and 3 s in all (10 and 60 s in
#: use), as the CLI runs it.
SERVE = """
import sys
import exo_ilc.session.serve as serve
serve.CONNECTION_TIMEOUT = 1.0
serve.CONNECTION_DEADLINE = 3.0
sys.exit(serve.serve(sys.argv[1], sys.argv[2], settle=30.0))
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    work = tmp_path_factory.mktemp("security")
    s = make_session(work / "S", law="norm_optimal")
    for i in (1, 2):
        s.add(synthetic_trial(s, work / f"trial_{i}.csv", seed=i))
    (work / "inbox").mkdir()
    proc, url = start_server(s.root, work / "inbox", script=SERVE)
    port = int(url.split("127.0.0.1:")[1].split("/")[0])
    lines = [f"page {url}"]  # the first line, read by start_server
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        yield s, port, proc, lines
    finally:
        proc.kill()
        proc.wait()


def request(port, method, path, body=None, headers=None, host=None):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    conn.putheader("Host", f"127.0.0.1:{port}" if host is None else host)
    for k, v in (headers or {}).items():
        conn.putheader(k, v)
    if body is not None and "Content-Length" not in (headers or {}):
        conn.putheader("Content-Length", str(len(body)))
    conn.endheaders(body)
    resp = conn.getresponse()
    raw = resp.read()
    kind = resp.getheader("Content-Type", "")
    out = resp.status, json.loads(raw) if kind == "application/json" else raw
    conn.close()
    return out


def exclude(port, doc, Host=None, **headers):  # noqa: N803 - the header's name
    body = doc if isinstance(doc, bytes) else json.dumps(doc).encode()
    headers = {"Content-Type": "application/json", **headers}
    return request(port, "POST", "/api/exclude", body, headers, host=Host)


@pytest.mark.slow
def test_the_page_and_the_api_answer_only_to_their_own_host(server):
    s, port, _, _ = server
    for host in ("attacker.example", f"attacker.example:{port}", f"127.0.0.1:{port + 1}", ""):
        for path in ("/", "/api/state", "/api/version", "/playback"):
            code, body = request(port, "GET", path, host=host)
            assert code == 421 and "Host" in body["error"], (host, path, code)
        assert exclude(port, {"trial": 1, "reason": "x"}, Host=host)[0] == 421, host
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"LOCALHOST:{port}", f"[::1]:{port}"):
        assert request(port, "GET", "/api/version", host=host)[0] == 200, host
    assert s.store.exclusions() == []


def test_an_exclusion_needs_json_from_the_pages_own_origin(server):
    s, port, _, _ = server
    body = json.dumps({"trial": 1, "reason": "forged"}).encode()
    for kind in ("text/plain", "application/x-www-form-urlencoded", "multipart/form-data", None):
        headers = {"Content-Type": kind} if kind else {}
        code, x = request(port, "POST", "/api/exclude", body, headers)
        assert code == 415 and "application/json" in x["error"], kind
    for origin in ("http://attacker.example", f"http://127.0.0.1:{port + 1}", "null"):
        code, x = exclude(port, {"trial": 1, "reason": "forged"}, Origin=origin)
        assert code == 403, origin
    code, _ = exclude(port, {"trial": 1, "reason": "forged"}, **{"Sec-Fetch-Site": "cross-site"})
    assert code == 403
    assert s.store.exclusions() == []


@pytest.mark.parametrize(
    "doc, words",
    [
        ({"trial": 1.9, "reason": "x"}, "trial: a whole trial number, got 1.9"),
        ({"trial": True, "reason": "x"}, "got true"),
        ({"trial": "1", "reason": "x"}, 'got "1"'),
        ({"trial": None, "reason": "x"}, "got null"),
        ({"trial": 1, "reason": {"a": 1}}, "reason: a line of text"),
        ({"trial": 1, "reason": ["a"]}, "reason: a line of text"),
        ({"trial": 1, "reason": "   "}, "reason: a line of text"),
        ({"trial": 1, "reason": "a\x00b"}, "no control characters"),
        ({"trial": 1, "reason": "\x1b[2J\x1b[31mred"}, "no control characters"),
        ({"trial": 1, "reason": "two\nlines"}, "no control characters"),
        ({"trial": 1, "reason": "x" * 501}, "at most 500 characters"),
        ({"trial": 1, "reason": "x", "admin": 1}, "unknown key 'admin'"),
        ([1, "x"], "not a JSON object"),
        (b"\xff\xfe", "not JSON"),
        (b"{", "not JSON"),
        (b"[" * 60000, "not JSON"),  # nested past the parser's recursion limit
        (b'{"trial": 1, "reason": "x", "trial": 1.5}', "got 1.5"),  # the last key counts
        ({"trial": 99, "reason": "x"}, "99"),
        ({"trial": 0, "reason": "x"}, "0"),
    ],
)
def test_a_bad_exclusion_is_refused_naming_what_is_wrong(server, doc, words):
    s, port, _, _ = server
    code, x = exclude(port, doc)
    assert code == 400 and words in x["error"], x
    assert "send JSON" not in x["error"] or "not" in x["error"]
    assert s.store.exclusions() == []


def test_bodies_are_bounded_whatever_the_headers_say(server):
    s, port, proc, _ = server
    base = {"Content-Type": "application/json"}
    for length in ("-1", "abc", "1e3", "", " "):
        code, _ = request(port, "POST", "/api/exclude", b"{}", {**base, "Content-Length": length})
        assert code == 411, length
    code, x = request(port, "POST", "/api/exclude", b"", {**base, "Content-Length": "300000000"})
    assert code == 413 and "at most 65536 bytes" in x["error"]
    # chunked: refused before a byte of the body is read
    code, _ = request(port, "POST", "/api/exclude", b"", {**base, "Transfer-Encoding": "chunked"})
    assert code == 411
    # a client that streams 20 MB under a lying header: answered, the rest never read
    rss = _rss(proc.pid)
    with socket.create_connection(("127.0.0.1", port), timeout=30) as c:
        c.sendall(
            f"POST /api/exclude HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: "
            "application/json\r\nContent-Length: -1\r\n\r\n".encode()
        )
        with pytest.raises(OSError):
            for _ in range(2000):
                c.sendall(b"x" * 10_000)
    assert _rss(proc.pid) - rss < 20e6
    assert s.store.exclusions() == []


def _rss(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        kb = next(line for line in f if line.startswith("VmRSS")).split()[1]
    return float(kb) * 1024


def _threads(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return int(next(line for line in f if line.startswith("Threads")).split()[1])


@pytest.mark.slow
def test_idle_connections_are_closed_and_bounded(server):
    _, port, proc, _ = server
    before = _threads(proc.pid)
    idle = [socket.create_connection(("127.0.0.1", port), timeout=30) for _ in range(200)]
    try:
        time.sleep(0.5)
        assert _threads(proc.pid) <= before + 40
        # the server closes a silent connection after its timeout (1 s here)
        assert until(lambda: _threads(proc.pid) <= before + 1, 10), _threads(proc.pid)
        assert idle[0].recv(1) == b""
        assert request(port, "GET", "/api/version")[0] == 200  # still serving
    finally:
        for c in idle:
            c.close()


@pytest.mark.slow
def test_a_client_that_trickles_its_headers_is_cut_off(server):
    """A byte every 0.5 s never trips the silence timeout; the deadline ends it."""
    _, port, _, _ = server
    start = time.monotonic()
    # a blocking socket: with a timeout, even an MSG_DONTWAIT peek would wait to read
    with socket.create_connection(("127.0.0.1", port)) as c:
        with pytest.raises(OSError):
            for ch in f"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-Slow: " + "a" * 40:
                c.sendall(ch.encode())
                time.sleep(0.5)
                try:
                    closed = c.recv(1, socket.MSG_DONTWAIT | socket.MSG_PEEK) == b""
                except BlockingIOError:  # nothing to read: still open
                    closed = False
                if closed:
                    raise ConnectionResetError("closed by the server")
    assert 2.5 < time.monotonic() - start < 8.0


def test_clients_that_leave_early_are_one_quiet_line_each(server):
    _, port, proc, lines = server
    said = len(lines)
    for _ in range(30):
        c = socket.create_connection(("127.0.0.1", port), timeout=30)
        c.sendall(f"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
        c.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        c.close()  # a reset, before the answer
    assert request(port, "GET", "/api/version")[0] == 200
    time.sleep(0.5)
    assert proc.poll() is None
    err = _nonblocking_stderr(proc)
    assert "Traceback" not in err and "Error" not in err, err
    left = [x for x in lines[said:] if "left before its answer" in x]
    assert len(left) <= 30 and all(len(x.splitlines()) == 1 for x in left)


def _nonblocking_stderr(proc) -> str:
    import os

    os.set_blocking(proc.stderr.fileno(), False)
    try:
        return proc.stderr.read() or ""
    except (BlockingIOError, TypeError):
        return ""


class _Attacker(BaseHTTPRequestHandler):
    page = ""

    def log_message(self, *args):
        pass

    def do_GET(self):  # noqa: N802
        body = self.page.encode()
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)


@pytest.mark.browser
def test_another_sites_page_cannot_exclude_a_trial_in_the_browser(server, tmp_path):
    """A cross-site form post and a no-cors fetch, then a fetch under a rebinding name."""
    s, port, _, _ = server
    chromium = need("chromium", CHROMIUM, "apt-get install chromium")
    target = f"http://127.0.0.1:{port}/api/exclude"
    _Attacker.page = f"""<html><body>
<form id="f" method="POST" action="{target}" enctype="text/plain" target="sink">
<input name='{{"trial": 1, "reason": "forged", "x": "' value='"}}'></form>
<iframe name="sink"></iframe>
<script>
fetch("{target}", {{method: "POST", mode: "no-cors", headers: {{"Content-Type": "text/plain"}},
  body: JSON.stringify({{trial: 2, reason: "forged"}})}});
fetch("{target}", {{method: "POST", headers: {{"Content-Type": "application/json"}},
  body: JSON.stringify({{trial: 2, reason: "forged"}})}}).catch(function () {{}});
document.getElementById("f").submit();
window.done = 1;
</script></body></html>"""
    evil = ThreadingHTTPServer(("127.0.0.1", 0), _Attacker)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    browser = Browser(chromium, tmp_path / "profile")
    try:
        browser.call("Page.enable")
        browser.call("Page.navigate", url=f"http://127.0.0.1:{evil.server_address[1]}/")
        assert until(lambda: browser.js("window.done") == 1, 30)
        time.sleep(2.0)
        # the page's own origin can (the exclude button's request)
        browser.call("Page.navigate", url=f"http://127.0.0.1:{port}/")
        assert until(lambda: browser.js("document.readyState") == "complete", 30)
        assert s.store.exclusions() == []
        call = (
            "fetch('api/exclude', {method: 'POST', headers: {'Content-Type': "
            "'application/json'}, body: JSON.stringify({trial: 2, reason: 'own page'})})"
            ".then(function (r) { window.code = r.status; })"
        )
        browser.js(call)
        assert until(lambda: browser.js("window.code") == 200, 30)
        assert [x["reason"] for x in s.store.exclusions()] == ["own page"]
    finally:
        browser.close()
        evil.shutdown()
        evil.server_close()


@pytest.mark.slow
def test_a_server_on_every_interface_warns_in_one_line_and_still_refuses_names(tmp_path):
    """--host 0.0.0.0: reachable by the machine's addresses (any IP literal as Host), never
    by a DNS name; the console says so in one line, no Python warning."""
    s = make_session(tmp_path / "S")
    (tmp_path / "inbox").mkdir()
    argv = [EXO_ILC, "session", "serve", str(s.root)]
    argv += ["--inbox", str(tmp_path / "inbox"), "--host", "0.0.0.0"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env())  # fmt: skip
    try:
        first, second = proc.stdout.readline(), proc.stdout.readline()
        assert "page http://0.0.0.0:" in first, (first, proc.stderr.read() if proc.poll() else "")
        assert second.startswith("warning: serving on 0.0.0.0: anyone who can reach"), second
        port = int(first.split("0.0.0.0:")[1].split("/")[0])
        for host, code in ((f"10.9.8.7:{port}", 200), (f"[fe80::1]:{port}", 200),
                           (f"localhost:{port}", 200), (f"evil.example:{port}", 421),
                           ("10.9.8.7:1", 421)):  # fmt: skip
            assert request(port, "GET", "/api/version", host=host)[0] == code, host
    finally:
        proc.terminate()
        proc.wait(timeout=60)
    assert "Warning" not in proc.stderr.read()


def test_a_loopback_server_names_its_ssh_tunnel(server):
    """On a headless machine the page is reached through a tunnel: the console says how."""
    _, port, _, lines = server
    assert until(lambda: len(lines) >= 2, 10), lines
    assert lines[1].strip() == (
        f"from another machine: ssh -N -L {port}:127.0.0.1:{port} USER@THIS_HOST, then open "
        f"http://127.0.0.1:{port}/"
    )
