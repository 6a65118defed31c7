"""The former home of ``exo-ilc cohort``: :mod:`exo_ilc.cli.cohort` (names re-exported)."""

from exo_ilc.cli.cohort import add_parser as add_cohort_parser
from exo_ilc.cli.cohort import run as cohort_command
from exo_ilc.cli.common import add_runner_options

__all__ = ["add_cohort_parser", "add_runner_options", "cohort_command"]
