"""The curated top-level API (``import exo_ilc``) and the one version number."""

import importlib
import subprocess
import sys
import tomllib
from pathlib import Path

import exo_ilc

REPO = Path(__file__).resolve().parents[1]


def test_import_exo_ilc_stays_cheap():
    code = (
        "import sys, exo_ilc; "
        "print([m for m in ('numpy', 'pinocchio', 'scipy', 'matplotlib') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_every_curated_name_is_its_home_modules_object():
    for name in exo_ilc.__all__:
        if name == "__version__":
            continue
        value = getattr(exo_ilc, name)
        home = importlib.import_module(exo_ilc._HOME[name])
        assert value is getattr(home, name), name
    assert set(exo_ilc.__all__) <= set(dir(exo_ilc))


def test_unknown_name_is_an_attribute_error():
    try:
        exo_ilc.no_such_thing  # noqa: B018
    except AttributeError as exc:
        assert "no_such_thing" in str(exc)
    else:
        raise AssertionError("no AttributeError")


def test_the_version_is_written_once():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    attr = project["tool"]["setuptools"]["dynamic"]["version"]["attr"]
    module, name = attr.rsplit(".", 1)
    assert getattr(importlib.import_module(module), name) == exo_ilc.__version__
    assert f"## [{exo_ilc.__version__}]" in (REPO / "CHANGELOG.md").read_text()


def test_a_notebook_session_through_the_top_level_api():
    """A short learning run written only with ``exo_ilc.`` names."""
    import numpy as np

    scenario = exo_ilc.load_scenario()
    ref = exo_ilc.Reference.quintic([0.5, 0.3, 0.2], 1.0, 1e-3)
    fb = scenario.feedback()
    ctx = exo_ilc.LawContext(fb, ref.dt, len(ref.t))
    law, fb = exo_ilc.make_law("pd_type", ctx)
    plant = exo_ilc.LinearizedPlant(3, scenario.disturbance())
    run = exo_ilc.run_learning(plant, law, fb, ref, 3)
    err = run.records["max_abs_error"].max(axis=1)
    assert run.iterations == 3 and err[-1] < err[0]
    arm = exo_ilc.ArmModel.load(exo_ilc.default_urdf())
    rod = exo_ilc.RodriguesModel.from_urdf(exo_ilc.default_urdf())
    q = np.array([0.3, 0.5, 0.8])
    np.testing.assert_allclose(
        exo_ilc.mass_matrix(arm, arm.workspace(), q), rod.mass_matrix(q), rtol=1e-9, atol=1e-12
    )
