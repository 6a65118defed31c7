"""exo_ilc.session.create: a new session refuses an oversized reference at once, writing nothing."""

from __future__ import annotations

import subprocess
import time

import pytest

from tests.support.robots import four_joint_urdf
from tests.support.sessions import EXO_ILC, env, write_reference


@pytest.mark.parametrize("dt", ["1e-9", "1e-7"])
@pytest.mark.slow
def test_new_with_a_tiny_dt_refuses_at_once_and_writes_nothing(tmp_path, dt):
    ref = tmp_path / "ref.csv"
    write_reference(ref, duration=4.0)
    start = time.perf_counter()
    p = subprocess.run(
        [EXO_ILC, "session", "new", str(tmp_path / "S"), "--reference", str(ref), "--dt", dt],
        capture_output=True,
        text=True,
        env=env(),
        timeout=60,
    )
    assert p.returncode == 2, p.stderr
    assert p.stderr.splitlines() == [
        f"exo-ilc: error: --dt: T = 4 s at dt = {float(dt):g} s: {4 / float(dt) + 1:.4g} "
        "samples, over the limit of 1e+06 (a longer sample time or a shorter motion)"
    ]
    assert time.perf_counter() - start < 30  # the interpreter's start-up, no allocation
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ref.csv"]


@pytest.mark.slow
def test_new_accepts_a_reference_as_a_spreadsheet_writes_it(tmp_path):
    ref = tmp_path / "ref.csv"
    write_reference(ref, duration=0.5)
    raw = ref.read_bytes().split(b"\n", 1)[1]  # no header line
    ref.write_bytes(b"\xef\xbb\xbf" + raw.replace(b"\n", b"\r\n") + b"\r\n# exported\r\n")
    p = subprocess.run(
        [
            EXO_ILC,
            "session",
            "new",
            str(tmp_path / "S"),
            "--reference",
            str(ref),
            "--law",
            "pd_type",
        ],
        capture_output=True,
        text=True,
        env=env(),
    )
    assert p.returncode == 0, p.stderr
    assert "reference 501 samples" in p.stdout


@pytest.mark.slow
def test_new_in_a_symbolic_link_is_refused_naming_it(tmp_path):
    ref = tmp_path / "ref.csv"
    write_reference(ref, duration=0.5)
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    p = subprocess.run(
        [EXO_ILC, "session", "new", str(tmp_path / "link"), "--reference", str(ref)],
        capture_output=True,
        text=True,
        env=env(),
    )
    assert p.returncode == 2 and "a symbolic link; give the folder it points to" in p.stderr
    assert list((tmp_path / "real").iterdir()) == []


def _four_joint_plan(tmp_path, reference_header: str):
    """plan_session for a four-joint URDF and a config written for it."""
    import numpy as np

    from exo_ilc.io import csv_bytes
    from exo_ilc.session.create import plan_session

    urdf = four_joint_urdf(tmp_path)
    (tmp_path / "s.toml").write_text(
        "[reference]\nq_final = [0.5, 0.4, 0.6, 0.2]\n[feedback]\nkp = 10.0\nkv = 6.0\n"
    )
    t = np.linspace(0.0, 0.5, 251)
    q = np.outer(np.sin(np.pi * t) ** 2, [0.5, 0.4, 0.6, 0.2])
    columns = ["t", *reference_header.split(",")]
    data = np.column_stack([t, q[:, : len(columns) - 1]])
    (tmp_path / "ref.csv").write_bytes(csv_bytes(columns, data))
    plan = plan_session(tmp_path / "S", tmp_path / "ref.csv", config=tmp_path / "s.toml", urdf=urdf)
    return plan, q


def test_a_session_of_a_four_joint_arm_reads_its_reference_by_joint_name(tmp_path):
    import numpy as np

    header = "q_shoulder_abduction,q_shoulder_flexion,q_elbow_flexion,q_wrist_radial_deviation"
    plan, q = _four_joint_plan(tmp_path, header)
    assert plan.scenario.n_joints == 4 and plan.reference.n == 4
    assert plan.scenario.joint_names[-1] == "wrist_radial_deviation"
    np.testing.assert_array_equal(plan.reference.q, q)
    assert not (tmp_path / "S").exists()  # planning writes nothing


def test_a_session_reference_missing_a_joint_is_one_line(tmp_path):
    from exo_ilc.errors import ExoIlcInputError

    with pytest.raises(ExoIlcInputError, match=r"ref.csv: line 1: missing column 'q4' \(or 'q_wri"):
        _four_joint_plan(tmp_path, "q1,q2,q3")


def test_effort_limits_scale_with_body_mass_unless_given(tmp_path):
    import json

    from exo_ilc.session.session import Session
    from tests.support.sessions import write_reference

    ref = tmp_path / "ref.csv"
    write_reference(ref)
    Session.create(tmp_path / "A", ref, body_mass=80.0, height=1.8)
    limits = json.loads((tmp_path / "A" / "session.json").read_text())["effort_limit"]
    assert limits == pytest.approx([40.0 * 1.6, 40.0 * 1.6, 30.0 * 1.6])  # 80 kg / 50 kg
    cfg = tmp_path / "c.toml"
    cfg.write_text("[nonlinear]\neffort_limit = [20.0, 21.0, 22.0]\n")
    Session.create(tmp_path / "B", ref, config=cfg, body_mass=80.0, height=1.8)
    limits = json.loads((tmp_path / "B" / "session.json").read_text())["effort_limit"]
    assert limits == [20.0, 21.0, 22.0]  # the patient's own
