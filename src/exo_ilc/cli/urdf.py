"""``exo-ilc urdf``: write the arm's URDF (and meshes) for a person, or from an OpenSim model.

Every option of the ``arm`` group is passed by its name to
:func:`exo_ilc.arm.arm_from_anthropometry`, so that a new keyword there is one
``arm.add_argument(...)`` line here. ``--from-osim`` converts an OpenSim 4 model's chain
instead (:func:`exo_ilc.osim.write_osim_urdf`).
"""

from __future__ import annotations

from exo_ilc.errors import ExoIlcInputError

__all__ = ["add_parser", "run"]


def _numbers(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ExoIlcInputError(f"{text!r}: comma-separated numbers expected") from None


def add_parser(sub) -> None:
    """Register ``urdf`` on the ``exo-ilc`` subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    p = sub.add_parser(
        "urdf",
        help="write the arm's URDF (and meshes) for a person's body mass and height, or "
        "from an OpenSim model",
        description="Write the arm's URDF and its meshes from anthropometric tables, or "
        "(--from-osim) convert an OpenSim 4 model's chain of bodies: WeldJoint, PinJoint and "
        "CustomJoint with linear transform axes; the chosen coordinates become the joints, "
        "every other coordinate is locked at its default value. No opensim install needed.",
    )
    p.add_argument("--out", required=True, help="target .urdf file; meshes go beside it")
    arm = p.add_argument_group("the arm (keywords of exo_ilc.arm.arm_from_anthropometry)")
    # the ranges are checked (and named in the error) by arm_from_anthropometry; None: its
    # own defaults (50 kg, 1.60 m, Winter's table, 3 joints)
    arm.add_argument("--body-mass", type=float, default=None, help="kg (default 50)")
    arm.add_argument("--height", type=float, default=None, help="m (default 1.60)")
    arm.add_argument("--sex", choices=("male", "female"), default=None, help="de Leva's table")
    arm.add_argument("--table", choices=("winter", "de_leva"), default=None)
    arm.add_argument(
        "--joints",
        type=int,
        choices=(3, 7),
        default=None,
        help="3: the paper's arm (default); 7: shoulder abduction, flexion and rotation, "
        "elbow, pronation, wrist flexion and deviation, the hand its own segment",
    )
    osim = p.add_argument_group("an OpenSim model (instead of the arm options)")
    osim.add_argument("--from-osim", default=None, metavar="MODEL.osim", help="OpenSim 4 model")
    osim.add_argument(
        "--coordinates",
        default=None,
        help="the coordinates that become joints, root first, e.g. "
        "shoulder_elv,shoulder_rot,elbow_flexion (default: all of the model's)",
    )
    osim.add_argument(
        "--effort",
        default="40",
        help="<limit effort> N m: one number or one per coordinate, comma-separated "
        "(default 40; an OpenSim joint has none)",
    )
    osim.add_argument(
        "--velocity", default="8", help="<limit velocity> rad/s, likewise (default 8)"
    )
    p.set_defaults(func=run, arm_keywords=tuple(a.dest for a in arm._group_actions))


def _run_osim(args) -> int:
    from exo_ilc.osim import write_osim_urdf

    given = [k for k in args.arm_keywords if getattr(args, k) is not None]
    if given:
        raise ExoIlcInputError(f"--{given[0].replace('_', '-')}: not with --from-osim")
    coords = None
    if args.coordinates is not None:
        coords = [c.strip() for c in args.coordinates.split(",")]
        if not all(coords):
            raise ExoIlcInputError(f"--coordinates: an empty name in {args.coordinates!r}")
    path, model, joints = write_osim_urdf(
        args.from_osim,
        args.out,
        coords,
        effort=_numbers(args.effort),
        velocity=_numbers(args.velocity),
    )
    locked = [c for c in model.coordinates if c not in joints]
    print(
        f"wrote {path} (OpenSim model {model.name!r}: joints {', '.join(joints)}"
        + (f"; locked at their defaults: {', '.join(locked)}" if locked else "")
        + ")"
    )
    return 0


def run(args) -> int:
    """Run ``exo-ilc urdf``; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (``arm_keywords`` names those passed to the arm).
    """
    if args.from_osim is not None:
        return _run_osim(args)
    from exo_ilc.arm import arm_from_anthropometry
    from exo_ilc.urdf import write_arm_urdf

    keywords = {k: getattr(args, k) for k in args.arm_keywords if getattr(args, k) is not None}
    params = arm_from_anthropometry(**keywords)
    path = write_arm_urdf(params, args.out)
    masses = ", ".join(f"{seg.name} {seg.mass:.3f} kg" for seg in params.segments)
    print(f"wrote {path} ({params.source}; {masses})")
    return 0
