"""Creating a session folder: inputs read and checked first, then written, session.json last.

:func:`plan_session` reads and checks every input without touching the folder;
:func:`write_session` then writes the folder under its lock, ``session.json`` last (the commit
point of ``new``). :meth:`exo_ilc.session.session.Session.create` runs the two.
"""

from __future__ import annotations

import json
import os
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from exo_ilc.control.registry import check_params
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import atomic_write_bytes
from exo_ilc.reference import Reference
from exo_ilc.session import DEFAULT_LAW
from exo_ilc.session.formats import (
    feedforward_bytes,
    reference_bytes,
    sha256_hex,
    utc_now,
)
from exo_ilc.session.ingest import SessionLimits, check_reference_limits
from exo_ilc.session.store import FORMAT, SessionStore

__all__ = [
    "SessionPlan",
    "plan_session",
    "write_session",
    "copy_urdf",
    "session_scenario",
    "SESSION_UNSET",
]


#: The body mass the generated arm's effort limits are for (the paper's arm: 40, 40, 30 N m).
LIMITS_BODY_MASS = 50.0


def session_effort_limit(plan, model) -> list[float]:
    """A session's effort limits (N m per joint): the rule, in order.

    1. ``[nonlinear] effort_limit`` of the session's config, when it gives them (per patient);
    2. for an arm built from the patient's body mass (no ``--urdf``), the generated arm's
       limits scaled by ``body mass / 50 kg`` (the limits are a 50 kg patient's: a heavier
       arm needs, and bears, proportionally more torque);
    3. the URDF's ``<limit effort>``.

    Parameters
    ----------
    plan : SessionPlan
    model : ArmModel
        The session's arm.

    Returns
    -------
    list of float
    """
    given = plan.scenario.sections.plant.effort_limit
    if given:
        return [float(v) for v in given]
    limits = model.effort_limit.astype(float)
    if plan.body_mass is not None:
        limits = limits * (float(plan.body_mass) / LIMITS_BODY_MASS)
    return limits.tolist()


#: What a session's scenario needs not give: the motion is the session's reference file (a
#: scenario's ``reference.q_final`` is never read by a session; zeros stand in for it on an
#: arm whose number of joints the paper's values do not fit).
SESSION_UNSET = {("reference", "q_final"): lambda n: [0.0] * n}


def session_scenario(config=None, urdf=None, joints=None):
    """The scenario of a session: the config's (or the paper's), for the session's arm.

    A session's motion is its reference file, so on an arm of any number of joints the
    config need not give ``reference.q_final`` (:data:`SESSION_UNSET`); the feedback gains
    and the other per-joint values it must.

    Parameters
    ----------
    config : path-like, optional
        Scenario TOML.
    urdf : path-like, optional
        The session's URDF when it is not the scenario's arm: unless its joints are the
        scenario's, the scenario is loaded for this arm (``[arm] urdf``: its joints, the
        per-joint values of the config for them, the defaults chosen for them).
    joints : sequence of str, optional
        The joint names of ``urdf`` when its model is at hand (it is then not loaded again
        to name them).

    Returns
    -------
    Scenario
    """
    from exo_ilc.config.joints import arm_joint_names
    from exo_ilc.config.scenario import load_scenario

    if urdf is None:
        return load_scenario(config, unset=SESSION_UNSET)
    urdf = Path(urdf).resolve()
    names = tuple(joints) if joints is not None else arm_joint_names({"urdf": str(urdf)}, Path)
    try:
        scenario = load_scenario(config, unset=SESSION_UNSET)
    except ExoIlcInputError:  # a config written for this arm: read it for this arm
        scenario = None
    if scenario is not None and scenario.joint_names == names:
        return scenario
    return load_scenario(config, {"urdf": str(urdf)}, unset=SESSION_UNSET)


def _outside_mesh(name: str, urdf: Path) -> tuple[Path | None, Path | None]:
    """Where a ``package://``, ``file://`` or absolute mesh goes in the copy, and its file.

    ``package://P/rest`` goes to ``P/rest``, any other to ``meshes/<its name>``; (None, None)
    when :func:`exo_ilc.meshes.resolve_mesh` does not find it.
    """
    from exo_ilc.meshes import resolve_mesh

    found = resolve_mesh(name, urdf)
    if found is None:
        return None, None
    if name.startswith("package://"):
        rel = Path(os.path.normpath(name[len("package://") :]))
        if not rel.parts or rel.parts[0] == ".." or rel.is_absolute():
            rel = Path("meshes") / found.name
    else:
        rel = Path("meshes") / found.name
    return rel, found


def copy_urdf(src: Path, folder: Path) -> Path:
    """Copy a URDF and the mesh files it names into ``folder`` (atomic writes).

    A mesh named above the URDF's folder (``../meshes/link.obj``, a ROS package's layout) is
    copied without the leading ``..`` (``meshes/link.obj``) and the copy names it so. A
    ``package://P/rest`` mesh (found as :func:`exo_ilc.meshes.resolve_mesh` finds it: the
    URDF's folders, ``ROS_PACKAGE_PATH``, ...) is copied to ``P/rest`` and a ``file://`` or
    absolute one to ``meshes/<its name>``, and the copy names them there, so the session
    plays its meshes without the package. One that is not found is left as named.

    Parameters
    ----------
    src : Path
        The URDF.
    folder : Path
        Where ``arm.urdf`` and its meshes go.

    Returns
    -------
    Path
        ``folder / "arm.urdf"``.
    """
    from lxml import etree

    raw = src.read_bytes()
    try:
        root = etree.fromstring(raw)
    except etree.XMLSyntaxError as exc:
        raise ExoIlcInputError(f"{src}: not valid XML: {exc}") from None
    copied: dict[Path, Path] = {}  # where in the copy -> the file it came from
    moved = False
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if not name:
            continue
        if "://" in name or os.path.isabs(name):
            rel, mesh_src = _outside_mesh(name, src)
            if rel is None:
                continue  # not found: left as named (a MissingMeshWarning when loaded)
            mesh.set("filename", rel.as_posix())
            moved = True
        else:
            rel = Path(os.path.normpath(name))
            mesh_src = src.parent / rel
        if rel.parts and rel.parts[0] == "..":
            # A ROS package's layout (urdf/arm.urdf naming ../meshes/link.obj): the mesh is
            # copied beside the URDF's copy, under the path without the leading "..".
            rel = Path(*[p for p in rel.parts if p != ".."])
            if not rel.parts:
                raise ExoIlcInputError(f"{src}: mesh {name!r} names no file")
            mesh.set("filename", rel.as_posix())
            moved = True
        if not mesh_src.is_file():
            continue
        if copied.setdefault(rel, mesh_src.resolve()) != mesh_src.resolve():
            raise ExoIlcInputError(
                f"{src}: meshes {str(copied[rel])!r} and {str(mesh_src)!r} would both be "
                f"copied to {rel.as_posix()!r} in the session; rename one"
            )
        atomic_write_bytes(folder / rel, mesh_src.read_bytes())
    if moved:
        raw = etree.tostring(root, xml_declaration=True, encoding="utf-8")
    return atomic_write_bytes(folder / "arm.urdf", raw)


@dataclass
class SessionPlan:
    """Every input of a new session, read and checked, nothing written yet.

    Attributes
    ----------
    reference : Reference
        On its final grid.
    ref_path : Path
        The reference file as given.
    ref_raw : bytes
        Its content.
    columns : list of str or None
        OpenSim columns for q1..qN.
    dt : float or None
        The resampling asked for.
    urdf : Path or None
        The patient's URDF, or None for ``params_arm``.
    params_arm : object or None
        Anthropometric arm parameters (:func:`exo_ilc.arm.arm_from_anthropometry`).
    config_raw : bytes or None
        The config file's content.
    scenario : Scenario
        The scenario the gains come from, for the session's arm (:func:`session_scenario`):
        its joints are the session's.
    law : str
        The law's name.
    params : dict
        The law's parameters.
    limits : SessionLimits
        What trials must satisfy.
    body_mass : float or None
        The patient's body mass (kg) of an arm built from it (None with a URDF).
    """

    reference: Reference
    ref_path: Path
    ref_raw: bytes
    columns: list | None
    dt: float | None
    urdf: Path | None
    params_arm: object
    config_raw: bytes | None
    scenario: object
    law: str
    params: dict
    limits: SessionLimits
    body_mass: float | None = None


def plan_session(
    root: Path,
    reference,
    law=None,
    config=None,
    urdf=None,
    body_mass=None,
    height=None,
    sex=None,
    columns=None,
    dt=None,
    limits: SessionLimits | None = None,
) -> SessionPlan:
    """Read and check the inputs of ``exo-ilc session new`` (nothing is written).

    Parameters
    ----------
    root : Path
        The session folder: missing, or an empty folder.
    reference : path-like
        The reference file.
    law : str, optional
        The law's name.
    config : path-like, optional
        Scenario TOML.
    urdf : path-like, optional
        The patient's arm.
    body_mass, height, sex : optional
        The anthropometric arm instead.
    columns : sequence of str, optional
        OpenSim columns for q1..qN (one per joint of the arm).
    dt : float, optional
        Resample the reference.
    limits : SessionLimits, optional
        What trials must satisfy.

    Returns
    -------
    SessionPlan
    """
    limits = limits or SessionLimits()
    _check_new_folder(root, urdf, body_mass, height, sex)
    scenario = session_scenario(config, urdf)
    user_law = None
    config_raw = None
    if config is not None:
        config_raw = Path(config).read_bytes()
        user_law = tomllib.loads(config_raw.decode()).get("law", {}).get("type")
    name = law or user_law or DEFAULT_LAW
    params = scenario.params_for(name)
    check_params(name, params, scenario.n_joints, "law.params")
    ref_path = Path(reference)
    ref = Reference.from_file(
        ref_path, columns, dt, "--dt", limits.max_file_bytes, joints=scenario.joint_names
    )
    ref_raw = ref_path.read_bytes()
    urdf, params_arm, body_mass = _plan_arm(scenario, urdf, body_mass, height, sex)
    return SessionPlan(
        ref,
        ref_path,
        ref_raw,
        list(columns) if columns else None,
        dt,
        None if urdf is None else Path(urdf),
        params_arm,
        config_raw,
        scenario,
        name,
        params,
        limits,
        body_mass,
    )


def _check_new_folder(root: Path, urdf, body_mass, height, sex) -> None:
    """Refuse a session folder that is not new and empty, or both kinds of arm."""
    if urdf is not None and (body_mass is not None or height is not None or sex):
        raise ExoIlcInputError("give either --urdf or --body-mass/--height/--sex, not both")
    if root.is_symlink():
        raise ExoIlcInputError(f"{root}: a symbolic link; give the folder it points to")
    for parent in Path(os.path.abspath(root)).parents:
        if (parent / "session.json").is_file():
            raise ExoIlcInputError(
                f"{root}: inside the session folder {str(parent)!r}; a session is a folder of "
                "its own"
            )
    if root.exists():
        if not root.is_dir():
            raise ExoIlcInputError(f"{root}: exists and is not a folder")
        entries = {p.name for p in root.iterdir()}
        if (root / "session.json").exists():
            raise ExoIlcInputError(f"{root}: a session already exists there")
        if entries and ".lock" not in entries:
            raise ExoIlcInputError(f"{root}: exists and is not empty")
    if urdf is not None and not Path(urdf).is_file():
        raise ExoIlcInputError(f"--urdf: file not found: {str(urdf)!r}")


def _plan_arm(scenario, urdf, body_mass, height, sex):
    """The session's arm: ``(urdf, None, None)`` or ``(None, ArmParameters, body_mass)``.

    The URDF given, else the scenario's ``arm.urdf`` (unless an anthropometric arm is
    asked for), else the anthropometric arm of the options and ``[arm]``.
    """
    arm_cfg = scenario.config["arm"]
    anthropometric = body_mass is not None or height is not None or bool(sex)
    if urdf is None and arm_cfg["urdf"] and not anthropometric:
        urdf = Path(arm_cfg["urdf"])
        if not urdf.is_absolute() and scenario.base_dir is not None:
            urdf = scenario.base_dir / urdf
    if urdf is not None and not Path(urdf).is_file():
        raise ExoIlcInputError(f"--urdf: file not found: {str(urdf)!r}")
    sex = sex or arm_cfg["sex"] or None
    table = "de_leva" if sex else arm_cfg["table"]
    if table == "de_leva" and not sex:
        raise ExoIlcInputError("arm.sex: de Leva's table needs --sex male|female")
    params_arm = None
    if urdf is None:
        from exo_ilc.arm import arm_from_anthropometry

        body_mass = arm_cfg["body_mass"] if body_mass is None else body_mass
        params_arm = arm_from_anthropometry(
            body_mass,
            arm_cfg["height"] if height is None else height,
            sex=sex,
            table=table,
            joints=scenario.n_joints,
        )
    return urdf, params_arm, body_mass if urdf is None else None


def write_session(session_cls, store: SessionStore, wait: float, plan: SessionPlan, providers):
    """Write a planned session into ``store``'s folder under its lock, ``session.json`` last.

    Parameters
    ----------
    session_cls : type
        :class:`~exo_ilc.session.session.Session` (or a subclass) to return.
    store : SessionStore
        The folder, its ``.lock`` already created.
    wait : float
        Bounded wait for the lock (s).
    plan : SessionPlan
        From :func:`plan_session`.
    providers : mapping or callable or None
        Handed to the session's law.

    Returns
    -------
    Session
    """
    root = store.root
    ref = plan.reference
    with store.lock(wait):
        if store.meta_path.exists():
            raise ExoIlcInputError(f"{root}: a session already exists there")
        store.clean_temporaries()
        arm_dir = root / "arm"
        if plan.urdf is not None:
            urdf_file = copy_urdf(plan.urdf, arm_dir)
            arm_source = f"URDF {plan.urdf.name}"
        else:
            from exo_ilc.urdf import write_arm_urdf

            urdf_file = write_arm_urdf(plan.params_arm, arm_dir / "arm.urdf")
            arm_source = plan.params_arm.source
        from exo_ilc.dynamics.rigid_body import ArmModel

        model = ArmModel.load(urdf_file)
        n = plan.scenario.n_joints
        if model.nq != n:
            raise ExoIlcInputError(
                f"{plan.urdf or arm_source}: the scenario's arm has {n} joints, this one {model.nq}"
            )
        check_reference_limits(plan.ref_path, ref, model)
        ref_sha = sha256_hex(plan.ref_raw)
        ref_input = f"inputs/reference-{ref_sha[:16]}{plan.ref_path.suffix.lower()}"
        atomic_write_bytes(root / ref_input, plan.ref_raw)
        config_input = config_sha = None
        if plan.config_raw is not None:
            config_sha = sha256_hex(plan.config_raw)
            config_input = f"inputs/config-{config_sha[:16]}.toml"
            atomic_write_bytes(root / config_input, plan.config_raw)
        ref_bytes = reference_bytes(ref)
        atomic_write_bytes(store.reference_path, ref_bytes)
        effort = session_effort_limit(plan, model)
        meta = {
            "format": FORMAT,
            "created": utc_now(),
            "law": plan.law,
            "law_params": plan.params,
            "reference": {
                "input": ref_input,
                "original": plan.ref_path.name,
                "sha256": ref_sha,
                "columns": plan.columns,
                "resampled_dt": plan.dt,
                "samples": int(ref.t.size),
                "dt": ref.dt,
                "duration": ref.duration,
            },
            "config": config_input,
            "arm": {
                "urdf": "arm/arm.urdf",
                "source": arm_source,
                "sha256": sha256_hex(urdf_file.read_bytes()),
                "joints": list(model.joint_names),
            },
            "effort_limit": effort,
            "limits": asdict(plan.limits),
            "tolerance": plan.scenario.tolerance,
            "initial_feedforward": store.feedforward_name(0),
            "hashes": {"reference.csv": sha256_hex(ref_bytes)},
        }
        if config_input is not None:
            meta["hashes"][config_input] = config_sha
        session = session_cls.from_parts(store, meta, plan.limits, wait, providers, model)
        law_obj = session.law
        u0 = np.asarray(law_obj.initial(ref.t, ref.q, ref.qd, ref.qdd), float)
        tau0 = session.tau_ff(u0)
        bad = session.torque_violation(tau0)
        if bad:
            raise ExoIlcInputError(f"the first trial's feedforward is unsafe: {bad}")
        ff0 = feedforward_bytes(ref.t, u0, tau0)
        store.put(meta["initial_feedforward"], ff0)
        meta["hashes"][meta["initial_feedforward"]] = sha256_hex(ff0)
        atomic_write_bytes(
            store.meta_path, json.dumps(meta, indent=1, sort_keys=True).encode() + b"\n"
        )
        store.recover(meta, [])
    return session
