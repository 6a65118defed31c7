"""Inertial parameters of one body: Pinocchio's ten dynamic parameters, log-Cholesky coordinates.

``pi_b = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` about the joint frame
(``Inertia.toDynamicParameters``), and the log-Cholesky coordinates theta (Rucker & Wensing
2022; Pinocchio's ``LogCholeskyParameters``): every theta is a physical body (positive mass,
positive-definite pseudo-inertia, hence the triangle inequalities).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from exo_ilc.errors import ExoIlcInputError

__all__ = ["PARAMETER_NAMES", "log_cholesky_from_inertia", "inertia_from_log_cholesky"]

#: Names of the ten dynamic parameters of one body (Pinocchio's order).
PARAMETER_NAMES = ("m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz")


def log_cholesky_from_inertia(inertia: pin.Inertia) -> np.ndarray:
    """Log-Cholesky coordinates theta (10,) of a physical body (inverse of Pinocchio's map).

    The pseudo-inertia J (4 x 4, positive definite) factors as ``J = U U^T`` with U upper
    triangular, ``U = e^alpha [[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3],
    [0, 0, 0, 1]]``; theta = (alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3).

    Parameters
    ----------
    inertia : pinocchio.Inertia
        A physically consistent body (positive-definite pseudo-inertia).

    Raises
    ------
    ExoIlcInputError
        When the body is not physical (pseudo-inertia not positive definite, e.g. zero mass).
    """
    J = inertia.toPseudoInertia().toMatrix()
    flip = J[::-1, ::-1]
    try:
        L = np.linalg.cholesky(flip)
    except np.linalg.LinAlgError as exc:
        raise ExoIlcInputError(
            f"body of mass {inertia.mass:g} kg is not physical (pseudo-inertia not positive "
            "definite): it has no log-Cholesky coordinates"
        ) from exc
    U = L[::-1, ::-1]
    ea = U[3, 3]
    Un = U / ea
    return np.array(
        [
            np.log(ea),
            np.log(Un[0, 0]),
            np.log(Un[1, 1]),
            np.log(Un[2, 2]),
            Un[0, 1],
            Un[1, 2],
            Un[0, 2],
            Un[0, 3],
            Un[1, 3],
            Un[2, 3],
        ]
    )


def inertia_from_log_cholesky(theta) -> pin.Inertia:
    """The body of log-Cholesky coordinates theta (always physical).

    Parameters
    ----------
    theta : (10,) array_like
        Log-Cholesky coordinates.
    """
    return pin.Inertia.FromLogCholeskyParameters(pin.LogCholeskyParameters(np.asarray(theta)))
