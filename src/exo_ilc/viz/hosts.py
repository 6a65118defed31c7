"""Which ``Host`` a loopback web server answers: the defence against DNS rebinding.

A page of another site can make the browser resolve its own name to 127.0.0.1 and then
read a local server as if it were its own origin; what gives it away is the ``Host`` header,
which names the attacker's domain. The servers of exo-ilc (the session page, the meshcat
viewer) answer only requests that name them by a loopback name or by the address they
were explicitly served on.
"""

from __future__ import annotations

import ipaddress

__all__ = ["host_allowed"]


def host_allowed(value: str | None, host: str, port: int | None) -> bool:
    """Whether a request's ``Host`` header names this server (no DNS-rebinding page does).

    Parameters
    ----------
    value : str or None
        The request's ``Host`` header.
    host : str
        The address the server listens on (``--host``).
    port : int or None
        Its port; None: any port (a server that learns its port after its routes).

    Returns
    -------
    bool
        True for ``NAME:PORT`` with NAME 127.0.0.1, localhost, [::1] or ``host`` itself (IPv6
        in brackets); on a wildcard address (0.0.0.0, ::) also any IP address literal. A
        name a DNS server answers for (``attacker.example``) is never allowed.

    Examples
    --------
    >>> host_allowed("localhost:8000", "127.0.0.1", 8000)
    True
    >>> host_allowed("attacker.example:8000", "127.0.0.1", 8000)
    False
    """
    name, sep, given = (value or "").strip().lower().rpartition(":")
    if not sep or not given.isdigit() or (port is not None and given != str(port)):
        return False
    if name in ("127.0.0.1", "localhost", "[::1]", f"[{host}]" if ":" in host else host):
        return True
    if host in ("0.0.0.0", "::"):
        try:
            ipaddress.ip_address(name[1:-1] if name.startswith("[") else name)
        except ValueError:
            return False
        return True
    return False
