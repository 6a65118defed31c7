"""A warm session server: the inbox watched, the law kept in memory, the therapist's page.

:func:`serve` is one long-running process per session. It opens the session once and keeps
the arm, the law (with the patient model identified from the session's trials) and the
compiled kernels warm, takes complete trial files from an inbox exactly once (the rules and
the store of :func:`exo_ilc.session.watch.watch` and :meth:`Session.add`: every add holds the
session's lock, so ``exo-ilc session add | status | exclude`` keep working beside it; a law
that another process made stale is rebuilt from the records), and serves the therapist's
page (:mod:`exo_ilc.session.report`) on loopback:

* ``GET /`` the page; ``GET /api/state`` its data (JSON); ``GET /api/version`` a token that
  changes when a trial or an exclusion lands (the page polls it and redraws by itself);
  ``GET /playback`` the meshcat playback of the last trial;
* ``POST /api/exclude`` ``{"trial": k, "reason": "..."}``: :meth:`Session.exclude`.

Only one server runs per session: it holds ``DIR/.server`` (``fcntl.flock``, released by the
kernel when the process dies) and a second one is refused with one line. SIGINT / SIGTERM
stop it after the add in progress, with one line.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import threading
import warnings
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.session.report import last_trial_playback, page_data, page_html, version
from exo_ilc.session.session import Session
from exo_ilc.session.store import LOCK_WAIT
from exo_ilc.session.watch import check_watch_arguments, watch

__all__ = ["LOOPBACK", "SessionServer", "server_lock", "serve"]

LOOPBACK = "127.0.0.1"


@contextlib.contextmanager
def server_lock(root):
    """Hold ``DIR/.server`` for a server's life; refuse when another server holds it.

    Parameters
    ----------
    root : path-like
        The session folder.

    Raises
    ------
    ExoIlcInputError
        Another server runs on this session (one line naming its pid and address).
    """
    path = Path(root) / ".server"
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
            who = os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
            raise ExoIlcInputError(
                f"session {root} is already served ({who}); stop that server first"
            ) from None

        def announce(text: str) -> None:
            os.ftruncate(fd, 0)
            os.pwrite(fd, text.encode(), 0)

        announce(f"pid {os.getpid()}")
        yield announce
    finally:
        os.close(fd)


class SessionServer:
    """The server's state: one warm :class:`Session`, its adds serialized with the page's.

    Parameters
    ----------
    session : Session
        The session whose law stays warm (the adds and exclusions go through it).
    """

    def __init__(self, session: Session):
        self.session = session
        # The page reads through a Session of its own (its own caches; the folder's lock
        # serializes it with the adds), so drawing the page never delays an add.
        self.reader = Session.open(session.root, wait=session.wait)
        self.busy = threading.Lock()
        self._page = threading.Lock()
        self._signals: dict = {}
        self._playback: tuple | None = None

    def warm(self) -> None:
        """Build the law now (the patient model from the stored trials) and the page's caches."""
        with self.busy:
            s = self.session
            records = s.records()
            s._law_seen = (len(records), len(s.store.exclusions()))
            s.law  # noqa: B018 - built for its side effect
            s.tau_ff(s.next_feedforward().u_ff)

    def add(self, path):
        """Add one trial file (see :meth:`Session.add`).

        Parameters
        ----------
        path : path-like
        """
        with self.busy:
            return self.session.add(path)

    def exclude(self, trial, reason) -> dict:
        """Exclude a trial (see :meth:`Session.exclude`).

        Parameters
        ----------
        trial : int
        reason : str
        """
        with self.busy:
            return self.session.exclude(trial, reason)

    def state(self) -> dict:
        """The page's data (:func:`~exo_ilc.session.report.page_data`)."""
        with self._page:
            return page_data(self.reader, self._signals)

    def playback(self) -> str:
        """The last trial's playback page (built once per version)."""
        with self._page:
            v = version(self.reader)
            if self._playback is None or self._playback[0] != v:
                page = last_trial_playback(self.reader)
                self._playback = (v, page or "<p>no trial yet</p>")
            return self._playback[1]


def _handler(server: SessionServer, log: Callable[[str], None]):
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, format, *args):  # noqa: A002 - the base class's name
            pass

        def _send(self, code: int, body: bytes, kind: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def _json(self, code: int, obj) -> None:
            self._send(code, json.dumps(obj).encode(), "application/json")

        def do_GET(self):  # noqa: N802 - http.server's name
            path = self.path.split("?")[0]
            try:
                if path in ("/", "/index.html"):
                    self._send(200, page_html().encode(), "text/html; charset=utf-8")
                elif path == "/api/version":
                    self._json(200, {"version": version(server.session)})
                elif path == "/api/state":
                    self._json(200, server.state())
                elif path == "/favicon.ico":
                    self._send(204, b"", "image/x-icon")
                elif path == "/playback":
                    self._send(200, server.playback().encode(), "text/html; charset=utf-8")
                else:
                    self._json(404, {"error": f"no page {path}"})
            except ExoIlcInputError as exc:
                self._json(409, {"error": str(exc)})

        def do_POST(self):  # noqa: N802 - http.server's name
            if self.path.split("?")[0] != "/api/exclude":
                self._json(404, {"error": f"no action {self.path}"})
                return
            try:
                n = min(int(self.headers.get("Content-Length") or 0), 65536)
                body = json.loads(self.rfile.read(n) or b"{}")
                x = server.exclude(body.get("trial"), body.get("reason"))
            except (ValueError, AttributeError):
                self._json(400, {"error": 'send JSON {"trial": k, "reason": "..."}'})
                return
            except ExoIlcInputError as exc:
                self._json(400, {"error": str(exc)})
                return
            if x.get("new"):
                log(f"trial {x['trial']} excluded from the learning: {x['reason']}")
            self._json(200, x)

    return Handler


def serve(
    root,
    inbox,
    host: str = LOOPBACK,
    port: int = 0,
    interval: float = 0.05,
    settle: float = 2.0,
    wait: float = LOCK_WAIT,
    log: Callable[[str], None] = print,
) -> int:
    """Run the warm session server until Ctrl-C or SIGTERM.

    Parameters
    ----------
    root : path-like
        The session folder (``exo-ilc session new``).
    inbox : path-like
        The folder the exoskeleton drops trial files into (see
        :func:`~exo_ilc.session.watch.complete_files`: a ``NAME.done`` marker, or unchanged for
        ``settle`` s).
    host : str
        Address of the page (default loopback; anything else warns: no authentication).
    port : int
        HTTP port; 0 picks a free one (the log's first line names the address).
    interval : float
        Seconds between two looks at the inbox.
    settle : float
        Seconds a file without a marker must stay unchanged.
    wait : float
        Bounded wait for the session's lock (s), as every command's ``--wait``.
    log : callable
        Receives one line per event.

    Returns
    -------
    int
        Exit status: 0, or 130 / 143 when SIGINT / SIGTERM stopped it.

    Raises
    ------
    ExoIlcInputError
        Not a session, bad arguments, no inbox, another server on this session, or a port
        that cannot be bound (one line).
    """
    import signal

    check_watch_arguments(interval, settle)
    session = Session.open(root, wait=wait)
    if not Path(inbox).is_dir():
        raise ExoIlcInputError(f"--inbox {inbox}: folder not found")
    if host not in (LOOPBACK, "localhost", "::1"):
        warnings.warn(
            f"serving on {host}: the page is reachable from the network, without authentication",
            stacklevel=2,
        )
    with server_lock(session.root) as announce:
        server = SessionServer(session)
        try:
            http = ThreadingHTTPServer((host, int(port)), _handler(server, log))
        except OSError as exc:
            raise ExoIlcInputError(
                f"--port {port}: cannot listen on {host}: {exc.strerror}"
            ) from None
        http.daemon_threads = True
        url = f"http://{host}:{http.server_address[1]}/"
        announce(f"pid {os.getpid()}, {url}")
        thread = threading.Thread(target=http.serve_forever, name="session-page", daemon=True)
        thread.start()
        try:
            log(f"session {session.root}: page {url} (loopback only unless --host)")
            state: dict = {"signal": None}
            handled = 0

            def early(signum, frame):  # before the inbox is watched: nothing to finish
                state["signal"] = signum
                raise KeyboardInterrupt

            previous = {sig: signal.signal(sig, early) for sig in (signal.SIGINT, signal.SIGTERM)}
            try:
                server.warm()
            except KeyboardInterrupt:
                log("server stopped while starting (0 trial file(s) handled)")
                return 128 + state["signal"]
            finally:
                for sig, handler in previous.items():
                    signal.signal(sig, handler)

            def events(line: str) -> None:  # the server says its own first and last line
                if not line.startswith(("watching ", "stopped watching")):
                    log(line)

            handled = watch(
                session, inbox, interval, settle, log=events, add=server.add, state=state
            )
        finally:
            http.shutdown()
            http.server_close()
    sig = state.get("signal")
    code = 128 + sig if sig in (signal.SIGINT, signal.SIGTERM) else 0
    log(f"server stopped ({handled} trial file(s) handled); the session is as committed")
    return code
