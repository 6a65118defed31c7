"""Packed float arrays of a Pinocchio model: the form every compiled kernel takes.

A model enters the kernels as ``F`` of shape ``(n, NCOL)`` with, per joint (Pinocchio's
order), the joint placement in its parent (rotation row-major, translation), the axis in the
joint frame, the body's mass, lever and rotational inertia about the mass centre (in the
joint frame), the joint type and the parent index; and ``G``, the gravity vector (3,).
The column offsets (``RPL``, ``PPL``, ...) are what the kernels index.
"""

from __future__ import annotations

import numpy as np

from exo_ilc.errors import UnsupportedChainError

__all__ = [
    "NCOL",
    "REVOLUTE",
    "PRISMATIC",
    "RPL",
    "PPL",
    "AX",
    "MASS",
    "LEV",
    "IC",
    "TYPE",
    "PAR",
    "RID",
    "pack_model",
    "stack_models",
    "same_geometry",
    "is_serial_3r",
]

#: Columns of a packed model row.
NCOL = 31
#: Joint type codes in a packed model.
REVOLUTE, PRISMATIC = 0.0, 1.0

#: Column offsets of a packed model row (joint j, Pinocchio joint j + 1): placement rotation
#: (9), placement translation (3), axis (3), mass, lever (3), inertia about the mass centre
#: (9), type, parent index, identity-placement flag.
RPL, PPL, AX, MASS, LEV, IC, TYPE, PAR, RID = 0, 9, 12, 15, 16, 19, 28, 29, 30
_RPL, _PPL, _AX, _M, _LEV, _IC, _TYPE, _PAR, _RID = RPL, PPL, AX, MASS, LEV, IC, TYPE, PAR, RID


def pack_model(model) -> tuple[np.ndarray, np.ndarray]:
    """Packed float arrays of a Pinocchio model, the form every kernel takes.

    Parameters
    ----------
    model : pinocchio.Model or ArmModel
        A fixed-base model whose joints each have one degree of freedom (revolute or
        prismatic, any axis); fixed joints are already merged by Pinocchio.

    Returns
    -------
    F : (n, NCOL) array
        Per joint: placement rotation (9, row-major) and translation (3) in the parent joint
        frame, unit axis (3) in the joint frame, mass, lever (3) and rotational inertia about
        the mass centre (9) in the joint frame, type (0 revolute, 1 prismatic), parent index
        (-1 for the base), and 1 where the placement rotation is the identity (else 0).
    G : (3,) array
        Gravity (linear part of ``model.gravity``).

    Raises
    ------
    UnsupportedChainError
        A joint with more than one degree of freedom, or one that is neither a pure
        rotation nor a pure translation (e.g. helical).
    """
    import pinocchio as pin  # the kernels themselves never need Pinocchio

    model = getattr(model, "model", model)
    n = model.njoints - 1
    if model.nq != n or model.nv != n:
        raise UnsupportedChainError(
            f"compiled kernels need one coordinate per joint (nq = {model.nq}, "
            f"nv = {model.nv}, {n} joints)"
        )
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    F = np.zeros((n, NCOL))
    for jid in range(1, model.njoints):
        j = jid - 1
        name = model.names[jid]
        if model.joints[jid].nq != 1 or model.idx_qs[jid] != j or model.idx_vs[jid] != j:
            raise UnsupportedChainError(
                f"joint {name!r}: compiled kernels need one coordinate per joint, in order"
            )
        S = np.asarray(data.joints[jid].S, dtype=float).reshape(6)
        lin, ang = S[:3], S[3:]
        if np.linalg.norm(lin) < 1e-12 and abs(np.linalg.norm(ang) - 1.0) < 1e-9:
            kind, axis = REVOLUTE, ang
        elif np.linalg.norm(ang) < 1e-12 and abs(np.linalg.norm(lin) - 1.0) < 1e-9:
            kind, axis = PRISMATIC, lin
        else:
            raise UnsupportedChainError(
                f"joint {name!r} ({model.joints[jid].shortname()}) is neither revolute nor "
                "prismatic"
            )
        placement = model.jointPlacements[jid]
        inertia = model.inertias[jid]
        F[j, _RPL : _RPL + 9] = np.asarray(placement.rotation).reshape(9)
        F[j, _PPL : _PPL + 3] = placement.translation
        F[j, _AX : _AX + 3] = axis
        F[j, _M] = inertia.mass
        F[j, _LEV : _LEV + 3] = inertia.lever
        F[j, _IC : _IC + 9] = np.asarray(inertia.inertia).reshape(9)
        F[j, _TYPE] = kind
        F[j, _PAR] = model.parents[jid] - 1
        F[j, _RID] = float(np.array_equal(placement.rotation, np.eye(3)))
    G = np.array(model.gravity.linear, dtype=float)
    return F, G


def stack_models(models, batch: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Packed arrays of several models (or one model repeated), shapes (B, n, NCOL), (B, 3).

    Parameters
    ----------
    models : sequence of (F, G) pairs, or one (F, G) pair
        From :func:`pack_model`.
    batch : int, optional
        Repeat a single pair this many times.
    """
    if isinstance(models, tuple) and len(models) == 2 and np.ndim(models[1]) == 1:
        models = [models] * (batch or 1)
    F = np.ascontiguousarray(np.stack([m[0] for m in models]))
    G = np.ascontiguousarray(np.stack([m[1] for m in models]))
    if batch is not None and F.shape[0] != batch:
        raise UnsupportedChainError(f"{F.shape[0]} models for a batch of {batch}")
    return F, G


_GEOMETRY = np.r_[_RPL:_M, _LEV : _LEV + 3, _TYPE, _PAR, _RID]


def same_geometry(Fa, Fb) -> bool:
    """Whether two packed models differ at most in their inertias.

    Parameters
    ----------
    Fa, Fb : (n, NCOL) arrays
        From :func:`pack_model`.
    """
    return Fa.shape == Fb.shape and np.array_equal(Fa[:, _GEOMETRY], Fb[:, _GEOMETRY])


def is_serial_3r(F) -> bool:
    """Whether every packed model of a stack (B, n, NCOL) is a serial chain of 3 revolutes.

    Parameters
    ----------
    F : (B, n, NCOL) array
        From :func:`stack_models`.
    """
    return (
        F.shape[1] == 3
        and bool(np.all(F[:, :, _TYPE] == REVOLUTE))
        and bool(np.all(F[:, :, _PAR] == np.array([-1.0, 0.0, 1.0])))
    )
