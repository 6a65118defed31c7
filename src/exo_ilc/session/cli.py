"""The former home of ``exo-ilc session``: :mod:`exo_ilc.cli.session` (names re-exported)."""

from exo_ilc.cli.session import EXIT_BUSY
from exo_ilc.cli.session import add_parser as add_session_parser

__all__ = ["add_session_parser", "EXIT_BUSY"]
