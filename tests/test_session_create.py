"""exo_ilc.session.create: a new session refuses an oversized reference at once, writing nothing."""

from __future__ import annotations

import subprocess
import time

import pytest

from tests.test_session import EXO_ILC, env, write_reference


@pytest.mark.parametrize("dt", ["1e-9", "1e-7"])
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
