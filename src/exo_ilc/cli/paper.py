"""``exo-ilc paper``: the paper's scenario on both plants."""

from __future__ import annotations

from pathlib import Path

from exo_ilc.cli import common
from exo_ilc.errors import ExoIlcInputError

__all__ = ["add_parser", "add_scenario_run_options", "add_tol_option", "with_tol", "run"]


def add_scenario_run_options(p, out_help: str) -> None:
    """``--out``, ``--config``, ``--iterations``, ``--no-progress``, ``--engine``, the arm.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser (``paper``, ``study``).
    out_help : str
        Help text of ``--out``.
    """
    p.add_argument("--out", required=True, help=out_help)
    common.add_config_option(p)
    p.add_argument(
        "--iterations", type=int, default=None, help="override run.iterations (1 to 100000)"
    )
    common.add_progress_option(p)
    common.add_engine_option(p)
    common.add_arm_options(p)


def add_tol_option(p) -> None:
    """``--tol RAD``: stop each run at the first trial with every joint within RAD.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser (``paper``, ``compare``, ``cohort``).
    """
    p.add_argument(
        "--tol",
        type=float,
        default=None,
        metavar="RAD",
        help="stop each run at the first trial with every joint within RAD (sets "
        "run.tolerance and run.stop_at_tolerance; default: every iteration)",
    )


def with_tol(scenario, tol: float | None):
    """``scenario`` with ``--tol`` applied (validated as ``run.tolerance``), or as it is.

    Parameters
    ----------
    scenario : exo_ilc.config.scenario.Scenario
        The loaded scenario.
    tol : float or None
        ``--tol``: the tolerance (rad) at which a run stops.

    Returns
    -------
    exo_ilc.config.scenario.Scenario
    """
    if tol is None:
        return scenario
    return scenario.overridden({"run": {"tolerance": tol, "stop_at_tolerance": True}}, "--tol")


def add_parser(sub) -> None:
    """Register ``paper`` on the ``exo-ilc`` subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    p = sub.add_parser(
        "paper",
        help="run the paper's scenario on both plants (figures, tables, playback)",
        description="Run the paper's scenario (or --config's) on the linearized and the "
        "nonlinear plant; writes summary.md, the figures, run.json and a playback.",
    )
    add_scenario_run_options(p, "output folder")
    add_tol_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``exo-ilc paper``; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    """
    from exo_ilc.studies.paper import paper_job

    outcome = paper_job(
        args.out,
        config=args.config,
        progress=not args.no_progress,
        iterations=args.iterations,
        engine=args.engine,
        arm=common.arm_override(args),
        tol=args.tol,
    )
    print((Path(args.out) / "summary.md").read_text())
    print(f"wrote {len(outcome.files)} files to {args.out}")
    if outcome.interrupted:
        return common.interrupted("the outputs hold the iterations completed so far")
    if outcome.empty_runs:
        plant, why = next(iter(outcome.empty_runs.items()))
        raise ExoIlcInputError(f"the {plant} plant completed no iteration ({why})")
    return 0
