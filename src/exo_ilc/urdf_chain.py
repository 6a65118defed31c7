"""The checks of a URDF's kinematic tree that exo-ilc's arm needs (:mod:`exo_ilc.urdf`).

A serial chain (a ``tip`` link welds the branches off it), movable joints with sound
``<limit>`` values, and every joint moving some mass: each refusal is one line naming the
file and the link or joint. The tree is walked without recursion (thousands of fixed links
are fine).
"""

from __future__ import annotations

import numpy as np

from exo_ilc.errors import ExoIlcInputError, UnsupportedChainError

__all__ = [
    "check_inertia_moves",
    "check_limits",
    "check_serial",
    "velocity_joint",
    "weld_off_chain",
]


def weld_off_chain(root, tip: str, where: str) -> list[str]:
    """Make fixed every movable joint that is not on the way from the root to ``tip``.

    Parameters
    ----------
    root : lxml element
        The URDF's ``<robot>``, changed in place.
    tip : str
        The link the chain ends at.
    where : str
        The file, for messages.

    Returns
    -------
    list of str
        The joints made fixed.
    """
    joints = root.findall("joint")
    if tip not in {link.get("name") for link in root.findall("link")}:
        raise ExoIlcInputError(f"{where}: tip link {tip!r} does not exist")
    parent_joint = {j.find("child").get("link"): j for j in joints}
    on_chain, link = set(), tip
    while link in parent_joint:
        on_chain.add(parent_joint[link].get("name"))
        link = parent_joint[link].find("parent").get("link")
    welded = []
    for joint in joints:
        if joint.get("name") not in on_chain and joint.get("type") != "fixed":
            joint.set("type", "fixed")
            for mimic in joint.findall("mimic"):
                joint.remove(mimic)
            welded.append(joint.get("name"))
    for joint in joints:  # a joint that mimics a welded one
        for mimic in joint.findall("mimic"):
            if mimic.get("joint") in welded:
                joint.remove(mimic)
    return welded


def check_serial(root, where: str) -> None:
    """Refuse a tree in which two branches lead to movable joints, naming the link.

    Parameters
    ----------
    root : lxml element
        The URDF's ``<robot>``.
    where : str
        The file, for messages.
    """
    below: dict[str, list] = {}
    for joint in root.findall("joint"):
        below.setdefault(joint.find("parent").get("link"), []).append(joint)

    moving: dict[str, bool] = {}  # link -> a movable joint below it (no recursion: long chains)
    for top in below:
        stack, entered = [(top, False)], set()
        while stack:
            link, ready = stack.pop()
            if link in moving:
                continue
            kids = below.get(link, [])
            if ready:
                moving[link] = any(
                    j.get("type") != "fixed" or moving.get(j.find("child").get("link"), False)
                    for j in kids
                )
            elif link not in entered:
                entered.add(link)
                stack.append((link, True))
                stack.extend((j.find("child").get("link"), False) for j in kids)

    def moves(joint) -> bool:
        child = joint.find("child").get("link")
        return joint.get("type") != "fixed" or moving.get(child, False)

    for link, joints in below.items():
        leading = [j.get("name") for j in joints if moves(j)]
        if len(leading) > 1:
            raise UnsupportedChainError(
                f"{where}: the tree branches at link {link!r}: joints {leading[0]!r} and "
                f"{leading[1]!r} both lead to movable joints; exo-ilc needs a serial chain "
                "(choose a tip link to keep one branch)"
            )


def check_limits(root, where: str) -> None:
    """Refuse a movable joint whose ``<limit>`` is inverted or not positive, naming it.

    Parameters
    ----------
    root : lxml element
        The URDF's ``<robot>`` (joints welded already: a welded joint's limits are unused).
    where : str
        The file, for messages.
    """
    for joint in root.findall("joint"):
        limit = joint.find("limit")
        if joint.get("type") in (None, "fixed") or limit is None:
            continue
        name = f"{where}: joint {joint.get('name')!r}: <limit>"
        for key in ("effort", "velocity"):
            if limit.get(key) is not None and not float(limit.get(key)) > 0:
                raise ExoIlcInputError(f"{name} {key} must be > 0, got {limit.get(key)}")
        lo, hi = limit.get("lower"), limit.get("upper")
        if joint.get("type") != "continuous" and lo is not None and hi is not None:
            if not float(lo) < float(hi):
                raise ExoIlcInputError(f"{name} lower {lo} must be below upper {hi}")


def check_inertia_moves(model, where: str) -> None:
    """Refuse a joint that moves no mass (a singular mass matrix), naming it.

    The diagonal of the mass matrix at the neutral posture and at two postures drawn within
    the limits (fixed seed): an entry that is zero (relative to the largest) is a joint
    whose links after it carry no mass or no inertia about its axis.

    Parameters
    ----------
    model : pinocchio.Model
    where : str
        The file, for messages.
    """
    import pinocchio as pin

    if model.nv == 0:
        return
    data = model.createData()
    lo = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -1.0)
    hi = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, 1.0)
    rng = np.random.default_rng(0)
    for q in (pin.neutral(model), *(rng.uniform(np.minimum(lo, hi), np.maximum(lo, hi))
                                    for _ in range(2))):  # fmt: skip
        if model.nq != model.nv:  # continuous joints: no limits to sample in
            q = pin.neutral(model)
        diag = np.diag(pin.crba(model, data, q))
        scale = max(float(np.max(np.abs(diag))), 1e-300)
        weak = np.flatnonzero(~(diag > 1e-12 * scale))
        if weak.size:
            raise ExoIlcInputError(
                f"{where}: joint {velocity_joint(model, int(weak[0]))!r} moves no mass: "
                "the links after it have no mass or inertia about its axis (give the last "
                "links an <inertial>); its acceleration would be undefined"
            )


def velocity_joint(model, v: int) -> str:
    """The name of the joint that velocity index ``v`` belongs to.

    Parameters
    ----------
    model : pinocchio.Model
    v : int
    """
    for j in range(1, model.njoints):
        if model.idx_vs[j] <= v < model.idx_vs[j] + model.nvs[j]:
            return str(model.names[j])
    return str(v)
