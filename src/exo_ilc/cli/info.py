"""``exo-ilc info``: the arm and its dynamics at a sample state, from both models."""

from __future__ import annotations

from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Register ``info`` on the ``exo-ilc`` subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``exo-ilc`` parser.
    """
    p = sub.add_parser(
        "info",
        help="print the arm and A(q), n(q, qd) from Pinocchio and the Rodrigues model",
        description="Print the arm's joints and masses and its mass matrix and nonlinear "
        "effects at a sample state, from Pinocchio and from the Rodrigues model.",
    )
    p.add_argument("--urdf", default=None, help="URDF file (default: the paper's arm)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``exo-ilc info``; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    """
    import numpy as np

    from exo_ilc.dynamics.rigid_body import ArmModel, mass_matrix, nonlinear_effects
    from exo_ilc.dynamics.rodrigues import RodriguesModel
    from exo_ilc.urdf import default_urdf

    path = Path(args.urdf) if args.urdf else default_urdf()
    arm = ArmModel.load(path)
    rod = RodriguesModel.from_urdf(path)
    # a sample state for any number of joints: the paper arm's (0.3, 0.5, 0.8) continued
    q = np.resize([0.3, 0.5, 0.8], arm.nq)
    qd = np.resize([0.2, -0.4, 0.6], arm.nq)
    data = arm.workspace()
    np.set_printoptions(precision=5, suppress=True)
    print(f"URDF: {path}")
    print("joints:", ", ".join(arm.joint_names))
    print("masses (kg):", [round(float(i.mass), 4) for i in arm.model.inertias[1:]])
    print(f"sample state q = {q}, qd = {qd}")
    print("A(q), Pinocchio CRBA:\n", mass_matrix(arm, data, q))
    print("A(q), Rodrigues:\n", rod.mass_matrix(q))
    print("n(q, qd), Pinocchio RNEA:", nonlinear_effects(arm, data, q, qd))
    print("n(q, qd), Rodrigues:     ", rod.coriolis(q, qd) + rod.gravity(q))
    gap = max(
        float(np.abs(mass_matrix(arm, data, q) - rod.mass_matrix(q)).max()),
        float(
            np.abs(nonlinear_effects(arm, data, q, qd) - rod.coriolis(q, qd) - rod.gravity(q)).max()
        ),
    )
    print(f"largest difference between the two models: {gap:.2e}")
    return 0
