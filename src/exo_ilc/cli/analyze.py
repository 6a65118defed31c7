"""``exo-ilc analyze``: lifted-form convergence figures of the linear laws."""

from __future__ import annotations

from exo_ilc.cli import common

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Register ``analyze`` on the ``exo-ilc`` subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    p = sub.add_parser(
        "analyze",
        help="lifted-form convergence figures of the linear laws (a Markdown table)",
        description="Spectral radius and norms of the lifted learning matrix of every linear "
        "law on the scenario's finite trial.",
    )
    common.add_config_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``exo-ilc analyze``; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    """
    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.control.analysis import analyze
    from exo_ilc.control.lifted import lifted_closed_loop
    from exo_ilc.control.registry import LINEAR_LAWS
    from exo_ilc.sim.setup import scenario_law as build_law

    scenario = load_scenario(args.config)
    ref, fb = scenario.reference(), scenario.feedback()
    models = lifted_closed_loop(ref.dt, fb.kp, fb.kv, len(ref.t))
    print(
        f"Lifted analysis on the finite trial, N = {len(ref.t)} samples, dt = {ref.dt:g} s. "
        "rho: spectral radius of M; ||M||_2: its 2-norm on this trial, or a bound valid for "
        "every N (see 'how'); sup|m|: the N -> infinity limit of ||M||_2 (1 = no rate "
        "uniform in N, not divergence)."
    )
    print(
        "| law | joint | rho(M) | 1 - rho | \\|M\\|_2 | sup\\|m\\| (N -> inf) "
        "| asymptotic | monotonic | how |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name in LINEAR_LAWS:
        law, _ = build_law(scenario, name)
        for j, a in enumerate(analyze(law, models, ref.dt)):
            print(
                f"| {name} | {j + 1} | {a.rho:.7f} | {a.gap:.2e} | {a.norm:.4f} | "
                f"{a.norm_limit:.4f} | {'yes' if a.asymptotic else 'no'} | "
                f"{'yes' if a.monotonic else 'no'} | {a.method} |"
            )
    return 0
