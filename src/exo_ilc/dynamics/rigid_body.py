"""Pinocchio rigid-body dynamics of a URDF arm.

Follows Pinocchio's split between an immutable model and a workspace created from it:
:class:`ArmModel` holds the kinematic/dynamic model and its collision and visual geometry;
:meth:`ArmModel.workspace` creates a ``pinocchio.Data``; the free functions
``f(model, data, q, ...)`` evaluate what the control layer needs:

* :func:`mass_matrix` -- A(q) by CRBA (the paper's metric tensor, eq. 2);
* :func:`nonlinear_effects` -- n(q, qd) = c(q, qd) + g(q) by RNEA (eq. 7);
* :func:`gravity` -- g(q);
* :func:`forward_dynamics` -- ABA;
* :func:`inverse_dynamics` -- RNEA;
* :func:`computed_torque` -- the inner loop of eq. (9), ``v = A(q) u + n(q, qd)``;
* :func:`inverse_dynamics_along`, :func:`forward_dynamics_along` -- RNEA and ABA at every
  sample of a trajectory (N states at once), the one place that loop is written.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from exo_ilc.dynamics.validation import as_state
from exo_ilc.errors import ExoIlcInputError, UnsupportedChainError
from exo_ilc.urdf import build_models

__all__ = [
    "ArmModel",
    "mass_matrix",
    "nonlinear_effects",
    "gravity",
    "forward_dynamics",
    "inverse_dynamics",
    "computed_torque",
    "inverse_dynamics_along",
    "forward_dynamics_along",
]


@dataclass(frozen=True)
class ArmModel:
    """An immutable Pinocchio model of a fixed-base arm built from a URDF.

    Attributes
    ----------
    model : pinocchio.Model
    collision_model, visual_model : pinocchio.GeometryModel
        Empty for an arm built in memory (:meth:`from_parameters` without a folder).
    urdf_path : Path or None
        The file it was loaded from; None for an arm built in memory.

    Examples
    --------
    >>> from exo_ilc.urdf import default_urdf
    >>> arm = ArmModel.load(default_urdf())
    >>> data = arm.workspace()
    >>> mass_matrix(arm, data, np.zeros(3)).shape
    (3, 3)
    """

    model: pin.Model
    collision_model: pin.GeometryModel
    visual_model: pin.GeometryModel
    urdf_path: Path | None = None

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        gravity=(0.0, 0.0, -9.81),
        geometry: bool = True,
        checked: bool = False,
    ) -> ArmModel:
        """Load and check a URDF (physical inertias, one DOF per joint).

        Parameters
        ----------
        path : path-like
            URDF file; ``package://`` and relative mesh paths are resolved by
            :func:`exo_ilc.urdf.build_models` (a mesh not found is left out, with a warning).
        gravity : (3,) array_like
            Gravity vector of the model.
        geometry : bool
            False: the dynamics only (empty geometry, no mesh read; what learning needs,
            playback needs the meshes).
        checked : bool
            The file passed these checks before, unchanged (see
            :func:`exo_ilc.urdf.build_models`): the model is built without yourdfpy.

        Returns
        -------
        ArmModel
        """
        path = Path(path)
        # numbers, structure and physics, naming the link or joint
        built = build_models(path, geometry=geometry, checked=checked)
        _check_joints(built.model, str(path), built.joint_types)
        built.model.gravity = pin.Motion(np.asarray(gravity, float), np.zeros(3))
        return cls(built.model, built.collision_model, built.visual_model, path)

    @classmethod
    def from_parameters(cls, params, directory: str | os.PathLike | None = None) -> ArmModel:
        """The arm of :class:`~exo_ilc.arm.ArmParameters`, built in memory or from files.

        Parameters
        ----------
        params : ArmParameters
        directory : path-like, optional
            When given, the URDF and its meshes are written there
            (``<directory>/<name>.urdf``, e.g. for playback) and loaded back with their
            geometry. When omitted, nothing is written or read: the URDF text goes straight
            to ``pinocchio.buildModelFromXML``; the arm then has no geometry and
            ``urdf_path`` is None.

        Returns
        -------
        ArmModel
        """
        from exo_ilc.urdf import arm_urdf_text, write_arm_urdf

        if directory is not None:
            path = write_arm_urdf(params, Path(directory) / f"{params.name}.urdf")
            return cls.load(path, gravity=params.gravity)
        text = arm_urdf_text(params)
        try:
            model = pin.buildModelFromXML(text)
        except (ValueError, RuntimeError) as exc:
            raise ExoIlcInputError(
                f"arm {params.name!r}: Pinocchio cannot build it: {exc}"
            ) from exc
        _check_joints(model, f"arm {params.name!r}")
        model.gravity = pin.Motion(np.asarray(params.gravity, float), np.zeros(3))
        return cls(model, pin.GeometryModel(), pin.GeometryModel(), None)

    @property
    def nq(self) -> int:
        """Number of joint coordinates."""
        return self.model.nq

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, in the order of q."""
        return tuple(self.model.names[1:])

    @property
    def effort_limit(self) -> np.ndarray:
        """URDF effort limits (N m or N)."""
        return np.array(self.model.effortLimit)

    def workspace(self) -> pin.Data:
        """A new Pinocchio workspace (``pinocchio.Data``) for this model."""
        return self.model.createData()

    def with_scaled_masses(self, factor: float) -> ArmModel:
        """A copy whose every body mass and rotational inertia is multiplied by ``factor``.

        Mass centres stay where they are (a uniform change of density).

        Parameters
        ----------
        factor : float
            Positive factor on every mass and rotational inertia.
        """
        if not (np.isfinite(factor) and factor > 0):
            raise ExoIlcInputError(f"mass factor must be positive, got {factor!r}")
        model = pin.Model(self.model)
        for i in range(1, model.njoints):
            inertia = model.inertias[i]
            model.inertias[i] = pin.Inertia(
                inertia.mass * factor, inertia.lever, inertia.inertia * factor
            )
        return ArmModel(model, self.collision_model, self.visual_model, self.urdf_path)


def _check_joints(model: pin.Model, where: str, types: dict | None = None) -> None:
    """Refuse joints with nq != nv, naming the joint by its URDF type when known."""
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        if joint.nq != joint.nv:
            name = model.names[jid]
            kind = (types or {}).get(name, joint.shortname())
            raise UnsupportedChainError(
                f"{where}: joint {name!r} is {kind} (nq = {joint.nq} != nv = {joint.nv}); "
                "exo-ilc needs one coordinate per degree of freedom (revolute or prismatic)"
            )


def _vec(arm: ArmModel, x, name: str, func: str = "") -> np.ndarray:
    """One state of ``arm`` as a float (n,) array; Pinocchio's functions take no batches."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ExoIlcInputError(f"{name} must be a numeric array: {exc}") from exc
    if a.ndim == 2 and a.shape[1] == arm.nq:
        raise ExoIlcInputError(
            f"{func or 'this function'}: {name} must be one state of shape ({arm.nq},), got a "
            f"batch {a.shape}; Pinocchio's functions take one state (loop over the rows, or "
            "use RodriguesModel, which takes batches)"
        )
    b, _ = as_state(a, arm.nq, name, single=True)
    return b[0]


def _finite(out: np.ndarray, func: str) -> np.ndarray:
    """``out``, or one line saying the result overflowed (inputs too large to have a meaning)."""
    if not np.all(np.isfinite(out)):
        raise ExoIlcInputError(
            f"{func}: the result is not finite (an input is too large: the arithmetic overflowed)"
        )
    return out


def mass_matrix(arm: ArmModel, data: pin.Data, q) -> np.ndarray:
    """Joint-space inertia matrix A(q) by CRBA, symmetric.

    Parameters
    ----------
    arm : ArmModel
    data : pinocchio.Data
        Workspace from ``arm.workspace()``.
    q : (n,) array_like

    Returns
    -------
    (n, n) array
    """
    A = pin.crba(arm.model, data, _vec(arm, q, "q", "mass_matrix"))
    return np.triu(A) + np.triu(A, 1).T


def nonlinear_effects(arm: ArmModel, data: pin.Data, q, qd) -> np.ndarray:
    """n(q, qd) = c(q, qd) + g(q) of eq. (7), by RNEA.

    Parameters
    ----------
    arm : ArmModel
    data : pinocchio.Data
        Workspace from ``arm.workspace()``.
    q, qd : (n,) array_like
        Joint positions (rad) and velocities (rad/s).

    Returns
    -------
    (n,) array
        Joint torques (N m).
    """
    return pin.nonLinearEffects(
        arm.model,
        data,
        _vec(arm, q, "q", "nonlinear_effects"),
        _vec(arm, qd, "qd", "nonlinear_effects"),
    )


def gravity(arm: ArmModel, data: pin.Data, q) -> np.ndarray:
    """Generalized gravity g(q) (Pinocchio's sign, tau = A qdd + c + g).

    Parameters
    ----------
    arm : ArmModel
    data : pinocchio.Data
        Workspace from ``arm.workspace()``.
    q : (n,) array_like
        Joint positions (rad).

    Returns
    -------
    (n,) array
        Joint torques (N m).
    """
    return pin.computeGeneralizedGravity(arm.model, data, _vec(arm, q, "q", "gravity"))


def inverse_dynamics(arm: ArmModel, data: pin.Data, q, qd, qdd) -> np.ndarray:
    """tau = A(q) qdd + n(q, qd), by RNEA.

    Parameters
    ----------
    arm : ArmModel
    data : pinocchio.Data
        Workspace from ``arm.workspace()``.
    q, qd, qdd : (n,) array_like
        Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2).

    Returns
    -------
    (n,) array
        Joint torques tau (N m).
    """
    tau = pin.rnea(
        arm.model,
        data,
        _vec(arm, q, "q", "inverse_dynamics"),
        _vec(arm, qd, "qd", "inverse_dynamics"),
        _vec(arm, qdd, "qdd", "inverse_dynamics"),
    )
    return _finite(tau, "inverse_dynamics")


def forward_dynamics(arm: ArmModel, data: pin.Data, q, qd, tau) -> np.ndarray:
    """qdd = A(q)^-1 (tau - n(q, qd)), by ABA.

    Parameters
    ----------
    arm : ArmModel
    data : pinocchio.Data
        Workspace from ``arm.workspace()``.
    q, qd : (n,) array_like
        Joint positions (rad) and velocities (rad/s).
    tau : (n,) array_like
        Joint torques (N m).

    Returns
    -------
    (n,) array
        Joint accelerations qdd (rad/s^2).
    """
    qdd = pin.aba(
        arm.model,
        data,
        _vec(arm, q, "q", "forward_dynamics"),
        _vec(arm, qd, "qd", "forward_dynamics"),
        _vec(arm, tau, "tau", "forward_dynamics"),
    )
    return _finite(qdd, "forward_dynamics")


def computed_torque(arm: ArmModel, data: pin.Data, q, qd, u) -> np.ndarray:
    """Computed-torque inner loop of eq. (9): ``v = A(q) u + n(q, qd)``.

    Parameters
    ----------
    arm : ArmModel
        The *nominal* model the controller believes in (it may differ from the plant).
    data : pinocchio.Data
    q, qd : (n,) array_like
        Measured state.
    u : (n,) array_like
        Outer-loop command, a joint acceleration (rad/s^2).

    Returns
    -------
    (n,) array
        Joint torques v.

    Notes
    -----
    One RNEA call evaluates ``A(q) u + n(q, qd)`` without forming A.
    """
    q, qd = _vec(arm, q, "q", "computed_torque"), _vec(arm, qd, "qd", "computed_torque")
    tau = pin.rnea(arm.model, data, q, qd, _vec(arm, u, "u", "computed_torque"))
    return _finite(tau, "computed_torque")


def _along(model, q, qd, x, names: tuple[str, str, str], func: str) -> tuple:
    """Three trajectories as float (N, n) arrays of one shape, for ``model``; else one line."""
    n = model.nv
    arrays = []
    for name, a in zip(names, (q, qd, x), strict=True):
        try:
            a = np.asarray(a, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ExoIlcInputError(f"{func}: {name} must be a numeric array: {exc}") from exc
        if a.ndim != 2 or a.shape[1] != n:
            raise ExoIlcInputError(
                f"{func}: {name} must have shape (N, {n}) (one row per sample), got {a.shape}"
            )
        arrays.append(a)
    if not arrays[0].shape == arrays[1].shape == arrays[2].shape:
        raise ExoIlcInputError(
            f"{func}: {', '.join(names)} must have one shape, got "
            + ", ".join(str(a.shape) for a in arrays)
        )
    return tuple(arrays)


def inverse_dynamics_along(
    arm, q, qd, qdd, data: pin.Data | None = None, compiled: bool = False
) -> np.ndarray:
    """tau(t_k) = RNEA(q_k, qd_k, qdd_k) at every sample of a trajectory.

    Parameters
    ----------
    arm : ArmModel or pinocchio.Model
    q, qd, qdd : (N, n) array_like
        Positions (rad), velocities (rad/s) and accelerations (rad/s^2), one row a sample.
    data : pinocchio.Data, optional
        A workspace of the model; default a new one.
    compiled : bool
        False (default): Pinocchio's RNEA per sample. True: the compiled kernel over all
        samples at once, in parallel over the cores from 256 samples
        (:func:`~exo_ilc.dynamics.compiled.generic.inverse_dynamics_batch`; it agrees with
        Pinocchio to about 1e-14 relative, not bit for bit).

    Returns
    -------
    (N, n) array
        Joint torques (N m); with ``qdd = u`` the computed torque of eq. (9) along the
        samples.

    Examples
    --------
    >>> from exo_ilc.urdf import default_urdf
    >>> arm = ArmModel.load(default_urdf())
    >>> inverse_dynamics_along(arm, np.zeros((5, 3)), np.zeros((5, 3)), np.zeros((5, 3))).shape
    (5, 3)
    """
    model = getattr(arm, "model", arm)
    q, qd, qdd = _along(model, q, qd, qdd, ("q", "qd", "qdd"), "inverse_dynamics_along")
    if compiled:
        from exo_ilc.dynamics.compiled import inverse_dynamics_batch, pack_model

        return inverse_dynamics_batch(pack_model(model), q, qd, qdd)
    data = model.createData() if data is None else data
    tau = np.empty_like(q)
    rnea = pin.rnea
    for k in range(q.shape[0]):
        tau[k] = rnea(model, data, q[k], qd[k], qdd[k])
    return tau


def forward_dynamics_along(arm, q, qd, tau, data: pin.Data | None = None) -> np.ndarray:
    """qdd(t_k) = ABA(q_k, qd_k, tau_k) at every sample of a trajectory (Pinocchio).

    Parameters
    ----------
    arm : ArmModel or pinocchio.Model
    q, qd : (N, n) array_like
        Positions (rad) and velocities (rad/s), one row a sample.
    tau : (N, n) array_like
        Joint torques (N m).
    data : pinocchio.Data, optional
        A workspace of the model; default a new one.

    Returns
    -------
    (N, n) array
        Joint accelerations (rad/s^2).
    """
    model = getattr(arm, "model", arm)
    q, qd, tau = _along(model, q, qd, tau, ("q", "qd", "tau"), "forward_dynamics_along")
    data = model.createData() if data is None else data
    qdd = np.empty_like(q)
    aba = pin.aba
    for k in range(q.shape[0]):
        qdd[k] = aba(model, data, q[k], qd[k], tau[k])
    return qdd
