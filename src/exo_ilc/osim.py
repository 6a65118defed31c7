"""An OpenSim model's serial arm as a URDF, read with the standard library (no opensim install).

:func:`read_osim` reads an OpenSim 4 model file (``.osim``, XML of ``Version`` 40000 or later):
its bodies (mass, mass centre, inertia about the mass centre in the body frame), its joints
(``WeldJoint``, ``PinJoint`` and ``CustomJoint`` whose ``SpatialTransform`` axes are linear
functions of one coordinate each, or constants) with their offset frames, and its coordinates
(default value, range). :func:`osim_urdf_text` writes the chain as URDF: one link per body
with the body's own frame and inertia, the chosen coordinates as revolute (or prismatic)
joints, every other coordinate locked at its default value (a fixed joint); a model whose
gravity is not along -z is turned so that it is, as the arm's URDFs are (the mass matrix does
not change). :func:`write_osim_urdf` does both and writes the file atomically.

OpenSim's conventions, as the tests check them against OpenSim itself (mass matrix to 1e-9):
a ``PhysicalOffsetFrame``'s orientation is body-fixed X-Y-Z Euler angles; a joint moves its
child frame C in its parent frame P by ``X_PC(q)``, the pose of the child body is
``X_G,parent X_parent,P X_PC(q) X_child,C^-1``; a ``PinJoint`` turns about the frames' z
axis; a ``CustomJoint`` translates along its translation axes (expressed in P) and turns about
rotation1, rotation2, rotation3 in turn, each axis expressed in the frame the previous
rotations left (body-fixed).

The file is parsed with :mod:`xml.etree.ElementTree`; a document type declaration (where
entities would be defined) is refused before parsing, so no entity is ever expanded.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "OsimAxis",
    "OsimJoint",
    "OsimModel",
    "read_osim",
    "osim_urdf_text",
    "write_osim_urdf",
    "rotation_xyz",
    "MAX_OSIM_BYTES",
]

#: Largest .osim file read (bytes): a full-body model with muscles is a few MB.
MAX_OSIM_BYTES = 64 * 2**20
_JOINTS = ("WeldJoint", "PinJoint", "CustomJoint")
_AXES = ("rotation1", "rotation2", "rotation3", "translation1", "translation2", "translation3")


@dataclass(frozen=True)
class OsimAxis:
    """One transform axis of a joint: a rotation about, or a translation along, ``axis``.

    Attributes
    ----------
    kind : {"rotation", "translation"}
    axis : (3,) array
        Unit axis.
    coordinate : str or None
        The coordinate it follows (None: a constant).
    slope, intercept : float
        The angle (rad) or distance (m) is ``slope * coordinate + intercept`` (a constant's
        value is its ``intercept``).
    """

    kind: str
    axis: np.ndarray
    coordinate: str | None
    slope: float
    intercept: float


@dataclass(frozen=True)
class OsimJoint:
    """A joint of the model: parent and child body, offset frames and transform axes.

    Attributes
    ----------
    name, kind : str
        Its name and XML element (``WeldJoint``, ``PinJoint``, ``CustomJoint``).
    parent, child : str
        Body names (``ground`` for the ground).
    x_parent, x_child : (4, 4) arrays
        The joint's frames P and C in the parent and child body frames.
    axes : tuple of OsimAxis
        Translations first, then rotations, in the order they are applied.
    """

    name: str
    kind: str
    parent: str
    child: str
    x_parent: np.ndarray
    x_child: np.ndarray
    axes: tuple = ()


@dataclass
class OsimModel:
    """What the conversion reads of an ``.osim`` model.

    Attributes
    ----------
    name : str
    path : Path
    gravity : (3,) array
    bodies : dict of str to (mass, (3,) com, (3, 3) inertia)
        The inertia about the mass centre, in the body frame.
    joints : list of OsimJoint
    coordinates : dict of str to (default, lower, upper, joint name)
    """

    name: str
    path: Path
    gravity: np.ndarray
    bodies: dict = field(default_factory=dict)
    joints: list = field(default_factory=list)
    coordinates: dict = field(default_factory=dict)


def rotation_xyz(angles) -> np.ndarray:
    """Body-fixed X-Y-Z Euler angles (OpenSim's ``orientation``) as a rotation matrix.

    Parameters
    ----------
    angles : (3,) array_like
        Angles about x, then the new y, then the new z (rad).

    Returns
    -------
    (3, 3) array
        ``Rx(a) Ry(b) Rz(c)``.
    """
    a, b, c = (float(v) for v in angles)
    return (
        _axis_rotation((1, 0, 0), a) @ _axis_rotation((0, 1, 0), b) @ _axis_rotation((0, 0, 1), c)
    )


def _axis_rotation(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * (kx @ kx)


def _pose(rotation=None, translation=None) -> np.ndarray:
    x = np.eye(4)
    if rotation is not None:
        x[:3, :3] = rotation
    if translation is not None:
        x[:3, 3] = translation
    return x


def _numbers(node, tag: str, count: int, where: str, default=None) -> np.ndarray:
    child = node.find(tag)
    if child is None or child.text is None or not child.text.strip():
        if default is not None:
            return np.asarray(default, float)
        raise ExoIlcInputError(f"{where}: <{tag}> missing")
    try:
        values = np.array([float(v) for v in child.text.split()])
    except ValueError:
        raise ExoIlcInputError(f"{where}: <{tag}> is not {count} numbers") from None
    if values.size != count or not np.all(np.isfinite(values)):
        raise ExoIlcInputError(f"{where}: <{tag}> must be {count} finite numbers")
    return values


def _body(node, where: str) -> tuple:
    mass = float(_numbers(node, "mass", 1, where)[0])
    com = _numbers(node, "mass_center", 3, where, default=(0, 0, 0))
    i = _numbers(node, "inertia", 6, where, default=(0,) * 6)  # xx yy zz xy xz yz
    inertia = np.array([[i[0], i[3], i[4]], [i[3], i[1], i[5]], [i[4], i[5], i[2]]])
    if mass < 0:
        raise ExoIlcInputError(f"{where}: <mass> must be >= 0, got {mass!r}")
    return mass, com, inertia


def _frame_body(socket: str, where: str) -> str:
    """The body a frame path names: ``/bodyset/NAME``, ``/ground`` (or ``../NAME``)."""
    parts = [p for p in socket.strip().split("/") if p not in ("", "..")]
    if parts == ["ground"]:
        return "ground"
    if len(parts) == 2 and parts[0] == "bodyset":
        return parts[1]
    if len(parts) == 1:
        return parts[0]
    raise ExoIlcInputError(f"{where}: frame {socket!r} is not a body or the ground")


def _joint_frame(joint, socket_tag: str, where: str) -> tuple[str, np.ndarray]:
    """The body a joint's parent or child frame is on, and the frame's pose in that body."""
    socket = (joint.findtext(socket_tag) or "").strip()
    if not socket:
        raise ExoIlcInputError(f"{where}: <{socket_tag}> missing")
    for frame in joint.iterfind("frames/PhysicalOffsetFrame"):
        if frame.get("name") == socket:
            fw = f"{where} frame {socket!r}"
            body = _frame_body(frame.findtext("socket_parent") or "", fw)
            rotation = rotation_xyz(_numbers(frame, "orientation", 3, fw, default=(0, 0, 0)))
            return body, _pose(rotation, _numbers(frame, "translation", 3, fw, default=(0, 0, 0)))
    return _frame_body(socket, where), np.eye(4)


def _function(axis_node, where: str) -> tuple[float, float]:
    """(slope, intercept) of a transform axis' function."""
    for tag in ("LinearFunction", "Constant"):
        func = axis_node.find(tag)
        if func is None:
            continue
        if tag == "Constant":
            return 0.0, float(_numbers(func, "value", 1, where)[0])
        slope, intercept = _numbers(func, "coefficients", 2, where)
        return float(slope), float(intercept)
    kinds = [child.tag for child in axis_node if child.tag not in ("coordinates", "axis")]
    raise ExoIlcInputError(
        f"{where}: function {kinds[0] if kinds else 'none'} is not supported "
        "(a LinearFunction of one coordinate, or a Constant)"
    )


def _custom_axes(joint, where: str) -> tuple:
    transform = joint.find("SpatialTransform")
    if transform is None:
        raise ExoIlcInputError(f"{where}: <SpatialTransform> missing")
    found = {}
    for node in transform.iterfind("TransformAxis"):
        name = node.get("name", "")
        if name not in _AXES:
            raise ExoIlcInputError(f"{where}: unknown TransformAxis {name!r}")
        aw = f"{where} {name}"
        coords = (node.findtext("coordinates") or "").split()
        if len(coords) > 1:
            raise ExoIlcInputError(f"{aw}: follows {len(coords)} coordinates (one at most)")
        axis = _numbers(node, "axis", 3, aw)
        if np.linalg.norm(axis) == 0:
            raise ExoIlcInputError(f"{aw}: <axis> is zero")
        slope, intercept = _function(node, aw)
        coordinate = coords[0] if coords else None
        if coordinate is None:
            slope = 0.0
        found[name] = OsimAxis(name[:-1], axis / np.linalg.norm(axis), coordinate, slope, intercept)
    order = ("translation1", "translation2", "translation3", "rotation1", "rotation2", "rotation3")
    return tuple(found[n] for n in order if n in found)


def _joint(node, where: str) -> OsimJoint:
    parent, x_parent = _joint_frame(node, "socket_parent_frame", where)
    child, x_child = _joint_frame(node, "socket_child_frame", where)
    if node.tag == "WeldJoint":
        axes = ()
    elif node.tag == "PinJoint":
        coords = [c.get("name") for c in node.iterfind("coordinates/Coordinate")]
        if len(coords) != 1:
            raise ExoIlcInputError(f"{where}: a PinJoint has one coordinate, found {len(coords)}")
        axes = (OsimAxis("rotation", np.array([0.0, 0.0, 1.0]), coords[0], 1.0, 0.0),)
    else:
        axes = _custom_axes(node, where)
    return OsimJoint(node.get("name", ""), node.tag, parent, child, x_parent, x_child, axes)


def _parse(path: Path):
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ExoIlcInputError(f"{path}: cannot read it: {exc.strerror}") from None
    if size > MAX_OSIM_BYTES:
        raise ExoIlcInputError(f"{path}: {size} bytes, over the {MAX_OSIM_BYTES} read")
    raw = path.read_bytes()
    if b"<!DOCTYPE" in raw or b"<!ENTITY" in raw:
        raise ExoIlcInputError(f"{path}: a document type declaration is not accepted")
    try:
        return ET.fromstring(raw)
    except ET.ParseError as exc:
        raise ExoIlcInputError(f"{path}: not valid XML: {exc}") from None


def read_osim(path: str | os.PathLike) -> OsimModel:
    """Read the bodies, joints and coordinates of an OpenSim 4 model file.

    Parameters
    ----------
    path : path-like
        The ``.osim`` file.

    Returns
    -------
    OsimModel

    Raises
    ------
    ExoIlcInputError
        One line naming the file and the body, joint, axis or element: not an OpenSim 4
        document, a missing or non-numeric value, an unsupported joint type or function.
    """
    path = Path(path)
    doc = _parse(path)
    model = doc.find("Model") if doc.tag == "OpenSimDocument" else None
    if model is None:
        raise ExoIlcInputError(f"{path}: not an OpenSim model (<OpenSimDocument><Model>)")
    version = doc.get("Version", "0")
    if not version.isdigit() or int(version) < 40000:
        raise ExoIlcInputError(
            f"{path}: OpenSim document version {version}: needs 40000 or later (open and save "
            "the model in OpenSim 4)"
        )
    where = str(path)
    gravity = _numbers(model, "gravity", 3, where, default=(0, -9.80665, 0))
    out = OsimModel(model.get("name", path.stem), path, gravity)
    for node in model.iterfind("BodySet/objects/Body"):
        name = node.get("name", "")
        out.bodies[name] = _body(node, f"{where}: body {name!r}")
    joints = model.find("JointSet/objects")
    for node in joints if joints is not None else ():
        jw = f"{where}: joint {node.get('name', '')!r}"
        if node.tag not in _JOINTS:
            raise ExoIlcInputError(f"{jw}: {node.tag} is not supported ({', '.join(_JOINTS)})")
        joint = _joint(node, jw)
        for body in (joint.parent, joint.child):
            if body != "ground" and body not in out.bodies:
                raise ExoIlcInputError(f"{jw}: names body {body!r}, which does not exist")
        out.joints.append(joint)
        for coord in node.iterfind("coordinates/Coordinate"):
            cw = f"{where}: coordinate {coord.get('name', '')!r}"
            default = float(_numbers(coord, "default_value", 1, cw, default=(0.0,))[0])
            lower, upper = _numbers(coord, "range", 2, cw, default=(-math.pi, math.pi))
            out.coordinates[coord.get("name", "")] = (default, lower, upper, joint.name)
    for joint in out.joints:
        for axis in joint.axes:
            if axis.coordinate is not None and axis.coordinate not in out.coordinates:
                raise ExoIlcInputError(
                    f"{where}: joint {joint.name!r}: coordinate {axis.coordinate!r} is not "
                    "one of its coordinates"
                )
    return out


def _rpy(rotation: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw of a rotation matrix (``R = Rz(yaw) Ry(pitch) Rx(roll)``)."""
    r = rotation
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if math.hypot(r[0, 0], r[1, 0]) > 1e-9:
        roll, yaw = math.atan2(r[2, 1], r[2, 2]), math.atan2(r[1, 0], r[0, 0])
    else:  # pitch at +-90 degrees: roll and yaw turn about the same axis, put it all in roll
        roll, yaw = math.atan2(-r[1, 2], r[1, 1]), 0.0
    back = (_axis_rotation((0, 0, 1), yaw) @ _axis_rotation((0, 1, 0), pitch)) @ _axis_rotation(
        (1, 0, 0), roll
    )
    assert np.abs(back - r).max() < 1e-12, "rpy round trip"
    return roll, pitch, yaw


def _text(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _origin(parent_el, pose: np.ndarray) -> None:
    ET.SubElement(parent_el, "origin", xyz=_text(pose[:3, 3]), rpy=_text(_rpy(pose[:3, :3])))


def _gravity_turn(gravity: np.ndarray) -> np.ndarray:
    """The rotation taking the model's gravity direction to -z (identity without gravity)."""
    norm = float(np.linalg.norm(gravity))
    if norm == 0:
        return np.eye(3)
    g, down = gravity / norm, np.array([0.0, 0.0, -1.0])
    axis = np.cross(g, down)
    s, c = float(np.linalg.norm(axis)), float(g @ down)
    if s < 1e-12:
        return np.eye(3) if c > 0 else _axis_rotation((1, 0, 0), math.pi)
    return _axis_rotation(axis, math.atan2(s, c))


class _UrdfChain:
    """Builds the URDF tree, link by link and joint by joint."""

    def __init__(self, name: str, effort, velocity):
        self.robot = ET.Element("robot", name=name)
        self.effort, self.velocity = effort, velocity
        self.moving: list[str] = []

    def link(self, name: str, inertial=None) -> None:
        el = ET.SubElement(self.robot, "link", name=name)
        if inertial is not None and inertial[0] > 0:
            mass, com, inertia = inertial
            node = ET.SubElement(el, "inertial")
            ET.SubElement(node, "origin", xyz=_text(com), rpy="0.0 0.0 0.0")
            ET.SubElement(node, "mass", value=repr(float(mass)))
            keys = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2)}
            keys["izz"] = (2, 2)
            ET.SubElement(node, "inertia", {k: repr(float(inertia[ij])) for k, ij in keys.items()})

    def joint(self, name, kind, parent, child, pose, axis=None, limits=None) -> None:
        el = ET.SubElement(self.robot, "joint", name=name, type=kind)
        _origin(el, pose)
        ET.SubElement(el, "parent", link=parent)
        ET.SubElement(el, "child", link=child)
        if axis is not None:
            ET.SubElement(el, "axis", xyz=_text(axis))
            lower, upper = limits
            effort, velocity = self.effort(len(self.moving)), self.velocity(len(self.moving))
            ET.SubElement(
                el,
                "limit",
                lower=repr(float(lower)),
                upper=repr(float(upper)),
                effort=repr(float(effort)),
                velocity=repr(float(velocity)),
            )
            self.moving.append(name)


def _emit_joint(chain: _UrdfChain, model: OsimModel, joint: OsimJoint, chosen) -> None:
    """The URDF joints of one OpenSim joint: moving ones for the chosen coordinates."""
    where = f"{model.path}: joint {joint.name!r}"
    pose, link, used = joint.x_parent.copy(), joint.parent, set()
    for k, axis in enumerate(joint.axes):
        coord = axis.coordinate
        if coord is None or coord not in chosen:
            value = axis.intercept
            if coord is not None:
                value += axis.slope * model.coordinates[coord][0]  # locked at its default
            step = _axis_rotation(axis.axis, value) if axis.kind == "rotation" else None
            pose = pose @ (_pose(step) if step is not None else _pose(None, value * axis.axis))
            continue
        if coord in used:
            raise ExoIlcInputError(
                f"{where}: coordinate {coord!r} drives two transform axes (a URDF joint "
                "follows one): leave it out of --coordinates"
            )
        if abs(abs(axis.slope) - 1.0) > 1e-12:
            raise ExoIlcInputError(
                f"{where}: coordinate {coord!r} turns its axis by {axis.slope!r} x its value "
                "(a URDF joint needs a slope of 1 or -1)"
            )
        used.add(coord)
        if axis.kind == "rotation":
            offset = _pose(_axis_rotation(axis.axis, axis.intercept))
        else:
            offset = _pose(None, axis.intercept * axis.axis)
        inner = f"{joint.name}_{coord}_frame" if k < len(joint.axes) else joint.child
        chain.link(inner)
        _, lower, upper, _ = model.coordinates[coord]
        kind = "revolute" if axis.kind == "rotation" else "prismatic"
        chain.joint(
            coord, kind, link, inner, pose @ offset, np.sign(axis.slope) * axis.axis, (lower, upper)
        )
        pose, link = np.eye(4), inner
    chain.joint(
        f"{joint.name}_to_{joint.child}",
        "fixed",
        link,
        joint.child,
        pose @ np.linalg.inv(joint.x_child),
    )


def osim_urdf_text(
    model: OsimModel, coordinates=None, effort=40.0, velocity=8.0
) -> tuple[str, list[str]]:
    """The model's chain as URDF text: the chosen coordinates move, the others are locked.

    Parameters
    ----------
    model : OsimModel
        As :func:`read_osim` read it.
    coordinates : sequence of str, optional
        The coordinates that become the URDF's joints (their names are the joints' names,
        their ranges the limits). Default: every coordinate of the model.
    effort, velocity : float or sequence of float
        ``<limit effort velocity>`` of each joint (N m or N, rad/s or m/s; OpenSim's joints
        have none), one value for all or one per chosen coordinate.

    Returns
    -------
    text : str
        The URDF.
    joints : list of str
        Its moving joints, root first.
    """
    chosen = list(model.coordinates) if coordinates is None else list(coordinates)
    for name in chosen:
        if name not in model.coordinates:
            raise ExoIlcInputError(
                f"{model.path}: no coordinate {name!r} (the model's: "
                f"{', '.join(model.coordinates)})"
            )
    if len(set(chosen)) != len(chosen):
        raise ExoIlcInputError(f"{model.path}: a coordinate is chosen twice: {', '.join(chosen)}")

    def per_joint(value, what):
        values = np.atleast_1d(np.asarray(value, float))
        if values.size not in (1, len(chosen)) or not np.all(np.isfinite(values) & (values > 0)):
            raise ExoIlcInputError(
                f"--{what}: one positive number or one per coordinate ({len(chosen)})"
            )
        return lambda i: values[min(i, values.size - 1)]

    chain = _UrdfChain(model.name, per_joint(effort, "effort"), per_joint(velocity, "velocity"))
    chain.link("world")
    chain.link("ground")
    chain.joint("world_to_ground", "fixed", "world", "ground", _pose(_gravity_turn(model.gravity)))
    by_parent: dict[str, list[OsimJoint]] = {}
    for joint in model.joints:
        by_parent.setdefault(joint.parent, []).append(joint)
    placed, todo = {"ground"}, ["ground"]
    while todo:
        for joint in by_parent.get(todo.pop(0), []):
            if joint.child in placed:
                raise ExoIlcInputError(
                    f"{model.path}: body {joint.child!r} is the child of more than one joint "
                    f"(a closed loop at joint {joint.name!r})"
                )
            chain.link(joint.child, model.bodies[joint.child])
            _emit_joint(chain, model, joint, set(chosen))
            placed.add(joint.child)
            todo.append(joint.child)
    loose = sorted(set(model.bodies) - placed)
    if loose:
        raise ExoIlcInputError(f"{model.path}: body {loose[0]!r} is not joined to the ground")
    order = [name for name in chain.moving]
    ET.indent(chain.robot)
    return ET.tostring(chain.robot, encoding="unicode") + "\n", order


def write_osim_urdf(
    osim_path, urdf_path, coordinates=None, effort=40.0, velocity=8.0
) -> tuple[Path, OsimModel, list[str]]:
    """Convert an ``.osim`` model into a URDF file (atomic write).

    Parameters
    ----------
    osim_path : path-like
        The OpenSim 4 model.
    urdf_path : path-like
        The URDF to write (``.urdf``; its folder is made if missing).
    coordinates, effort, velocity
        As :func:`osim_urdf_text`.

    Returns
    -------
    path : Path
        The URDF written.
    model : OsimModel
    joints : list of str
        The URDF's moving joints, root first.
    """
    from exo_ilc.io import atomic_write_bytes

    out = Path(urdf_path)
    if out.suffix != ".urdf":
        raise ExoIlcInputError(f"--out: the URDF's name must end in .urdf, got {str(out)!r}")
    model = read_osim(osim_path)
    text, joints = osim_urdf_text(model, coordinates, effort, velocity)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, text.encode())
    return out, model, joints
