"""A live meshcat server bound to loopback only.

meshcat-python's own server (``meshcat-server``, and what ``meshcat.Visualizer()`` spawns)
binds its HTTP/WebSocket port on every interface although it prints 127.0.0.1. This module
runs meshcat's bridge in this process with the HTTP listener bound to the given host
(127.0.0.1 by default), serves a recorded scene to every browser that connects, and stops
cleanly on Ctrl-C: no server process is left behind.
"""

from __future__ import annotations

import functools
import sys

from meshcat.servers.zmqserver import ZMQWebSocketBridge

from exo_ilc.viz.scene import RecordingWindow

__all__ = ["LoopbackBridge", "serve", "LOOPBACK"]

LOOPBACK = "127.0.0.1"


class LoopbackBridge(ZMQWebSocketBridge):
    """meshcat's ZMQ/WebSocket bridge whose HTTP listener binds ``host`` only.

    Parameters
    ----------
    host : str
        Address to bind (default 127.0.0.1). The ZMQ socket binds the same address.
    port : int, optional
        HTTP port; default the first free one from 7000.
    """

    def __init__(self, host: str = LOOPBACK, port: int | None = None):
        super().__init__(host=host, port=port)

    def make_app(self):
        """The upstream tornado app, with ``listen`` pinned to this bridge's host (loopback)."""
        app = super().make_app()
        # Upstream calls app.listen(port) with no address: all interfaces. Pin it.
        app.listen = functools.partial(app.listen, address=self.host)
        return app


def serve(window: RecordingWindow, host: str = LOOPBACK, port: int | None = None, out=None):
    """Serve the recorded scene until interrupted (Ctrl-C or SIGINT/SIGTERM).

    Parameters
    ----------
    window : RecordingWindow
        The scene (e.g. ``build_playback(...).window``).
    host : str
        Address to bind; anything but loopback is reachable from the network (one warning
        line on ``out``).
    port : int, optional
    out : file, optional
        Where to print the URL and the SSH-tunnel hint (default stdout).
    """
    import signal

    out = out or sys.stdout
    if host not in (LOOPBACK, "localhost", "::1"):
        print(
            f"warning: serving on {host}: the viewer is reachable from the network, without "
            "authentication",
            file=out,
            flush=True,
        )
    bridge = LoopbackBridge(host=host, port=port)
    bridge.tree = window.tree
    port = bridge.fileserver_port
    print(f"meshcat viewer: {bridge.web_url}", file=out)
    print(
        "from another machine: ssh -N -L "
        f"{port}:127.0.0.1:{port} USER@THIS_HOST, then open http://127.0.0.1:{port}/static/",
        file=out,
    )
    print("Ctrl-C stops the server.", file=out, flush=True)

    def stop(*_):
        bridge.ioloop.add_callback_from_signal(bridge.ioloop.stop)

    # Ctrl-C and SIGTERM stop the loop; explicit so that a SIGINT ignored by a parent
    # shell does not leave the server running.
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        bridge.zmq_stream.close()
        bridge.zmq_socket.close(linger=0)
    print("server stopped", file=out, flush=True)
