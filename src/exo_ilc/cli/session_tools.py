"""``exo-ilc session simulate | export``: rehearse a session, and take it to OpenSim.

Registered by :func:`exo_ilc.cli.session.add_parser` through :func:`add_tools`.
"""

from __future__ import annotations

from exo_ilc.cli import common

__all__ = ["add_tools"]

_SIMULATE = (
    "Play the exoskeleton's side of session DIR through its files only: for each trial read "
    "DIR/next_feedforward.csv, run it on a simulated patient under the session's "
    "computed-torque + PD controller (the session's arm and gains), and write the trial "
    "(t, q, qd, qdd, tau; with --noise t, q, tau) as trial_<k>.csv plus a trial_<k>.csv.done "
    "marker into --inbox. By default the command then adds the trial to the session itself "
    "(as `exo-ilc session add`); with --inbox-only it leaves it to a running `exo-ilc session "
    "watch` or `serve` on that inbox and waits until the trial is recorded."
)


def _cmd_simulate(args) -> int:
    from exo_ilc.session.simulate import simulate

    simulate(
        args.dir,
        args.trials,
        inbox=args.inbox,
        patient=args.patient,
        mismatch=args.mismatch,
        push=args.push,
        noise=args.noise,
        seed=args.seed,
        add=not args.inbox_only,
        timeout=args.timeout,
        log=lambda line: print(line, flush=True),
    )
    return 0


def _cmd_export(args) -> int:
    from exo_ilc.session.export import export_sto

    written = export_sto(args.dir, args.sto)
    print(
        f"wrote {len(written)} OpenSim tables into {args.sto}: "
        + ", ".join(p.name for p in written)
    )
    return 0


def add_tools(cmds, folder) -> None:
    """Register ``simulate`` and ``export`` on the ``session`` subcommands.

    Parameters
    ----------
    cmds : argparse._SubParsersAction
        The subcommands of ``exo-ilc session``.
    folder : callable
        Adds the session folder argument and ``--wait`` to a parser.
    """
    from exo_ilc.cli import LazyHelp

    def mismatches() -> str:  # the scenarios' names: read when the help is shown
        from exo_ilc.session.simulate import MYO_PATIENTS, RIGID_MISMATCHES

        return (
            f"rigid: one of {', '.join(RIGID_MISMATCHES)} (default: the session "
            f"scenario's own, the paper's masses +20 %% and eta); myo: one of "
            f"{', '.join(MYO_PATIENTS)} (default myo_passive)"
        )

    q = cmds.add_parser(
        "simulate",
        help="a simulated exoskeleton: run trials through the session's files",
        description=_SIMULATE,
    )
    q.add_argument("dir", metavar="DIR", help="the session folder")
    q.add_argument("--trials", type=common.integer(1, 10_000), required=True, help="how many")
    q.add_argument(
        "--patient",
        choices=("rigid", "myo"),
        default="rigid",
        help="rigid: the session's arm with a mismatch (default); myo: MyoSuite's "
        "MyoArm (the myo extra; a session with stiff gains, e.g. kp = 2500)",
    )
    q.add_argument(
        "--mismatch",
        default=None,
        help=LazyHelp(mismatches),
    )
    q.add_argument(
        "--push",
        type=common.integer(1, 10**6),
        default=None,
        metavar="TRIAL",
        help="the session's trial in which the patient pushes (10 rad/s^2 on the "
        "second joint for the middle fifth of the trial)",
    )
    q.add_argument(
        "--noise",
        type=common.number(0.0, 0.1),
        default=None,
        metavar="RAD",
        help="encoder noise on q (standard deviation, rad); qd, qdd are then "
        "derived by the session",
    )
    q.add_argument(
        "--seed",
        type=common.integer(0, 2**32 - 1),
        default=0,
        help="noise of trial k from default_rng([seed, k]) (default 0)",
    )
    q.add_argument(
        "--inbox",
        default=None,
        help="folder the trials are written to (default DIR-inbox beside DIR)",
    )
    q.add_argument(
        "--inbox-only",
        action="store_true",
        help="do not add: wait for a running watch/serve to record each trial",
    )
    q.add_argument(
        "--timeout",
        type=common.number(0.0, 86_400.0),
        default=600.0,
        help="with --inbox-only: s to wait for each trial's record (default 600)",
    )
    q.set_defaults(func=_cmd_simulate)

    q = cmds.add_parser(
        "export",
        help="the reference, trials and feedforwards as OpenSim .sto tables",
        description="Write DIR's reference.sto and trial_<k>.sto (positions in degrees, "
        "inDegrees=yes, columns named by the joints) and feedforward_<k>.sto (<joint>_u_ff "
        "rad/s^2 and <joint>_moment N m, inDegrees=no; k = 0 the initial one) into --sto.",
    )
    folder(q)
    q.add_argument("--sto", required=True, metavar="FOLDER", help="where the .sto files go")
    q.set_defaults(func=_cmd_export)
