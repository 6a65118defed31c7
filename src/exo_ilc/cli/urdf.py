"""``exo-ilc urdf``: write the arm's URDF (and meshes) for a person.

Every option of the ``arm`` group is passed by its name to
:func:`exo_ilc.arm.arm_from_anthropometry`, so that a new keyword there is one
``arm.add_argument(...)`` line here.
"""

from __future__ import annotations

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Register ``urdf`` on the ``exo-ilc`` subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    p = sub.add_parser(
        "urdf",
        help="write the arm's URDF (and meshes) for a person's body mass and height",
        description="Write the arm's URDF and its meshes from anthropometric tables.",
    )
    p.add_argument("--out", required=True, help="target .urdf file; meshes go beside it")
    arm = p.add_argument_group("the arm (keywords of exo_ilc.arm.arm_from_anthropometry)")
    # the ranges are checked (and named in the error) by arm_from_anthropometry
    arm.add_argument("--body-mass", type=float, default=50.0, help="kg (default 50)")
    arm.add_argument("--height", type=float, default=1.60, help="m (default 1.60)")
    arm.add_argument("--sex", choices=("male", "female"), default=None, help="de Leva's table")
    arm.add_argument("--table", choices=("winter", "de_leva"), default="winter")
    arm.add_argument(
        "--joints",
        type=int,
        choices=(3, 7),
        default=3,
        help="3: the paper's arm (default); 7: shoulder abduction, flexion and rotation, "
        "elbow, pronation, wrist flexion and deviation, the hand its own segment",
    )
    p.set_defaults(func=run, arm_keywords=tuple(a.dest for a in arm._group_actions))


def run(args) -> int:
    """Run ``exo-ilc urdf``; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (``arm_keywords`` names those passed to the arm).
    """
    from exo_ilc.arm import arm_from_anthropometry
    from exo_ilc.urdf import write_arm_urdf

    params = arm_from_anthropometry(**{k: getattr(args, k) for k in args.arm_keywords})
    path = write_arm_urdf(params, args.out)
    masses = ", ".join(f"{seg.name} {seg.mass:.3f} kg" for seg in params.segments)
    print(f"wrote {path} ({params.source}; {masses})")
    return 0
