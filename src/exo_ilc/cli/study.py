"""``exo-ilc study``: every combination of the paper law's options."""

from __future__ import annotations

from pathlib import Path

from exo_ilc.cli import common
from exo_ilc.cli.paper import add_scenario_run_options
from exo_ilc.errors import ExoIlcInputError

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Register ``study`` on the ``exo-ilc`` subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    p = sub.add_parser(
        "study",
        help="run every combination of the paper law's options (study.csv, study.md)",
        description="Run every combination of the paper law's options on the scenario.",
    )
    add_scenario_run_options(p, "output folder (study.csv, study.md)")
    common.add_runner_options(p, "1, serial")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``exo-ilc study``; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    """
    from exo_ilc.config.scenario import load_run_scenario
    from exo_ilc.interrupt import deferred_signals, received
    from exo_ilc.io import atomic_write_bytes, open_run_folder
    from exo_ilc.studies.study import ambiguity_study, study_csv, study_markdown

    scenario = load_run_scenario(
        args.config, args.iterations, args.engine, common.arm_override(args)
    )
    common.check_runner(args)
    out = Path(args.out)
    folder = open_run_folder(out, "study")
    workers = 1 if args.workers is None else args.workers  # the study is serial by default
    rows = ambiguity_study(scenario, not args.no_progress, workers, args.scheduler)
    if not rows:
        raise ExoIlcInputError("study: no combination completed an iteration")
    with deferred_signals():
        atomic_write_bytes(out / "study.csv", study_csv(rows).encode())
        text = study_markdown(rows, scenario.paper_law().options, scenario.tolerance)
        atomic_write_bytes(out / "study.md", text.encode())
        folder.finish([out / "study.csv", out / "study.md"])
    print(text)
    if received() is not None:
        return common.interrupted(f"study.csv holds the {len(rows)} combinations run")
    return 0
