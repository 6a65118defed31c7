"""``exo-ilc compare``: every law on every robustness scenario."""

from __future__ import annotations

from pathlib import Path

from exo_ilc.cli import common
from exo_ilc.cli.paper import add_tol_option, with_tol
from exo_ilc.errors import ExoIlcInputError

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Register ``compare`` on the ``exo-ilc`` subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    p = sub.add_parser(
        "compare",
        help="every law on every robustness scenario (compare.csv, figures)",
        description="Run the laws on the robustness scenarios; writes compare.csv, "
        "compare_iterations.csv, assistance.csv and one figure per scenario.",
    )
    common.add_engine_option(p)
    common.add_arm_options(p)
    p.add_argument("--out", required=True, help="output folder (compare.csv, figures)")
    common.add_laws_option(p, "all")
    p.add_argument(
        "--scenarios",
        default=None,
        help="comma-separated, each once (default: all but the musculoskeletal ones)",
    )
    p.add_argument("--iterations", type=int, default=50, help="1 to 100000 (default 50)")
    p.add_argument(
        "--seed",
        type=common.seed,
        default=0,
        help=f"seed of the random scenarios, 0 to {common.MAX_SEED} (default 0)",
    )
    common.add_runner_options(p)
    common.add_config_option(p)
    common.add_progress_option(p)
    add_tol_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``exo-ilc compare``; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    """
    import tempfile

    from exo_ilc.config.robustness import DEFAULT_SCENARIOS, SCENARIOS
    from exo_ilc.config.scenario import load_run_scenario
    from exo_ilc.control.registry import LAWS
    from exo_ilc.interrupt import deferred_signals, received
    from exo_ilc.io import atomic_write_bytes, open_run_folder
    from exo_ilc.report.assistance import write_assistance
    from exo_ilc.report.figures import fig_compare, save_figure
    from exo_ilc.studies.compare import compare, compare_csv, compare_iterations_csv

    laws = common.names(args.laws, LAWS, "--laws", what="law")
    scenarios = common.names(
        args.scenarios, SCENARIOS, "--scenarios", DEFAULT_SCENARIOS, "scenario"
    )
    scenario = load_run_scenario(
        args.config, args.iterations, args.engine, common.arm_override(args)
    )
    scenario = with_tol(scenario, args.tol)
    common.check_runner(args)
    out = Path(args.out)
    folder = open_run_folder(out, "compare")
    with tempfile.TemporaryDirectory() as work:
        results = compare(
            laws,
            scenarios,
            iterations=scenario.iterations,
            seed=args.seed,
            workers=args.workers,
            workdir=work,
            progress=not args.no_progress,
            config=scenario.config,
            scheduler=args.scheduler,
            base_dir=str(scenario.base_dir.resolve()) if scenario.base_dir else None,
        )
    if not any(r.run.iterations for r in results):
        raise ExoIlcInputError("compare: no case completed an iteration")
    with deferred_signals():
        text = compare_csv(results, scenario.tolerance)
        files = [atomic_write_bytes(out / "compare.csv", text.encode())]
        ran = [r for r in results if r.run.iterations]
        files += write_assistance(ran, out)  # assistance.csv, assist_<scenario> figures
        iterations_csv = compare_iterations_csv(results).encode()
        files.append(atomic_write_bytes(out / "compare_iterations.csv", iterations_csv))
        for sc in scenarios:
            runs = {r.law: r.run for r in ran if r.scenario == sc}
            if runs:
                files += save_figure(
                    fig_compare(runs, sc, scenario.tolerance), out / f"compare_{sc}"
                )
        folder.finish(files)
    print(text)
    if received() is not None:
        return common.interrupted(f"compare.csv holds the {len(results)} cases run")
    return 0
