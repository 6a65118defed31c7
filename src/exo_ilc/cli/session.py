"""``exo-ilc session new | add | status | watch``: a therapy session with a real exoskeleton.

Bad input prints one line and exits with code 2; a session whose lock another command holds
for longer than ``--wait`` prints one line and exits with code 75 (``EX_TEMPFAIL``: try
again); SIGINT / SIGTERM print one line saying what was kept and exit with 130 / 143.
"""

from __future__ import annotations

import json
import re
import sys

from exo_ilc.cli import common
from exo_ilc.errors import ExoIlcInputError

__all__ = ["add_parser", "parse_columns", "EXIT_BUSY", "MAX_WAIT", "MAX_INTERVAL"]

#: Exit code of a command that found the session busy (sysexits' EX_TEMPFAIL).
EXIT_BUSY = common.EXIT_BUSY
#: Largest ``--wait`` and ``--settle`` (s): a day.
MAX_WAIT = 86_400.0
#: Largest ``--interval`` (s) of ``watch``: an hour.
MAX_INTERVAL = 3_600.0

_COLUMN = re.compile(r"^(-?)([^-+\s,][^\s,]*)$")

_ADD_EXIT = (
    "The TRIALs are checked first, then added in the order given, one line each. Exit codes: "
    "0 every trial handled (added, or already in the session; a trial the session rejects "
    "still counts); 2 a trial could not be read or was refused: nothing was added, not even "
    "the trials before it (add them again once the refused one is fixed or left out); 75 the "
    "session was busy (nothing added); 130 / 143 SIGINT / SIGTERM: the trials being added "
    "are finished first, then the command stops and says so."
)


def parse_columns(text: str | None) -> list[str] | None:
    """``--columns``: comma-separated column names, each with at most one leading ``-``.

    Parameters
    ----------
    text : str or None
        The option's value, e.g. ``-arm_add_r,arm_flex_r,elbow_flex_r``.

    Returns
    -------
    list of str or None
        The names as given (a leading ``-`` flips that joint's sign).

    Raises
    ------
    ExoIlcInputError
        An empty name, a name starting with ``--`` or ``+``, or a column given twice.

    Examples
    --------
    >>> parse_columns("-a,b,c")
    ['-a', 'b', 'c']
    """
    if text is None:
        return None
    out, seen = [], set()
    for item in text.split(","):
        m = _COLUMN.match(item.strip())
        if m is None:
            raise ExoIlcInputError(
                f"--columns: {item.strip()!r} is not a column name with at most one leading "
                "'-' (e.g. --columns=-arm_add_r,arm_flex_r,elbow_flex_r)"
            )
        if m.group(2) in seen:
            raise ExoIlcInputError(f"--columns: column {m.group(2)!r} is given twice")
        seen.add(m.group(2))
        out.append(m.group(0))
    return out


def _cmd_new(args) -> int:
    from exo_ilc.session.session import Session

    s = Session.create(
        args.dir,
        args.reference,
        law=args.law,
        config=args.config,
        urdf=args.urdf,
        body_mass=args.body_mass,
        height=args.height,
        sex=args.sex,
        columns=parse_columns(args.columns),
        dt=args.dt,
        wait=args.wait,
    )
    ref = s.reference
    print(
        f"session {s.root}: law {s.law_name}, reference {ref.t.size} samples "
        f"(dt = {ref.dt:g} s, T = {ref.duration:g} s), arm {s.meta['arm']['source']}; "
        f"wrote {s.store.next_path}"
    )
    return 0


def _cmd_add(args) -> int:
    from exo_ilc.interrupt import deferred_signals, received
    from exo_ilc.session.session import Session

    s = Session.open(args.dir, wait=args.wait)
    with deferred_signals():  # a signal lets the add finish: the trials are in or not
        results = s.add_many(args.trials)
    for result in results:
        print(result.message(), flush=True)
    signum = received()
    if signum is not None:
        from exo_ilc.interrupt import Interrupted

        return common.report(Interrupted(signum), f"the {len(results)} trial(s) are in the session")
    return 0


def _cmd_status(args) -> int:
    from exo_ilc.session.session import Session

    s = Session.open(args.dir, wait=args.wait)
    st = s.status()
    if not args.no_figure and st.save_figure(args.figure) is None:
        print("exo-ilc: the session folder is read-only: no status.png written", file=sys.stderr)
    if args.json:
        print(json.dumps(st.to_json(), indent=1))
    else:
        print(st.table())
    return 0


def _cmd_watch(args) -> int:
    from exo_ilc.session.session import Session
    from exo_ilc.session.watch import check_watch_arguments, watch

    check_watch_arguments(args.interval, args.settle)
    s = Session.open(args.dir, wait=args.wait)
    kept = "the files handled are in the session; the others stay in the inbox"
    with common.signals_seen() as signum:
        try:
            handled = watch(
                s,
                args.inbox,
                interval=args.interval,
                settle=args.settle,
                log=lambda line: print(line, flush=True),
                once=args.once,
            )
        except BrokenPipeError as exc:  # `watch ... | head`: stopped after the current file
            return common.report(exc, kept)
        except KeyboardInterrupt:  # a signal before the watcher's loop took over
            handled = None
    if signum() is not None:  # the watcher stopped on SIGINT / SIGTERM
        from exo_ilc.interrupt import Interrupted

        if handled is not None:
            kept = f"the {handled} file(s) handled are in the session; the others stay in the inbox"
        return common.report(Interrupted(signum()), kept)
    return 0


def _cmd_serve(args) -> int:
    from exo_ilc.session.serve import serve

    return serve(
        args.dir,
        args.inbox,
        host=args.host,
        port=args.port or 0,
        settle=args.settle,
        wait=args.wait,
        log=lambda line: print(line, flush=True),
    )


def _cmd_report(args) -> int:
    from exo_ilc.session.report import write_report

    print(f"wrote {write_report(args.dir, args.html)}")
    return 0


def _cmd_exclude(args) -> int:
    from exo_ilc.session.session import Session
    from exo_ilc.session.status import exclusion_message

    s = Session.open(args.dir, wait=args.wait)
    print(exclusion_message(s.exclude(args.trial, args.reason)))
    return 0


def _cmd_admit(args) -> int:
    from exo_ilc.session.safety import admit
    from exo_ilc.session.session import Session

    print(admit(Session.open(args.dir, wait=args.wait), args.trial).message())
    return 0


def _cmd_check(args) -> int:
    from exo_ilc.session.check import check_session

    report = check_session(args.dir)
    if args.json:
        print(json.dumps(report.to_json(), indent=1))
    else:
        print("\n".join(report.lines()))
    return 0 if report.ok else 1


def add_parser(sub) -> None:
    """Register ``exo-ilc session new|add|status|watch|serve|report|exclude|admit|check``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    from exo_ilc.cli import LazyHelp
    from exo_ilc.session.store import LOCK_WAIT

    def default_law() -> str:
        from exo_ilc.session import DEFAULT_LAW

        return f"see `exo-ilc laws` (default {DEFAULT_LAW})"

    p = sub.add_parser(
        "session",
        help="a therapy session: new, add, status, watch, serve, report, exclude, admit, check",
        description=__doc__.split("\n\n", 1)[1].replace("``", ""),
    )
    cmds = p.add_subparsers(
        dest="session_command", required=True, metavar="SUBCOMMAND", parser_class=type(p)
    )
    seconds = common.number(0.0, MAX_WAIT)

    def folder(q):
        q.add_argument("dir", metavar="DIR", help="the session folder")
        q.add_argument(
            "--wait",
            type=seconds,
            default=LOCK_WAIT,
            help=f"seconds to wait while another command uses the session, 0 to {MAX_WAIT:g} "
            f"(default {LOCK_WAIT:g})",
        )

    q = cmds.add_parser("new", help="create a session and its first next_feedforward.csv")
    folder(q)
    q.add_argument("--reference", required=True, help="t,q1,q2,q3 CSV or OpenSim .mot/.sto")
    q.add_argument("--law", default=None, help=LazyHelp(default_law))
    common.add_config_option(q)
    q.add_argument("--urdf", default=None, help="the patient's arm (URDF)")
    q.add_argument("--body-mass", type=float, default=None, help="kg (anthropometric arm)")
    q.add_argument("--height", type=float, default=None, help="m (anthropometric arm)")
    q.add_argument("--sex", choices=("male", "female"), default=None, help="de Leva's table")
    q.add_argument(
        "--columns",
        default=None,
        help="OpenSim columns for q1,q2,q3, each once; one leading '-' flips a sign (write "
        "--columns=-a,b,c)",
    )
    q.add_argument("--dt", type=float, default=None, help="resample the reference (s)")
    q.set_defaults(func=_cmd_new)

    q = cmds.add_parser(
        "add",
        help="ingest recorded trial(s) and write the next feedforward",
        description=_ADD_EXIT,
    )
    folder(q)
    q.add_argument("trials", nargs="+", metavar="TRIAL.csv")
    q.set_defaults(func=_cmd_add)

    q = cmds.add_parser("status", help="one row per trial and a figure of the error per trial")
    folder(q)
    q.add_argument("--json", action="store_true", help="machine-readable output")
    q.add_argument(
        "--figure",
        default=None,
        help="the figure's file: .png, .pdf or .svg, by its extension (default DIR/status.png)",
    )
    q.add_argument("--no-figure", action="store_true", help="do not write the figure")
    q.set_defaults(func=_cmd_status)

    _add_inbox_commands(cmds, folder, seconds)
    _add_record_commands(cmds, folder)

    from exo_ilc.cli.session_tools import add_tools  # simulate, export

    add_tools(cmds, folder)


def _add_inbox_commands(cmds, folder, seconds) -> None:
    """``watch`` and ``serve``: the commands that take trials from an inbox folder."""
    q = cmds.add_parser(
        "watch",
        help="add trial files as they appear in an inbox folder",
        description="Add trial files as they appear in --inbox, until SIGINT / SIGTERM "
        "(exit 130 / 143, the trial being added is finished first) or, with --once, until "
        "what is complete is added (exit 0). Standard output closed by its reader: stops "
        "after the current file, exit 141.",
    )
    folder(q)
    q.add_argument("--inbox", required=True, help="folder the exoskeleton drops trials into")
    q.add_argument(
        "--interval",
        type=common.number(0.0, MAX_INTERVAL, open_lo=True),
        default=0.5,
        help=f"s between looks, > 0 and at most {MAX_INTERVAL:g} (default 0.5)",
    )
    q.add_argument(
        "--settle",
        type=seconds,
        default=2.0,
        help=f"s of unchanged size without NAME.done, 0 to {MAX_WAIT:g} (default 2)",
    )
    q.add_argument("--once", action="store_true", help="handle what is complete, then stop")
    q.set_defaults(func=_cmd_watch)

    q = cmds.add_parser(
        "serve",
        help="one warm process: take trials from an inbox, serve the therapist's page",
        description="Keep the session's arm, law and kernels warm; add each complete trial "
        "file of --inbox once (the same rules as watch; the other commands keep working "
        "beside it) and serve a live page of the session on 127.0.0.1, until SIGINT / "
        "SIGTERM (exit 130 / 143). One server per session.",
    )
    folder(q)
    q.add_argument("--inbox", required=True, help="folder the exoskeleton drops trials into")
    q.add_argument(
        "--host",
        type=common.host,
        default="127.0.0.1",
        help="IP address of the page (default 127.0.0.1, this machine only)",
    )
    q.add_argument(
        "--port", type=common.port, default=0, help="the page's port (default: any free one)"
    )
    q.add_argument(
        "--settle",
        type=seconds,
        default=2.0,
        help=f"s of unchanged size without NAME.done, 0 to {MAX_WAIT:g} (default 2)",
    )
    q.set_defaults(func=_cmd_serve)


def _add_record_commands(cmds, folder) -> None:
    """``report``, ``exclude``, ``admit`` and ``check``: what is done with the records."""
    q = cmds.add_parser("report", help="the session as one self-contained HTML page")
    folder(q)
    q.add_argument("--html", required=True, help="the page to write")
    q.set_defaults(func=_cmd_report)

    q = cmds.add_parser(
        "exclude", help="keep a trial out of the learning (the therapist's decision)"
    )
    folder(q)
    q.add_argument("trial", type=common.integer(1, 10**6), help="trial number")
    q.add_argument("--reason", required=True, help="why, kept with the time")
    q.set_defaults(func=_cmd_exclude)

    q = cmds.add_parser(
        "admit",
        help="learn from the last trial after all (kept out: it departed from its prediction)",
    )
    folder(q)
    q.add_argument("trial", type=common.integer(1, 10**6), help="trial number (the last)")
    q.set_defaults(func=_cmd_admit)

    q = cmds.add_parser(
        "check",
        help="before trial 1: the reference against the joint ranges, speeds and torques",
        description="Check the session's reference against the arm's joint ranges, speed "
        "limits and effort limits (the torque along the reference on the nominal arm), with "
        "margins. Exit 0: feasible; 1: a limit is exceeded.",
    )
    folder(q)
    q.add_argument("--json", action="store_true", help="machine-readable output")
    q.set_defaults(func=_cmd_check)
