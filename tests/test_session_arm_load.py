"""A session's arm on the add path: its checked copy built by Pinocchio alone, no meshes."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.session.session import Session
from tests.support.sessions import env, make_session, synthetic_trial

_PROBE = """
import json, sys
from exo_ilc.session.session import Session
s = Session.open(sys.argv[1])
s.add(sys.argv[2])
print(json.dumps(sorted(m for m in ("yourdfpy", "trimesh") if m in sys.modules)))
"""


def _same_model(a, b) -> bool:
    if a.njoints != b.njoints or list(a.names) != list(b.names):
        return False
    return all(
        np.array_equal(a.inertias[j].toDynamicParameters(), b.inertias[j].toDynamicParameters())
        and np.array_equal(a.jointPlacements[j].homogeneous, b.jointPlacements[j].homogeneous)
        for j in range(a.njoints)
    )


def test_the_session_arm_is_the_model_of_its_urdf_built_by_pinocchio_itself(tmp_path):
    s = make_session(tmp_path / "S")
    urdf = s.store.path(s.meta["arm"]["urdf"])
    arm = Session.open(s.root).model
    independent = pin.buildModelFromUrdf(str(urdf))
    assert _same_model(arm.model, independent)
    assert np.array_equal(np.asarray(arm.model.gravity.linear), [0.0, 0.0, -9.81])
    assert arm.visual_model.ngeoms == 0  # no mesh read: playback loads its own


def test_adding_a_trial_imports_neither_yourdfpy_nor_trimesh(tmp_path):
    s = make_session(tmp_path / "S", law="norm_optimal")
    trial = synthetic_trial(s, tmp_path / "trial.csv")
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, str(s.root), str(trial)],
        capture_output=True,
        text=True,
        env=env(),
        timeout=300,
        check=True,
    )
    assert json.loads(out.stdout.splitlines()[-1]) == []
    assert len(Session.open(s.root).records()) == 1


def test_a_changed_session_urdf_is_refused_before_it_is_built(tmp_path):
    s = make_session(tmp_path / "S")
    urdf = s.store.path(s.meta["arm"]["urdf"])
    urdf.write_text(urdf.read_text().replace('value="', 'value="1', 1))
    with pytest.raises(ExoIlcInputError, match="does not match the sha256"):
        _ = Session.open(s.root).model
