"""Scenario keys refused in one line naming the file and the key as written in it."""

from __future__ import annotations

import pytest

from exo_ilc.config.scenario import load_scenario
from exo_ilc.errors import ExoIlcInputError

MYO = '[run]\nplants = ["musculoskeletal"]\n'


@pytest.mark.parametrize(
    "text, words",
    [
        (
            MYO + "[musculoskeletal]\ntone = { unknown_group = 0.1 }\n",
            "musculoskeletal.tone.unknown_group: unknown muscle group 'unknown_group'",
        ),
        (
            MYO + '[musculoskeletal]\nspasticity_gain = 0\nspasticity_groups = ["nope"]\n',
            "musculoskeletal.spasticity_groups: unknown muscle group 'nope'",
        ),
        (
            "[reference]\nq_final = []\n",
            "reference.q_final: an empty list; give one number per joint",
        ),
        (
            MYO + "[arm]\njoints = 7\n[reference]\nq_final = 0.1\n[feedback]\nkp = 1\nkv = 1\n",
            "run.plants: 'musculoskeletal' is MyoSuite's arm, whose joints are the paper's 3; "
            "this scenario's arm has 7",
        ),
    ],
)
def test_a_bad_key_names_the_file_and_the_key(tmp_path, text, words):
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    with pytest.raises(ExoIlcInputError) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: ") and words in str(err.value), err.value
    assert "\n" not in str(err.value)


def test_known_groups_and_all_are_accepted(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text(
        MYO + "[musculoskeletal]\ntone = { all = 0.01, elbow_flexors = 0.05 }\n"
        'spasticity_groups = ["elbow_flexors"]\n'
    )
    cfg = load_scenario(path).config["musculoskeletal"]
    assert cfg["tone"] == {"all": 0.01, "elbow_flexors": 0.05}
