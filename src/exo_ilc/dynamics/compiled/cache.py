"""The source stamp that keeps numba's disk cache of the compiled kernels honest.

numba keys a cached kernel on its own bytecode and the modification time of its own file;
a kernel that inlines (or links) kernels from *another* file is not recompiled when that
file changes, and a stale machine code would run. Every cached entry point of the package
therefore closes over :data:`STAMP`, a hash of the sources of every module of the package:
the closure's contents are part of numba's cache key, so a change to any of them
recompiles every kernel at the next call (cached again afterwards).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = ["STAMP", "source_stamp"]

#: The modules whose numba code the cached kernels compile in.
_SOURCES = ("packing.py", "joint_space.py", "generic.py", "serial3r.py", "trial.py")


def source_stamp(names=_SOURCES) -> str:
    """A hash of the sources of the package's modules ``names`` (missing files count empty).

    Parameters
    ----------
    names : sequence of str
        File names beside this module.
    """
    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in names:
        h.update(name.encode())
        try:
            h.update((here / name).read_bytes())
        except OSError:  # e.g. a zipped install: the kernels then recompile per version
            pass
    return h.hexdigest()


#: The hash of every module of the package whose numba code a cached kernel compiles in.
STAMP = source_stamp()
