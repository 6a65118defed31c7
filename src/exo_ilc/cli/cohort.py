"""``exo-ilc cohort``: every law on every virtual patient, serially or on a Dask cluster.

Writes ``DIR/cohort.csv`` (one row per patient and law), ``DIR/cohort.md`` (trials to
tolerance at the 50th, 90th and 95th percentile of the patients, per law), the figures
``DIR/cohort_cdf.png`` and ``DIR/cohort_mismatch.png`` (and .svg), ``DIR/cohort.json`` (the
settings) and ``DIR/tasks/`` (one stored result per task, what ``--resume`` reuses).
"""

from __future__ import annotations

import sys
from pathlib import Path

from exo_ilc.cli import common
from exo_ilc.cli.paper import add_tol_option, with_tol

__all__ = ["add_parser", "run", "MAX_PATIENTS"]

#: Largest ``--patients``: a bound, so that a slip of the keyboard does not run for days.
MAX_PATIENTS = 100_000
#: The default laws as ``--help`` names them, written here so that the help does not import
#: the law registry (tests/test_cli_startup.py checks it against
#: :data:`exo_ilc.control.registry.DEFAULT_COHORT_LAWS`, which the command itself uses).
HELP_DEFAULT_LAWS = (
    "sgn_pdd2",
    "pd_type",
    "pdd2_linear",
    "norm_optimal",
    "q_filtered_inverse_model",
)


def add_parser(sub) -> None:
    """Register ``cohort`` on the ``exo-ilc`` subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    p = sub.add_parser(
        "cohort",
        help="every law on every virtual patient, serially or on Dask (cohort.csv, figures)",
        description=__doc__.split("\n\n", 1)[1].replace("``", ""),
    )
    p.add_argument(
        "--patients",
        type=common.integer(1, MAX_PATIENTS),
        required=True,
        help=f"number of virtual patients, 1 to {MAX_PATIENTS:,}",
    )
    p.add_argument("--out", required=True, help="output folder (cohort.csv, figures, tasks/)")
    common.add_laws_option(p, ",".join(HELP_DEFAULT_LAWS))
    p.add_argument("--iterations", type=int, default=30, help="trials per run, 1 to 100000 (30)")
    p.add_argument(
        "--seed", type=common.seed, default=0, help=f"cohort seed, 0 to {common.MAX_SEED} (0)"
    )
    common.add_runner_options(p)
    p.add_argument(
        "--resume", action="store_true", help="keep the results stored in --out, run the rest"
    )
    common.add_config_option(p)
    p.add_argument(
        "--strength-cv",
        type=common.number(0.0, 1.0),
        default=0.0,
        help="spread of the actuator strength, 0 to 1 (0 = no torque limit, the default)",
    )
    p.add_argument("--dashboard", action="store_true", help="serve the local Dask dashboard")
    common.add_progress_option(p)
    add_tol_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``exo-ilc cohort`` with parsed arguments; returns the exit code.

    Every option is checked (and ``--scheduler`` asked) before anything is written.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed command-line arguments.
    """
    from exo_ilc.config.scenario import load_run_scenario
    from exo_ilc.control.registry import LAWS
    from exo_ilc.interrupt import deferred_signals, exit_code
    from exo_ilc.sim.patients import Population
    from exo_ilc.studies.cohort import DEFAULT_LAWS, run_cohort

    laws = common.names(args.laws, LAWS, "--laws", default=DEFAULT_LAWS, what="law")
    scenario = load_run_scenario(args.config)
    scenario.overridden({"run": {"iterations": args.iterations}}, "--iterations")  # range
    scenario = with_tol(scenario, args.tol)
    common.check_runner(args)
    out = Path(args.out)
    result = run_cohort(
        out,
        args.patients,
        laws,
        iterations=args.iterations,
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        progress=not args.no_progress,
        config=scenario.config,
        population=Population(strength_cv=args.strength_cv),
        base_dir=str(scenario.base_dir) if scenario.base_dir else None,
    )
    with deferred_signals():  # a second signal cannot cut the writes short
        table = _write_outputs(out, result, laws, args)
    print(table)
    run = result.run
    print(
        f"computed {run.computed} tasks ({result.skipped} already stored) in "
        f"{run.seconds:.1f} s on {run.where}; {len(result.rows)} of {result.total} rows in "
        f"{result.csv_path}"
    )
    for failure in run.failures:
        print(f"exo-ilc: task failed: {failure.label}: {failure.error}", file=sys.stderr)
    if run.interrupted:
        print(
            common.interrupted_line(
                f"{len(result.rows)} of {result.total} task results are stored in "
                f"{out / 'tasks'} (and in cohort.csv): run the same command with --resume "
                "to compute only the rest"
            ),
            file=sys.stderr,
        )
        return exit_code()
    if run.failures:
        print(
            f"exo-ilc: {len(run.failures)} tasks failed; the others are in the CSV "
            "(--resume retries the failed ones)",
            file=sys.stderr,
        )
        return 1
    return 0


def _write_outputs(out: Path, result, laws, args) -> str:
    """cohort.md and the figures; returns the percentile table."""
    from exo_ilc.io import atomic_write_bytes
    from exo_ilc.report.cohort_figures import fig_cohort_cdf, fig_cohort_mismatch
    from exo_ilc.report.figures import save_figure
    from exo_ilc.studies.cohort import percentile_table

    rows = result.rows
    table = percentile_table(rows, laws)
    md = [
        "# Cohort",
        "",
        f"{args.patients} virtual patients x {len(laws)} laws, {args.iterations} trials each, "
        f"seed {args.seed}, tolerance {result.tolerance:g} rad (all joints); "
        f"{len(rows)} of {result.total} runs done.",
        "",
        "Trials to tolerance at percentiles of the patients:",
        "",
        table,
    ]
    atomic_write_bytes(out / "cohort.md", "\n".join(md).encode())
    if rows:
        save_figure(fig_cohort_cdf(rows, laws, args.iterations), out / "cohort_cdf")
        save_figure(fig_cohort_mismatch(rows, laws, result.tolerance), out / "cohort_mismatch")
    return table
