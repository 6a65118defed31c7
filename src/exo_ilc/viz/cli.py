"""The former home of ``exo-ilc play``: :mod:`exo_ilc.cli.play` (names re-exported)."""

from exo_ilc.cli.play import add_parser as add_play_parser

__all__ = ["add_play_parser"]
