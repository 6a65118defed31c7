"""Where a URDF's mesh files are: ``package://`` and relative paths resolved.

:func:`package_dirs` lists the folders a ``package://<package>/...`` path may live in (the
URDF's folder and its parents, ``ROS_PACKAGE_PATH``, ``AMENT_PREFIX_PATH``, installed
description packages such as example-robot-data); :func:`resolve_mesh` finds one mesh file.
Nothing here reads a mesh: :func:`exo_ilc.urdf.build_models` leaves out, with a
:class:`MissingMeshWarning`, the geometry whose file is not found.
"""

from __future__ import annotations

import importlib.metadata
import os
from pathlib import Path

__all__ = ["MissingMeshWarning", "package_dirs", "resolve_mesh"]


class MissingMeshWarning(UserWarning):
    """A URDF names a mesh file that cannot be found; its visual or collision is left out."""


def _installed_description_dirs() -> list[Path]:
    """Share folders of installed robot-description packages (example-robot-data)."""
    dirs = []
    try:  # example-robot-data >= 4 as a wheel: <site-packages>/cmeel.prefix/share
        dist = importlib.metadata.distribution("example-robot-data")
        dirs.append(Path(str(dist.locate_file("cmeel.prefix/share"))))
    except importlib.metadata.PackageNotFoundError:
        pass
    try:  # older example-robot-data, with its Python module (robots folder)
        from example_robot_data.path import EXAMPLE_ROBOT_DATA_MODEL_DIR  # type: ignore

        dirs.append(Path(EXAMPLE_ROBOT_DATA_MODEL_DIR).parent.parent)
    except ImportError:
        pass
    return dirs


def package_dirs(urdf_path: str | os.PathLike) -> tuple[Path, ...]:
    """The folders searched for the package of a ``package://<package>/<path>`` mesh.

    Parameters
    ----------
    urdf_path : path-like
        The URDF file.

    Returns
    -------
    tuple of Path
        In search order, existing folders only: the URDF's folder and each of its parents;
        the entries of ``ROS_PACKAGE_PATH`` (ROS 1; not crawled below their first level);
        ``<prefix>/share`` for each entry of ``AMENT_PREFIX_PATH`` (ROS 2); the share folder
        of installed description packages (example-robot-data:
        ``<site-packages>/cmeel.prefix/share``).
    """
    here = Path(urdf_path).resolve().parent
    dirs = [here, *here.parents]
    for var, suffix in (("ROS_PACKAGE_PATH", ""), ("AMENT_PREFIX_PATH", "share")):
        dirs += [Path(d) / suffix for d in os.environ.get(var, "").split(os.pathsep) if d]
    dirs += _installed_description_dirs()
    seen: dict[Path, None] = {}
    for d in dirs:
        if d.is_dir():
            seen.setdefault(d, None)
    return tuple(seen)


def resolve_mesh(
    filename: str, urdf_path: str | os.PathLike, dirs: tuple[Path, ...] | None = None
) -> Path | None:
    """The file a URDF's mesh ``filename`` names, or None when it cannot be found.

    Parameters
    ----------
    filename : str
        As written in ``<mesh filename=...>``: ``package://<package>/<path>``,
        ``file://<absolute path>``, an absolute path or a path relative to the URDF.
    urdf_path : path-like
        The URDF file.
    dirs : tuple of Path, optional
        Package folders; :func:`package_dirs` of ``urdf_path`` when omitted.

    Returns
    -------
    Path or None
        ``package://P/rest`` is ``D/P/rest`` for the first folder ``D`` of ``dirs`` that has
        it, or ``D/rest`` for a folder ``D`` named ``P`` (the package's own folder, e.g. a
        parent of the URDF). A relative path is tried from the URDF's folder, then from each
        of its parents. The path returned is normalised (no ``..``).
    """
    dirs = package_dirs(urdf_path) if dirs is None else dirs
    if filename.startswith("file://"):
        filename = filename[len("file://") :]
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://") :].partition("/")
        candidates = [d / package / rest for d in dirs]
        candidates += [d / rest for d in dirs if d.name == package]
    elif Path(filename).is_absolute():
        candidates = [Path(filename)]
    else:
        here = Path(urdf_path).resolve().parent
        candidates = [d / filename for d in (here, *here.parents)]
    found = next((c for c in candidates if c.is_file()), None)
    return None if found is None else Path(os.path.normpath(found))
