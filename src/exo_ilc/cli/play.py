"""``exo-ilc play``: playback of a run as offline HTML or from a loopback server."""

from __future__ import annotations

import socket
from pathlib import Path

from exo_ilc.cli import common
from exo_ilc.errors import ExoIlcInputError

__all__ = ["add_parser", "check_bind", "run"]


def _iterations(text: str | None):
    if text is None:
        return None
    try:
        out = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ExoIlcInputError(
            f"--iterations: a comma-separated list of integers, got {text!r}"
        ) from None
    if not out:
        raise ExoIlcInputError("--iterations: empty list")
    return out


def _plant(name: str | None) -> str | None:
    """``--plant``: a registered plant (the registry is read when the command runs)."""
    if name is None:
        return None
    from exo_ilc.sim.plants import PLAYBACK_ORDER

    if name not in PLAYBACK_ORDER:
        raise ExoIlcInputError(
            f"--plant: unknown plant {name!r} (one of {', '.join(PLAYBACK_ORDER)})"
        )
    return name


def check_bind(host: str, port: int | None) -> None:
    """Make sure ``host`` (and ``port``, unless None) can be bound here, before serving.

    Parameters
    ----------
    host : str
        An address of this machine (``--host``).
    port : int or None
        The HTTP port (``--port``); None: any.

    Raises
    ------
    ExoIlcInputError
        One line naming the option: the address is not this machine's or the port is taken.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, 0))
        except OSError as exc:
            raise ExoIlcInputError(f"--host {host}: cannot listen there ({exc.strerror})") from None
    if port is None:
        return
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            raise ExoIlcInputError(f"--port {port}: cannot listen on it ({exc.strerror})") from None


def run(args) -> int:
    """Run ``exo-ilc play``; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    """
    from exo_ilc.session.playback import playback_data
    from exo_ilc.viz.scene import build_playback

    if not args.html and not args.serve:
        raise ExoIlcInputError("play: give --html FILE or --serve")
    port = args.port or None  # 0: the first free port from 7000, printed with the URL
    if args.html:
        from exo_ilc.io import check_outside_session

        check_outside_session(args.html, "--html")
    if args.serve:
        check_bind(args.host, port)
    data = playback_data(args.run_dir, _plant(args.plant), _iterations(args.iterations))
    playback = build_playback(data, speed=args.speed, fps=args.fps)
    if args.html:
        path = playback.write_html(args.html)
        print(
            f"wrote {path} ({playback.duration:.1f} s of animation, iterations "
            f"{', '.join(map(str, playback.iterations))})"
        )
    if args.serve:
        from exo_ilc.interrupt import Interrupted
        from exo_ilc.viz.server import serve

        with common.signals_seen() as signum:  # the server stops on SIGINT / SIGTERM
            try:
                serve(playback.window, host=args.host, port=port)
            except KeyboardInterrupt:  # a signal before the server's own handlers took over
                pass
        if signum() is not None:
            return common.report(Interrupted(signum()), "the server stopped")
    return 0


def add_parser(sub) -> None:
    """Register ``play`` on the ``exo-ilc`` subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    p = sub.add_parser(
        "play",
        help="play a run back in meshcat (a self-contained HTML file or a loopback server)",
        description="Play the recorded trials of a run folder (or of a session) back in "
        "meshcat: --html writes a self-contained page; --serve runs a viewer until SIGINT / "
        "SIGTERM (exit 130 / 143).",
    )
    p.add_argument(
        "run_dir", type=Path, help="folder written by `exo-ilc paper`, or a session folder"
    )
    p.add_argument(
        "--iterations",
        default=None,
        help="e.g. 1,10,100 (default: all kept); of a session, trial numbers",
    )
    p.add_argument(
        "--plant",
        metavar="NAME",
        default=None,
        help="which registered plant's trials of a run (default: the first it has in the "
        "plants' playback order, the nonlinear plant first)",
    )
    p.add_argument(
        "--speed",
        type=common.number(0.05, 20.0),
        default=1.0,
        help="playback speed, 0.05 to 20 (1 = real time)",
    )
    p.add_argument("--fps", type=common.integer(1, 240), default=30, help="1 to 240 (30)")
    p.add_argument("--html", default=None, help="write a self-contained HTML file")
    p.add_argument("--serve", action="store_true", help="start a live viewer (127.0.0.1)")
    p.add_argument(
        "--host",
        type=common.host,
        default="127.0.0.1",
        help="IP address to bind (default 127.0.0.1, this machine only)",
    )
    p.add_argument(
        "--port",
        type=common.port,
        default=None,
        help="HTTP port, 1 to 65535; 0 or none: the first free one from 7000 (printed)",
    )
    p.set_defaults(func=run)
