"""The files under examples/ that the README's commands use: they load, and they are found
from wherever a command runs (relative names resolve from the scenario file's folder)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest

from exo_ilc.config.scenario import load_scenario
from tests.support.cli import run_cli

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("name", ["my_scenario.toml", "lab.toml", "arm7.toml"])
def test_every_example_scenario_loads_with_its_reference(name):
    arm = {"urdf": str(EXAMPLES / "lab_arm.urdf")} if name == "lab.toml" else None
    scenario = load_scenario(EXAMPLES / name, arm)
    assert scenario.reference().n == scenario.n_joints


def test_compare_finds_the_scenarios_reference_file_from_another_folder(
    capsys, tmp_path, monkeypatch
):
    (tmp_path / "cfg").mkdir()
    rows = "".join(f"{k / 10},{k / 100},{k / 100},{k / 100}\n" for k in range(11))
    (tmp_path / "cfg" / "r.csv").write_text("t,q1,q2,q3\n" + rows)
    (tmp_path / "cfg" / "s.toml").write_text('[reference]\ntype = "file"\nfile = "r.csv"\n')
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    proc = run_cli(
        capsys, "compare", "--config", "../cfg/s.toml", "--out", "o", "--laws", "pd_type",
        "--scenarios", "nominal", "--iterations", "2", "--workers", "1", "--no-progress",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = list(
        csv.DictReader(io.StringIO((tmp_path / "elsewhere" / "o" / "compare.csv").read_text()))
    )
    assert [r["law"] for r in rows] == ["pd_type"]
