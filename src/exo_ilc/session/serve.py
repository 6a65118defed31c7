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

What another web page in the therapist's browser could try is refused: every request must
name this server in its ``Host`` (:func:`host_allowed`: no DNS rebinding), and the exclusion
must come as ``application/json`` (a cross-site form or ``no-cors`` fetch cannot send it
without a preflight, which is never granted) from the page's own origin when the browser
names one. Bodies are read up to :data:`MAX_BODY` bytes whatever the headers say (a
``Content-Length`` is required; chunked bodies are refused), each connection is closed after
:data:`CONNECTION_TIMEOUT` s of silence and after :data:`CONNECTION_DEADLINE` s in all, at
most :data:`MAX_CONNECTIONS` are served at once, and a client that leaves early is one line
in the log.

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
import socket
import sys
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.session.report import last_trial_playback, page_data, page_html, version
from exo_ilc.session.session import Session
from exo_ilc.session.status import printable_name
from exo_ilc.session.store import LOCK_WAIT
from exo_ilc.session.watch import check_inbox, check_watch_arguments, watch
from exo_ilc.viz.hosts import host_allowed

__all__ = [
    "LOOPBACK",
    "MAX_BODY",
    "SessionServer",
    "host_allowed",
    "exclusion_request",
    "server_lock",
    "serve",
]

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


#: Largest request body (bytes): an exclusion is a trial number and one line of reason.
MAX_BODY = 65536
#: Longest reason for an exclusion (characters).
MAX_REASON = 500
#: Seconds a connection may stay silent before the server closes it.
CONNECTION_TIMEOUT = 10.0
#: Seconds a connection may last in all (one request: a client sending its headers a byte
#: at a time, or never reading the answer, is cut off then).
CONNECTION_DEADLINE = 60.0
#: Connections served at once; further ones are closed at once until one ends.
MAX_CONNECTIONS = 32


class RequestRefused(Exception):
    """A request the server answers with ``status`` and one line, without acting on it."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def exclusion_request(body: bytes) -> tuple[int, str]:
    """The trial and reason of an ``/api/exclude`` body, checked strictly.

    Parameters
    ----------
    body : bytes
        The request's body: a JSON object ``{"trial": k, "reason": "..."}``, nothing else.

    Returns
    -------
    (int, str)

    Raises
    ------
    RequestRefused
        400 naming what is wrong: not JSON, not an object, an unknown key, a trial that is not
        a whole number (``1.9``, ``true``, ``"1"``), a reason that is not text, is empty, is
        longer than :data:`MAX_REASON` or holds control characters.

    Examples
    --------
    >>> exclusion_request(b'{"trial": 2, "reason": "a cough"}')
    (2, 'a cough')
    """
    try:
        doc = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):  # RecursionError: [[[[...
        raise RequestRefused(400, 'body: not JSON; send {"trial": k, "reason": "..."}') from None
    if not isinstance(doc, dict):
        raise RequestRefused(400, 'body: not a JSON object; send {"trial": k, "reason": "..."}')
    unknown = sorted(set(doc) - {"trial", "reason"})
    if unknown:
        raise RequestRefused(400, f"body: unknown key {printable_name(unknown[0])!r}")
    trial, reason = doc.get("trial"), doc.get("reason")
    if type(trial) is not int:
        raise RequestRefused(400, f"trial: a whole trial number, got {json.dumps(trial)}")
    if not isinstance(reason, str) or not reason.strip():
        raise RequestRefused(400, "reason: a line of text saying why, got " + json.dumps(reason))
    if len(reason) > MAX_REASON:
        raise RequestRefused(400, f"reason: at most {MAX_REASON} characters, got {len(reason)}")
    if not reason.isprintable():
        raise RequestRefused(400, "reason: one line of printable text (no control characters)")
    return trial, reason.strip()


def _media_type(value: str | None) -> str:
    return (value or "").split(";")[0].strip().lower()


def _check_own_page(headers) -> None:
    """Refuse a change that a page of another site may have sent (403, 415).

    A page of another site can post a form or a no-cors fetch here, but not with this
    content type (it needs a preflight the server never grants), and its browser names its
    origin.
    """
    origin = headers.get("Origin")
    own = "http://" + headers.get("Host", "").strip().lower()
    if origin is not None and origin.strip().lower() != own:
        raise RequestRefused(403, "only the session's own page may change it")
    if headers.get("Sec-Fetch-Site", "same-origin") not in ("same-origin", "none"):
        raise RequestRefused(403, "only the session's own page may change it")
    if _media_type(headers.get("Content-Type")) != "application/json":
        raise RequestRefused(415, "Content-Type: application/json is required")


class _Server(ThreadingHTTPServer):
    """A threading HTTP server with a bound on simultaneous connections and quiet errors."""

    daemon_threads = True
    request_queue_size = 64  # the listen backlog: a burst of page requests is not dropped

    def __init__(self, address, handler, log):
        self.log = log
        if ":" in address[0]:
            self.address_family = socket.AF_INET6
        self.slots = threading.BoundedSemaphore(MAX_CONNECTIONS)
        self.deadlines: dict = {}  # connection -> time.monotonic() it must end by
        self.deadlines_lock = threading.Lock()
        super().__init__(address, handler)
        threading.Thread(target=self._cut_late, name="session-page-deadlines", daemon=True).start()

    def watch(self, connection) -> None:
        with self.deadlines_lock:
            self.deadlines[connection] = time.monotonic() + CONNECTION_DEADLINE

    def forget(self, connection) -> None:
        with self.deadlines_lock:
            self.deadlines.pop(connection, None)

    def _cut_late(self) -> None:
        """Shut connections past their deadline (the thread serving one then ends quietly)."""
        while True:
            time.sleep(min(0.25, CONNECTION_DEADLINE / 4))
            now = time.monotonic()
            with self.deadlines_lock:
                late = [c for c, t in self.deadlines.items() if t <= now]
                for c in late:
                    del self.deadlines[c]
            for c in late:
                with contextlib.suppress(OSError):
                    c.shutdown(socket.SHUT_RDWR)

    def process_request(self, request, client_address):
        if not self.slots.acquire(blocking=False):  # too many at once: this one is closed
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self.slots.release()
            raise

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            self.slots.release()

    def handle_error(self, request, client_address):
        exc = sys.exc_info()[1]
        if isinstance(exc, (ConnectionError, TimeoutError)):
            self.log(f"page: a client ({client_address[0]}) left before its answer")
            return
        super().handle_error(request, client_address)


def _handler(server: SessionServer, log: Callable[[str], None], host: str, port: int):
    class Handler(BaseHTTPRequestHandler):
        timeout = CONNECTION_TIMEOUT  # per connection: a silent client is closed

        def setup(self):
            super().setup()
            self.server.watch(self.connection)

        def finish(self):
            self.server.forget(self.connection)
            with contextlib.suppress(OSError):  # a client gone mid-answer: nothing to flush
                super().finish()

        def log_message(self, format, *args):  # noqa: A002 - the base class's name
            pass

        def _send(self, code: int, body: bytes, kind: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.send_header("X-Frame-Options", "SAMEORIGIN")
            self.end_headers()
            self.wfile.write(body)

        def _json(self, code: int, obj) -> None:
            self._send(code, json.dumps(obj).encode(), "application/json")

        def _check_host(self) -> None:
            if not host_allowed(self.headers.get("Host"), host, port):
                raise RequestRefused(421, "this page answers only to its own address (Host)")

        def _body(self) -> bytes:
            if "Transfer-Encoding" in self.headers:
                raise RequestRefused(411, "send the body with a Content-Length, not chunked")
            length = (self.headers.get("Content-Length") or "").strip()
            if not (length.isascii() and length.isdigit()):
                raise RequestRefused(411, "Content-Length: a byte count is required")
            n = int(length)
            if n > MAX_BODY:
                self.close_connection = True
                raise RequestRefused(413, f"body: at most {MAX_BODY} bytes, got {n}")
            body = self.rfile.read(n)
            if len(body) != n:
                raise RequestRefused(400, f"body: {len(body)} of {n} bytes arrived")
            return body

        def do_GET(self):  # noqa: N802 - http.server's name
            path = self.path.split("?")[0]
            try:
                self._check_host()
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
            except RequestRefused as exc:
                self.close_connection = True
                self._json(exc.status, {"error": str(exc)})
            except ExoIlcInputError as exc:
                self._json(409, {"error": str(exc)})

        def do_POST(self):  # noqa: N802 - http.server's name
            try:
                self._check_host()
                if self.path.split("?")[0] != "/api/exclude":
                    raise RequestRefused(404, f"no action {self.path}")
                _check_own_page(self.headers)
                trial, reason = exclusion_request(self._body())
                x = server.exclude(trial, reason)
            except RequestRefused as exc:
                self.close_connection = True
                self._json(exc.status, {"error": str(exc)})
                return
            except ExoIlcInputError as exc:
                self._json(400, {"error": " ".join(str(exc).split())})
                return
            if x.get("new"):
                log(f"trial {x['trial']} excluded from the learning: {printable_name(x['reason'])}")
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
        Address of the page (default loopback; anything else is logged as a warning: no
        authentication). Requests whose ``Host`` is neither a loopback name nor this
        address, with the port, are refused (:func:`host_allowed`).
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
    check_inbox(session, inbox)
    with server_lock(session.root) as announce:
        server = SessionServer(session)
        try:
            http = _Server((host, int(port)), None, log)
        except OSError as exc:
            raise ExoIlcInputError(
                f"--port {port}: cannot listen on {host}: {exc.strerror}"
            ) from None
        bound = http.server_address[1]
        http.RequestHandlerClass = _handler(server, log, host, bound)
        name = f"[{host}]" if ":" in host else host
        url = f"http://{name}:{bound}/"
        announce(f"pid {os.getpid()}, {url}")
        thread = threading.Thread(target=http.serve_forever, name="session-page", daemon=True)
        thread.start()
        try:
            _log_address(log, session, url, host, name, bound)
            state: dict = {"signal": None}
            handled = 0
            if not _warm(server, state):
                log("server stopped while starting (0 trial file(s) handled)")
                return 128 + state["signal"]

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


def _log_address(log: Callable, session: Session, url: str, host: str, name: str, bound: int):
    """The page's address, and how to reach it from elsewhere (or a warning off loopback)."""
    log(f"session {session.root}: page {url} (loopback only unless --host)")
    if host in (LOOPBACK, "localhost", "::1"):
        log(
            f"from another machine: ssh -N -L {bound}:{name}:{bound} USER@THIS_HOST, "
            f"then open http://127.0.0.1:{bound}/"
        )
    else:
        log(
            f"warning: serving on {host}: anyone who can reach this address can read "
            "the session and exclude trials (no authentication)"
        )


def _warm(server: SessionServer, state: dict) -> bool:
    """Warm the server's law; False when SIGINT / SIGTERM came first (``state["signal"]``)."""
    import signal

    def early(signum, frame):  # before the inbox is watched: nothing to finish
        state["signal"] = signum
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, early) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.warm()
    except KeyboardInterrupt:
        return False
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return True
