"""The trajectories file of a run (:data:`TRAJECTORIES`).

Written by the paper job and read by the playback; defined here so that neither side imports
the other.
"""

from __future__ import annotations

import io
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io.atomic import atomic_write_bytes

__all__ = [
    "TRAJECTORIES",
    "PlantTrajectories",
    "Trajectories",
    "write_trajectories",
    "read_trajectories",
]

#: File (in a run folder) with the joint trajectories of the kept iterations.
TRAJECTORIES = "trajectories.npz"


@dataclass(frozen=True)
class PlantTrajectories:
    """The kept iterations of one plant's run, as stored in :data:`TRAJECTORIES`.

    Attributes
    ----------
    iterations : (K,) int array
        The kept iterations (1-based), ascending.
    q : (K, N, n) array
        Joint positions (rad) of each kept iteration.
    urdf : Path or None
        The arm the plant simulated (absolute once read back), or None when not recorded.
    """

    iterations: np.ndarray
    q: np.ndarray
    urdf: Path | None = None


@dataclass(frozen=True)
class Trajectories:
    """Contents of a trajectories file.

    Attributes
    ----------
    t : (N,) array
        Time grid (s).
    q_ref : (N, n) array
        Reference q_d (rad).
    plants : dict of str to PlantTrajectories
        Per plant name ("nonlinear", "linearized").
    joint_names : tuple of str
    """

    t: np.ndarray
    q_ref: np.ndarray
    plants: dict
    joint_names: tuple = ()


def _stored_path(path: str | os.PathLike, run_dir: Path) -> str:
    """``path`` relative to ``run_dir`` when inside it (the run folder can move), else absolute."""
    target = Path(os.path.abspath(path))
    base = Path(os.path.abspath(run_dir))
    try:
        return target.relative_to(base).as_posix()
    except ValueError:
        return str(target)


def write_trajectories(run_dir: str | os.PathLike, data: Trajectories) -> Path:
    """Write ``run_dir/trajectories.npz`` atomically (compressed NumPy archive, no pickles).

    Parameters
    ----------
    run_dir : path-like
        The run folder.
    data : Trajectories
        What to store. A URDF inside ``run_dir`` is stored relative to it, any other
        absolute, so the file stays valid when the run folder is moved with its own URDFs and
        when the arm came from a URDF elsewhere (``[arm] urdf = FILE``).

    Returns
    -------
    Path
        The file written.

    Notes
    -----
    Layout: ``t`` (N,), ``q_ref`` (N, n), ``joint_names`` (n,) strings, and per plant P
    ``P_iterations`` (K,) int, ``P_q`` (K, N, n), ``P_urdf`` (a 0-d string, absent when
    unknown).

    Examples
    --------
    >>> import tempfile
    >>> run = Path(tempfile.mkdtemp())
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> q = np.zeros((1, 11, 3))
    >>> data = Trajectories(t, q[0], {"linearized": PlantTrajectories(np.array([1]), q)})
    >>> write_trajectories(run, data).name
    'trajectories.npz'
    >>> sorted(read_trajectories(run).plants)
    ['linearized']
    """
    run_dir = Path(run_dir)
    arrays: dict[str, np.ndarray] = {"t": np.asarray(data.t), "q_ref": np.asarray(data.q_ref)}
    if data.joint_names:
        arrays["joint_names"] = np.array(list(data.joint_names))
    for plant, traj in data.plants.items():
        arrays[f"{plant}_iterations"] = np.asarray(traj.iterations, dtype=int)
        arrays[f"{plant}_q"] = np.asarray(traj.q, dtype=float)
        if traj.urdf is not None:
            arrays[f"{plant}_urdf"] = np.array(_stored_path(traj.urdf, run_dir))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(run_dir / TRAJECTORIES, buf.getvalue())


def read_trajectories(run_dir: str | os.PathLike, order: Sequence[str] = ()) -> Trajectories:
    """Read ``run_dir/trajectories.npz`` written by :func:`write_trajectories`.

    Parameters
    ----------
    run_dir : path-like
        A run folder (``exo-ilc paper --out``).
    order : sequence of str
        Plant names: the file's plants named here come first, in this order, any other after
        them by name (playback passes :data:`exo_ilc.sim.plants.PLAYBACK_ORDER`).

    Returns
    -------
    Trajectories
        URDF paths resolved (relative ones from ``run_dir``), plants in ``order``.

    Raises
    ------
    ExoIlcInputError
        No such file, a file that is not a readable archive, or one without trajectories.
    """
    run_dir = Path(run_dir)
    path = run_dir / TRAJECTORIES
    if not path.is_file():
        raise ExoIlcInputError(f"{run_dir}: no {TRAJECTORIES} (run `exo-ilc paper` first)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ExoIlcInputError(f"{path}: not a readable trajectories file: {exc}") from None
    plants = {}
    # every plant the file holds, whatever its name (the plants are registered in exo_ilc.sim)
    named = [k.removesuffix("_iterations") for k in arrays if k.endswith("_iterations")]
    order = tuple(order)
    ranked = sorted(named, key=lambda p: (p not in order, order.index(p) if p in order else 0, p))
    for plant in ranked:
        if f"{plant}_q" not in arrays:
            continue
        urdf = arrays.get(f"{plant}_urdf")
        plants[plant] = PlantTrajectories(
            arrays[f"{plant}_iterations"].astype(int),
            arrays[f"{plant}_q"],
            None if urdf is None else run_dir / str(urdf),  # an absolute path stays absolute
        )
    if not plants or "t" not in arrays or "q_ref" not in arrays:
        raise ExoIlcInputError(f"{path}: holds no trajectories")
    names = tuple(str(x) for x in arrays.get("joint_names", ()))
    return Trajectories(arrays["t"], arrays["q_ref"], plants, names)
