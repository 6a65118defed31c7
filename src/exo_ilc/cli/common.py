"""What every command of ``exo-ilc`` shares: the parser, the option checks and the error printer.

Every option is checked when the command line is parsed (or, for names that need the law
registry, first thing in the command), so that a bad value is refused before anything is
created. The error printer (:func:`report`) is the only place that turns an exception into
what the user reads: one line on stderr and an exit code,

* bad input (:class:`~exo_ilc.errors.ExoIlcInputError`) or a file-system error
  (:class:`OSError`): ``exo-ilc: error: ...``, exit 2 (75 for a busy session);
* SIGINT / SIGTERM: ``exo-ilc: interrupted (SIGTERM): <what was kept>``, exit 130 / 143;
* standard output closed by its reader (``| head``): one line, exit 141 (128 + SIGPIPE).
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import math
import os
import signal
import socket
import sys
from pathlib import Path

from exo_ilc import checks
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "Parser",
    "EXIT_BUSY",
    "EXIT_BROKEN_PIPE",
    "MAX_SEED",
    "MAX_WORKERS",
    "integer",
    "number",
    "seed",
    "port",
    "POSITIVE",
    "host",
    "scheduler_address",
    "names",
    "add_runner_options",
    "check_runner",
    "add_laws_option",
    "add_config_option",
    "add_arm_options",
    "arm_override",
    "add_engine_option",
    "add_progress_option",
    "one_line",
    "interrupted_line",
    "interrupted",
    "report",
    "run_command",
    "signals_seen",
]

#: Exit code of a command that found a session busy (sysexits' EX_TEMPFAIL: try again).
EXIT_BUSY = 75
#: Exit code when standard output was closed by its reader (128 + SIGPIPE, as the shell has it).
EXIT_BROKEN_PIPE = 128 + 13
#: Largest ``--seed`` (NumPy's legacy seeds are 32-bit).
MAX_SEED = 2**32 - 1
#: Largest ``--workers`` (worker processes of a local cluster).
MAX_WORKERS = 1024


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2.

    Parameters
    ----------
    *args, **kwargs
        Those of :class:`argparse.ArgumentParser`.
    """

    def error(self, message):
        """Print ``message`` as one line and exit with code 2.

        Parameters
        ----------
        message : str
            What argparse found wrong.
        """
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


def one_line(text) -> str:
    """``text`` with every run of whitespace (newlines included) made one space.

    Parameters
    ----------
    text : object
        A message (``str()`` is taken).
    """
    return " ".join(str(text).split())


def integer(lo: int, hi: int):
    """An argparse ``type``: an integer in ``[lo, hi]``.

    Parameters
    ----------
    lo, hi : int
        Closed range.

    Examples
    --------
    >>> integer(1, 8)("3")
    3
    """

    def parse(text: str) -> int:
        """The integer ``text`` spells, in the range.

        Parameters
        ----------
        text : str
            The option's value.
        """
        return argument(text, lo, hi, integer=True)

    return parse


def number(lo: float = -math.inf, hi: float = math.inf, open_lo: bool = False):
    """An argparse ``type``: a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``open_lo``).

    Parameters
    ----------
    lo, hi : float
        Range.
    open_lo : bool
        Whether ``lo`` itself is excluded.

    Examples
    --------
    >>> number(0, 1)("0.5")
    0.5
    """

    def parse(text: str) -> float:
        """The number ``text`` spells, finite and in the range.

        Parameters
        ----------
        text : str
            The option's value.
        """
        return argument(text, lo, hi, open_lo=open_lo)

    return parse


def argument(text: str, lo, hi, integer: bool = False, open_lo: bool = False):
    """``text`` as the number it spells, checked by :func:`exo_ilc.checks.check_number`.

    The argparse face of the one validator: the same words as a scenario key's error,
    without the name (argparse puts ``argument --OPTION:`` before them).

    Parameters
    ----------
    text : str
        The option's value.
    lo, hi : float
        The allowed range (closed, or open below with ``open_lo``).
    integer : bool
        Whether only an integer is allowed.
    open_lo : bool
        Whether ``lo`` itself is excluded.

    Returns
    -------
    int or float
    """
    try:
        value = checks.from_text(text, integer)
        return checks.check_number(
            value, "", lo, hi, integer=integer, open_lo=open_lo, as_typed=text
        )
    except ExoIlcInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


#: ``--seed``: the one seed check of every command, an integer in [0, MAX_SEED].
seed = integer(0, MAX_SEED)
#: ``--port``: 0 (any free port) to 65535.
port = integer(0, 65535)
#: A finite number > 0.
POSITIVE = number(0.0, open_lo=True)


def host(text: str) -> str:
    """An argparse ``type``: an IP address to bind, or ``localhost``.

    Parameters
    ----------
    text : str
        The option's value.
    """
    if text == "localhost":
        return text
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an IP address") from None


def scheduler_address(text: str) -> str:
    """An argparse ``type``: a Dask scheduler address (see :mod:`exo_ilc.parallel.runner`).

    Parameters
    ----------
    text : str
        The option's value, e.g. ``tcp://127.0.0.1:8786``.
    """
    from exo_ilc.parallel.runner import check_scheduler_address

    try:
        return check_scheduler_address(text)
    except ExoIlcInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def names(
    text: str | None, allowed, option: str, default=None, what: str = "name"
) -> tuple[str, ...]:
    """The comma-separated names of ``text``, each in ``allowed`` and each once.

    :func:`exo_ilc.checks.check_names` with the option named first.

    Parameters
    ----------
    text : str or None
        The option's value; None gives ``default``.
    allowed : sequence of str
        The valid names.
    option : str
        The option, named in errors (e.g. ``"--laws"``).
    default : sequence of str, optional
        Names when ``text`` is None (default: all of ``allowed``).
    what : str
        What a name is, in errors (``"law"``).

    Raises
    ------
    ExoIlcInputError
        An unknown or repeated name, or none.

    Examples
    --------
    >>> names("a,a", ("a", "b"), "--laws", what="law")
    Traceback (most recent call last):
    ...
    exo_ilc.errors.ExoIlcInputError: --laws: law 'a' is named twice
    """
    if text is None:
        return tuple(allowed if default is None else default)
    given = [x.strip() for x in text.split(",")] if text.strip() else []
    try:
        return checks.check_names(given, allowed, what)
    except ExoIlcInputError as exc:
        raise ExoIlcInputError(f"{option}: {exc}") from None


def add_runner_options(p, workers_default_help: str = "all cores") -> None:
    """The ``--workers`` and ``--scheduler`` options (``cohort``, ``compare``, ``study``).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    workers_default_help : str
        What the default of ``--workers`` is, for the help text.
    """
    p.add_argument(
        "--workers",
        type=integer(1, MAX_WORKERS),
        default=None,
        help=f"size of the local Dask cluster, 1 to {MAX_WORKERS}; 1 = serial in this process "
        f"(default: {workers_default_help})",
    )
    p.add_argument(
        "--scheduler",
        type=scheduler_address,
        default=None,
        metavar="ADDRESS",
        help="run on an existing Dask cluster, e.g. tcp://127.0.0.1:8786 (see `dask scheduler`); "
        "one that does not answer within a few seconds is an error (exit 2)",
    )


def check_runner(args) -> None:
    """Make sure ``--scheduler`` (if given) answers, before the command creates anything.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments with ``scheduler``.

    Raises
    ------
    ExoIlcInputError
        The scheduler cannot be reached or is not a Dask scheduler.
    """
    if getattr(args, "scheduler", None) is not None:
        from exo_ilc.parallel.runner import probe_scheduler

        probe_scheduler(args.scheduler)


def add_laws_option(p, default) -> None:
    """The ``--laws`` option: comma-separated names of the law registry, each once.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    default : str
        What the default is, for the help text.
    """
    p.add_argument(
        "--laws",
        default=None,
        help=f"comma-separated, each once; see `exo-ilc laws` (default: {default})",
    )


def add_config_option(p) -> None:
    """The ``--config`` option: a TOML file overriding the paper's scenario.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument("--config", default=None, help="TOML overriding the paper's scenario")


def add_arm_options(p) -> None:
    """``--urdf FILE`` / ``--joints {3,7}``: the exoskeleton's arm instead of the scenario's.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    arm = p.add_mutually_exclusive_group()
    arm.add_argument(
        "--urdf", default=None, help="any serial-chain URDF as the arm (its joints, its names)"
    )
    arm.add_argument(
        "--joints",
        type=int,
        choices=(3, 7),
        default=None,
        help="the anthropometric arm with 3 (the paper's) or 7 joints",
    )


def arm_override(args) -> dict | None:
    """The ``[arm]`` keys ``--urdf`` / ``--joints`` stand for, or None.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of a command with :func:`add_arm_options`.
    """
    if getattr(args, "urdf", None):
        return {"urdf": str(Path(args.urdf).resolve())}
    if getattr(args, "joints", None):
        return {"joints": int(args.joints)}
    return None


def add_engine_option(p) -> None:
    """The ``--engine`` option: which engine runs the nonlinear plant.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument(
        "--engine",
        choices=("compiled", "pinocchio"),
        default=None,
        help="nonlinear plant: compiled numba kernels (default) or the Pinocchio loop",
    )


def add_progress_option(p) -> None:
    """The ``--no-progress`` option.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def _signal_name(signum: int | None) -> str:
    return {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}.get(signum, "a signal")


def interrupted_line(kept: str, signum: int | None = None) -> str:
    """The line that says a command was interrupted and what it kept.

    Parameters
    ----------
    kept : str
        What was kept, e.g. ``"nothing was written"``.
    signum : int, optional
        The signal (default: the first one :mod:`exo_ilc.interrupt` received, else SIGINT).
    """
    from exo_ilc.interrupt import received

    if signum is None:
        signum = received() or signal.SIGINT
    return f"exo-ilc: interrupted ({_signal_name(signum)}): {kept}"


def interrupted(kept: str) -> int:
    """Print :func:`interrupted_line` on stderr; returns 128 + the signal received.

    For a command that caught the interruption itself and wrote what it had.

    Parameters
    ----------
    kept : str
        What was kept.
    """
    from exo_ilc.interrupt import exit_code

    print(interrupted_line(kept), file=sys.stderr, flush=True)
    return exit_code()


def _os_error(exc: OSError) -> str:
    where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
    what = exc.strerror or str(exc)
    return f"{where}: {what}" if where else what


def _silence_stdout() -> None:
    """Point stdout at /dev/null (its reader is gone; the interpreter's last flush is quiet)."""
    with contextlib.suppress(OSError, ValueError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def report(exc: BaseException, kept: str | None = None) -> int:
    """Print ``exc`` as one line on stderr and return the command's exit code.

    Parameters
    ----------
    exc : BaseException
        :class:`~exo_ilc.errors.ExoIlcInputError` or :class:`OSError` (exit 2; a busy
        session 75), :class:`BrokenPipeError` (141) or :class:`KeyboardInterrupt`, which
        SIGINT and SIGTERM raise (130 / 143).
    kept : str, optional
        For an interruption or a closed output: what was kept (an interruption says
        "nothing was written" without it).

    Returns
    -------
    int
        The exit code.

    Raises
    ------
    BaseException
        ``exc`` itself when it is none of these (a bug: its traceback is wanted).
    """
    from exo_ilc.interrupt import exit_code

    if isinstance(exc, BrokenPipeError):  # before OSError, whose subclass it is
        _silence_stdout()
        line = "exo-ilc: stopped: standard output was closed" + (f"; {kept}" if kept else "")
        code = EXIT_BROKEN_PIPE
    elif isinstance(exc, ExoIlcInputError):
        from exo_ilc.session.store import SessionBusy

        code = EXIT_BUSY if isinstance(exc, SessionBusy) else 2
        line = f"exo-ilc: error: {one_line(exc)}"
    elif isinstance(exc, OSError):  # full disk, read-only folder, --out under a file, ...
        line, code = f"exo-ilc: error: {one_line(_os_error(exc))}", 2
    elif isinstance(exc, KeyboardInterrupt):
        signum = getattr(exc, "signum", None)
        line = interrupted_line(kept or "nothing was written", signum)
        code = 128 + signum if signum else exit_code()
    else:
        raise exc
    with contextlib.suppress(OSError, ValueError):
        print(line, file=sys.stderr, flush=True)
    return code


def run_command(func, *args) -> int:
    """Run ``func(*args)`` with SIGINT and SIGTERM raising, every error through :func:`report`.

    Parameters
    ----------
    func : callable
        The command: ``func(*args) -> int`` (None counts as 0).
    *args
        Its arguments (e.g. the parsed ``argparse.Namespace``).

    Returns
    -------
    int
        The exit code.
    """
    from exo_ilc.interrupt import interruptible

    try:
        with interruptible():
            try:
                code = int(func(*args) or 0)
                sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
                return code
            except (ExoIlcInputError, OSError) as exc:
                return report(exc)
    except KeyboardInterrupt as exc:  # outside interruptible: the handlers are restored
        return report(exc)


@contextlib.contextmanager
def signals_seen():
    """Note every signal that arrives inside the block, whatever Python handler runs.

    For code that installs its own SIGINT / SIGTERM handlers (the session watcher): the
    signal numbers are written to a pipe by the interpreter's wakeup file descriptor
    (:func:`signal.set_wakeup_fd`), which every handler leaves alone.

    Yields
    ------
    callable
        ``first()``: the first SIGINT or SIGTERM seen so far, or None.
    """
    rd, wr = socket.socketpair()
    rd.setblocking(False)
    wr.setblocking(False)
    seen: list[int] = []

    def first() -> int | None:
        with contextlib.suppress(BlockingIOError, OSError):
            seen.extend(rd.recv(64))
        wanted = [s for s in seen if s in (signal.SIGINT, signal.SIGTERM)]
        return wanted[0] if wanted else None

    try:
        old = signal.set_wakeup_fd(wr.fileno(), warn_on_full_buffer=False)
    except ValueError:  # not the main thread: nothing can be noted
        old = None
    try:
        yield first
    finally:
        if old is not None:
            first()
            signal.set_wakeup_fd(old)
        rd.close()
        wr.close()
