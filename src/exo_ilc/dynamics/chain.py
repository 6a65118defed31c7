"""Serial kinematic chains extracted from a URDF, for the Rodrigues-approach model.

The Rodrigues formulation (paper, section 2) describes an open serial chain by constant data
written in the inertial frame at the reference configuration q = 0. :func:`serial_chain`
reads that data from a URDF: joint axes ``e_k0``, joint kinds ``xi_k``, joint-to-joint
vectors ``rho_kk0``, joint-to-mass-centre vectors ``rho_i0``, masses ``m_i`` and central
inertia tensors ``J_i0``. Links attached through fixed joints are merged into the body that
carries them, as Pinocchio does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import yourdfpy

from exo_ilc.errors import ExoIlcInputError, UnsupportedChainError
from exo_ilc.urdf import load_urdf

__all__ = ["SerialChain", "serial_chain"]

_MOVABLE = {"revolute": 0.0, "prismatic": 1.0}


@dataclass(frozen=True)
class SerialChain:
    """Constant data of a serial chain at q = 0, in the inertial frame.

    Attributes
    ----------
    joint_names : tuple of str
        Movable joints in chain order.
    axes : (n, 3) array
        Unit joint axes ``e_k0``.
    xi : (n,) array
        1 for a prismatic joint, 0 for a revolute one (the paper's ``xi_k``).
    rho_joint : (n, 3) array
        ``rho_kk0``: from joint k-1 (the base origin for k = 1) to joint k.
    rho_com : (n, 3) array
        ``rho_i0``: from joint i to the mass centre of body i.
    masses : (n,) array
        Body masses ``m_i`` (kg).
    inertias : (n, 3, 3) array
        Central inertia tensors ``J_i0`` (kg m^2).
    lower, upper, velocity, effort : (n,) arrays
        Joint limits from the URDF (inf where absent).
    """

    joint_names: tuple[str, ...]
    axes: np.ndarray
    xi: np.ndarray
    rho_joint: np.ndarray
    rho_com: np.ndarray
    masses: np.ndarray
    inertias: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)


def _link_inertia(link: yourdfpy.Link, pose: np.ndarray):
    """Mass, world mass centre and world central inertia of a link at q = 0."""
    if link.inertial is None or not link.inertial.mass:
        return 0.0, pose[:3, 3].copy(), np.zeros((3, 3))
    origin = link.inertial.origin if link.inertial.origin is not None else np.eye(4)
    frame = pose @ origin
    inertia = link.inertial.inertia if link.inertial.inertia is not None else np.zeros((3, 3))
    rot = frame[:3, :3]
    return float(link.inertial.mass), frame[:3, 3].copy(), rot @ inertia @ rot.T


def _combine(parts):
    mass = sum(p[0] for p in parts)
    if mass == 0:
        return 0.0, parts[0][1], np.zeros((3, 3))
    com = sum(p[0] * p[1] for p in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, j in parts:
        d = c - com
        inertia += j + m * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, inertia


def _check_finite(robot: yourdfpy.Robot, where: str) -> None:
    """Refuse NaN/Inf in the numbers the chain is built from, naming the joint or link."""

    def bad(value) -> bool:
        return value is not None and not np.all(np.isfinite(np.asarray(value, dtype=float)))

    for joint in robot.joints:
        fields = {"origin": joint.origin, "axis": joint.axis}
        if joint.limit is not None:
            for key in ("lower", "upper", "effort", "velocity"):
                fields[f"limit {key}"] = getattr(joint.limit, key)
        for key, value in fields.items():
            if bad(value):
                raise ExoIlcInputError(f"{where}: joint {joint.name!r}: {key} is not finite")
    for link in robot.links:
        if link.inertial is None:
            continue
        fields = {
            "inertial origin": link.inertial.origin,
            "inertial mass": link.inertial.mass,
            "inertial inertia": link.inertial.inertia,
        }
        for key, value in fields.items():
            if bad(value):
                raise ExoIlcInputError(f"{where}: link {link.name!r}: {key} is not finite")


def _children(robot: yourdfpy.Robot, links: dict, where: str) -> dict[str, list]:
    """The joints hanging from each link; joints the Rodrigues model cannot take refused."""
    children: dict[str, list[yourdfpy.Joint]] = {name: [] for name in links}
    for joint in robot.joints:
        if joint.type in ("continuous",):
            raise UnsupportedChainError(
                f"{where}: joint {joint.name!r} is continuous: Pinocchio represents it with "
                "nq = 2 (cos, sin) and nv = 1, which the Rodrigues model does not handle"
            )
        if joint.type in ("floating", "planar"):
            raise UnsupportedChainError(
                f"{where}: joint {joint.name!r} is {joint.type}: a free or planar base is not a "
                "one-degree-of-freedom kinematic pair, which the Rodrigues model requires"
            )
        children[joint.parent].append(joint)
    return children


def _walk(links: dict, children: dict, root: str, where: str):
    """Follow the chain from ``root``: its movable joints and the parts of every body.

    Returns the joints' names, world axes, kinds, world positions and limits (lower, upper,
    velocity, effort), and per body the (m, com, J) of the links it is merged from. Links
    hanging from fixed joints with no movable joint below belong to the body they hang
    from; a second branch leading to movable joints is refused.
    """

    def has_movable(link_name: str) -> bool:
        return any(j.type in _MOVABLE or has_movable(j.child) for j in children[link_name])

    names, axes, xi, joints_pos, lims = [], [], [], [], []
    bodies: list[list] = []  # per body: list of (m, com, J)
    pose = {root: np.eye(4)}
    frontier = root
    current_body: list | None = None
    while True:
        # Merge every fixed-joint subtree hanging from `frontier` into the current body and
        # find the (at most one) joint that continues the chain.
        stack = [frontier]
        next_joint = None
        while stack:
            link_name = stack.pop()
            if current_body is not None:
                current_body.append(_link_inertia(links[link_name], pose[link_name]))
            for joint in children[link_name]:
                origin = joint.origin if joint.origin is not None else np.eye(4)
                if joint.type == "fixed" and not has_movable(joint.child):
                    pose[joint.child] = pose[link_name] @ origin
                    stack.append(joint.child)
                    continue
                if next_joint is not None:
                    raise UnsupportedChainError(
                        f"{where}: the tree branches at link {link_name!r}: joints "
                        f"{next_joint[0].name!r} and {joint.name!r} both lead to movable "
                        "joints; the Rodrigues model handles serial chains only"
                    )
                next_joint = (joint, link_name)
        if next_joint is None:
            break
        joint, parent = next_joint
        origin = joint.origin if joint.origin is not None else np.eye(4)
        frame = pose[parent] @ origin
        pose[joint.child] = frame
        frontier = joint.child
        if joint.type == "fixed":
            # A fixed joint on the way to a movable one: part of the same body.
            continue
        axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), float)
        norm = np.linalg.norm(axis)
        if not np.isfinite(norm) or norm == 0:
            raise UnsupportedChainError(f"{where}: joint {joint.name!r} has a zero axis")
        names.append(joint.name)
        axes.append(frame[:3, :3] @ (axis / norm))
        xi.append(_MOVABLE[joint.type])
        joints_pos.append(frame[:3, 3].copy())
        lim = joint.limit
        lims.append(
            [
                (lim.lower if lim and lim.lower is not None else -np.inf),
                (lim.upper if lim and lim.upper is not None else np.inf),
                (lim.velocity if lim and lim.velocity is not None else np.inf),
                (lim.effort if lim and lim.effort is not None else np.inf),
            ]
        )
        current_body = []
        bodies.append(current_body)
    return names, axes, xi, joints_pos, lims, bodies


def serial_chain(urdf_or_path: yourdfpy.URDF | str | os.PathLike) -> SerialChain:
    """Extract the Rodrigues data of a serial chain of revolute and prismatic joints.

    Parameters
    ----------
    urdf_or_path : yourdfpy.URDF or path-like
        The robot. A path is loaded with :func:`exo_ilc.urdf.load_urdf` (physical checks).

    Returns
    -------
    SerialChain

    Raises
    ------
    ExoIlcInputError
        A joint origin, axis or limit, or a link's inertial, that is not finite (a path is
        checked number by number by :func:`~exo_ilc.urdf.load_urdf` first).
    UnsupportedChainError
        For a branching tree (two subtrees that both contain movable joints), a continuous
        joint (nq = 2 != nv = 1 in Pinocchio), a floating or planar joint, a mimic joint, or a
        robot without movable joints. The message names the joint or link.
    """
    if isinstance(urdf_or_path, yourdfpy.URDF):
        urdf, where = urdf_or_path, urdf_or_path.robot.name
    else:
        urdf, where = load_urdf(urdf_or_path), str(urdf_or_path)
    robot = urdf.robot
    _check_finite(robot, where)
    links = {link.name: link for link in robot.links}
    children = _children(robot, links, where)
    roots = set(links) - {j.child for j in robot.joints}
    root = urdf.base_link if urdf.base_link in roots else sorted(roots)[0]
    names, axes, xi, joints_pos, lims, bodies = _walk(links, children, root, where)
    if not names:
        raise UnsupportedChainError(f"{where}: the robot has no revolute or prismatic joint")
    for joint in robot.joints:
        if joint.mimic is not None:
            raise UnsupportedChainError(
                f"{where}: joint {joint.name!r} mimics {joint.mimic.joint!r}: coupled joints "
                "are not supported"
            )

    joints_pos = np.array(joints_pos)
    masses, coms, inertias = [], [], []
    for k, parts in enumerate(bodies):
        m, c, j = _combine(parts) if parts else (0.0, joints_pos[k], np.zeros((3, 3)))
        masses.append(m)
        coms.append(c if m > 0 else joints_pos[k])
        inertias.append(j)
    rho_joint = np.diff(np.vstack([np.zeros(3), joints_pos]), axis=0)
    lims = np.array(lims, dtype=float)
    return SerialChain(
        joint_names=tuple(names),
        axes=np.array(axes),
        xi=np.array(xi),
        rho_joint=rho_joint,
        rho_com=np.array(coms) - joints_pos,
        masses=np.array(masses),
        inertias=np.array(inertias),
        lower=lims[:, 0],
        upper=lims[:, 1],
        velocity=lims[:, 2],
        effort=lims[:, 3],
    )
