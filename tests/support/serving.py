"""A session server as its own process, the inbox it reads, the sockets a process listens on."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from tests.support.sessions import env

#: A server process as the CLI would run it: an input error is one line and exit 2.
SERVE = """
import sys
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.session.serve import serve
try:
    sys.exit(serve(sys.argv[1], sys.argv[2], settle=30.0))
except ExoIlcInputError as exc:
    print(exc, file=sys.stderr)
    sys.exit(2)
"""


def start_server(root: Path, inbox: Path, script: str = SERVE):
    """Start ``script`` (default :data:`SERVE`) on ``root`` and ``inbox``: the process and its
    page's URL (the first line it printed says it)."""
    proc = subprocess.Popen(
        [sys.executable, "-c", script, str(root), str(inbox)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env(),
    )
    line = proc.stdout.readline()
    assert "page http://127.0.0.1:" in line, (line, proc.stderr.read() if proc.poll() else "")
    return proc, line.split("page ")[1].split()[0]


def drop(inbox: Path, source: Path) -> Path:
    """Hand a trial file to the inbox as an exoskeleton would: rename, then the marker."""
    target = inbox / source.name
    os.replace(source, target)
    (inbox / (source.name + ".done")).touch()
    return target


def wait_records(root: Path, n: int, timeout: float = 120.0) -> None:
    """Wait until the session ``root`` holds ``n`` records (fail after ``timeout`` s)."""
    deadline = time.monotonic() + timeout
    while len(list((root / "records").glob("*.json"))) < n:
        assert time.monotonic() < deadline, f"no record {n} after {timeout} s"
        time.sleep(0.05)


def get_json(url: str):
    """The JSON document at ``url``."""
    with urllib.request.urlopen(url, timeout=60) as resp:
        return json.loads(resp.read())


def until(condition, timeout: float, step: float = 0.05):
    """``condition()`` once it is true, polled every ``step`` s for ``timeout`` s; else its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(step)
    return condition()


def listening_addresses(pid: int) -> set[str]:
    """Local addresses of the TCP sockets in LISTEN state owned by process ``pid``."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = set()
    for table, family in (("/proc/net/tcp", 4), ("/proc/net/tcp6", 6)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state != "0A" or inode not in inodes:  # 0A = LISTEN
                continue
            addr_hex, port_hex = local.split(":")
            if family == 4:
                addr = socket.inet_ntop(socket.AF_INET, bytes.fromhex(addr_hex)[::-1])
            else:
                raw = bytes.fromhex(addr_hex)
                raw = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                addr = socket.inet_ntop(socket.AF_INET6, raw)
            found.add(f"{addr}:{int(port_hex, 16)}")
    return found


def free_port() -> int:
    """A TCP port free on 127.0.0.1 a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
