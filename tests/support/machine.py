"""Tools a test needs from the machine: skipped with a hint here, a failure in CI.

In CI (``CI=true``) nothing may skip silently: a missing tool fails the test with its name.
"""

from __future__ import annotations

import os
import shutil

import pytest

CI = os.environ.get("CI") == "true"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
NODE = shutil.which("node") or shutil.which("nodejs")


def need(name: str, found, hint: str):
    """``found`` when it is there; else skip with ``hint``, or fail in CI naming ``name``.

    Parameters
    ----------
    name : str
        The tool, e.g. ``"chromium"``.
    found : object
        What was found (a path, True), or None / False.
    hint : str
        How to get it, e.g. ``"apt-get install chromium"``.
    """
    if found:
        return found
    if CI:
        pytest.fail(f"CI must have {name} ({hint}); it is missing", pytrace=False)
    pytest.skip(f"no {name}: {hint}")
