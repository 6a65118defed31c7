"""exo_ilc.io as a package: it stands below the layers that run and report."""

import subprocess
import sys

import pytest


@pytest.mark.slow
def test_io_does_not_import_the_upper_layers():
    """Importing exo_ilc.io (and the scene) loads no study and no session."""
    code = (
        "import sys, exo_ilc.io, exo_ilc.viz.scene; "
        "bad = [m for m in sys.modules if m.startswith(('exo_ilc.studies', 'exo_ilc.session'))]; "
        "print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
