"""Command-line interface ``exo-ilc``: one module per command, the shared parts in ``common``.

Bad input or a file-system error prints one line (``exo-ilc: error: ...``) and exits with code
2, nothing written; SIGINT / SIGTERM print one line saying what was kept and exit with 130 /
143 (see :mod:`exo_ilc.cli.common`).
"""

from __future__ import annotations

import importlib
import sys

from exo_ilc.cli.common import Parser

__all__ = ["main", "build_parser", "COMMANDS", "LazyHelp"]

#: The commands, in the order ``exo-ilc --help`` lists them (each a module of this package).
COMMANDS = (
    "paper",
    "compare",
    "study",
    "cohort",
    "analyze",
    "laws",
    "session",
    "play",
    "urdf",
    "info",
)

_EPILOG = (
    "Exit codes: 0 done; 2 bad input or a file that cannot be read or written (one line, "
    "nothing written); 75 a session busy with another command; 130 / 143 stopped by SIGINT / "
    "SIGTERM (what was done is kept, one line says what); 141 standard output closed. "
    "`exo-ilc COMMAND --help` describes each command."
)


class LazyHelp(str):
    """A help text computed when argparse formats it, not when the parser is built.

    ``exo-ilc --help`` and every command build the whole parser; a help naming, say, the
    default law would otherwise import the law registry (and SciPy's signal package with it)
    in every command.

    Parameters
    ----------
    make : callable
        ``make() -> str``, the text (argparse's ``%(default)s`` and the like allowed).
    placeholder : str
        What the string is until formatted (non-empty, so argparse lists the option).

    Examples
    --------
    >>> LazyHelp(lambda: "default %(default)s") % {"default": 3}
    'default 3'
    """

    def __new__(cls, make, placeholder: str = "..."):  # noqa: D102 (the class says it)
        self = super().__new__(cls, placeholder)
        self._make = make
        return self

    def __mod__(self, params):
        """The text made now, formatted with ``params`` (what argparse does with a help)."""
        return self._make() % params


def build_parser() -> Parser:
    """The argument parser of ``exo-ilc``, with every command of :data:`COMMANDS`."""
    parser = Parser(
        prog="exo-ilc",
        description="Iterative learning control of upper-limb exoskeletons.",
        epilog=_EPILOG,
    )
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=Parser
    )
    for name in COMMANDS:
        importlib.import_module(f"exo_ilc.cli.{name}").add_parser(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``exo-ilc`` console script.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success; 2 for bad input or a file-system error (one line on stderr, naming the
        file, nothing written); 75 when a session stays busy; 128 + the signal for SIGINT
        (130) and SIGTERM (143), the outputs then holding what was completed; 141 when
        standard output was closed by its reader.
    """
    from exo_ilc.cli.common import run_command

    return run_command(_parse_and_run, argv)  # a signal while parsing is reported, too


def _parse_and_run(argv) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a bad option (2, one line already printed)
        return exc.code if isinstance(exc.code, int) else 2
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
