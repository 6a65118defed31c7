"""Each trial's movement measures: in its record, in ``status`` (table and ``--json``), on the
therapist's page and in the report; a record older than them shows ``-`` or is measured on read."""

from __future__ import annotations

import json

import numpy as np
import pytest

from exo_ilc.cli import main
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.report.movement import trial_measures
from exo_ilc.session.report import page_data, write_report
from tests.support.sessions import Q_FINAL, base_session, session_copy, stored_positions

KEYS = {"range_of_motion", "peak_joint_speed", "peak_speed", "sparc", "ldlj", "ldlj_amplitude"}


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return base_session(tmp_path_factory, "movement", ("t1.csv", "t2.csv"))


@pytest.fixture
def session(base, tmp_path):
    return session_copy(base, tmp_path)


def _same(got: dict, want: dict) -> None:
    assert set(got) == KEYS == set(want)
    for key in KEYS:
        assert got[key] == pytest.approx(want[key], rel=1e-9, abs=1e-12), key


def test_a_record_carries_the_measures_of_its_stored_trial(session):
    for record in session.records():
        t, q = stored_positions(session.root, record, 3)
        _same(record["movement"], trial_measures(t, q))
        # the reach to Q_FINAL with an error of 1e-2 rad: the range of motion is the reach's
        assert record["movement"]["range_of_motion"] == pytest.approx(Q_FINAL, abs=0.03)
        assert record["movement"]["sparc"] < 0 and record["movement"]["ldlj"] < 0


def test_status_json_lists_the_measures_per_trial_and_joint(session, capsys):
    assert main(["session", "status", str(session.root), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    records = session.records()
    assert len(doc["trials"]) == 2
    for row, record in zip(doc["trials"], records, strict=True):
        assert len(row["movement"]["range_of_motion"]) == 3
        assert len(row["movement"]["peak_joint_speed"]) == 3
        t, q = stored_positions(session.root, record, 3)
        _same(row["movement"], trial_measures(t, q))


def _movement_rows(table: str) -> list[list[str]]:
    lines = table.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("| trial | ROM"))
    rows = []
    for ln in lines[start:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip("|").split("|")])
    return rows


def test_the_status_table_shows_range_speed_and_smoothness(session):
    rows = _movement_rows(session.status().table())
    assert rows[0] == [
        "trial", "ROM q1", "ROM q2", "ROM q3 (deg)", "peak speed (rad/s)", "SPARC", "LDLJ",
    ]  # fmt: skip
    for row, record in zip(rows[2:], session.records(), strict=True):
        m = record["movement"]
        assert [float(x) for x in row[1:4]] == pytest.approx(
            np.rad2deg(m["range_of_motion"]), rel=5e-3
        )
        assert float(row[4]) == pytest.approx(m["peak_speed"], rel=5e-3)
        assert float(row[5]) == pytest.approx(m["sparc"], abs=1e-3)
        assert float(row[6]) == pytest.approx(m["ldlj"], abs=1e-3)


def _drop_movement(session, k: int) -> dict:
    path = session.root / "records" / f"{k:06d}.json"
    record = json.loads(path.read_text())
    movement = record.pop("movement")
    path.write_text(json.dumps(record))
    return movement


def test_a_record_older_than_the_measures_shows_a_dash_and_the_page_measures_it(session):
    movement = _drop_movement(session, 1)
    status = session.status()
    assert status.trials[0].movement is None and status.to_json()["trials"][0]["movement"] is None
    assert _movement_rows(status.table())[2] == ["1", *["-"] * 6]
    _same(page_data(session)["trials"][0]["movement"], movement)  # measured from the trial
    _same(session.movement(session.records()[0]), movement)


@pytest.mark.parametrize(
    "change, words",
    [
        ({"sparc": "smooth"}, "key 'movement.sparc' must be a finite number or null"),
        ({"range_of_motion": [0.1, 0.2]}, "key 'range_of_motion' must be a list of 3"),
        ({"peak_speed": None}, "key 'peak_speed' must be a finite number"),
    ],
)
def test_a_damaged_movement_is_refused_naming_file_and_key(session, change, words):
    path = session.root / "records" / "000002.json"
    record = json.loads(path.read_text())
    record["movement"].update(change)
    path.write_text(json.dumps(record))
    with pytest.raises(ExoIlcInputError) as err:
        session.status()
    assert str(path) in str(err.value) and words in str(err.value), err.value


def test_the_page_and_the_report_carry_the_measures(session, tmp_path):
    data = page_data(session)
    for row, record in zip(data["trials"], session.records(), strict=True):
        _same(row["movement"], record["movement"])
    text = write_report(session.root, tmp_path / "report.html").read_text()
    inline = json.loads(text.split("var EXO_DATA = ", 1)[1].split(";\n", 1)[0])
    assert [t["movement"] for t in inline["trials"]] == [t["movement"] for t in data["trials"]]
    assert '<table id="movement">' in text and "Movement per trial" in text
    assert "movementTable(data);" in text  # the script that fills it is inlined


@pytest.mark.browser
def test_the_report_shows_the_movement_table_in_degrees(session, tmp_path):
    from tests.support.browser import chromium
    from tests.support.machine import CHROMIUM, need

    need("chromium", CHROMIUM, "apt-get install chromium")
    path = write_report(session.root, tmp_path / "report.html")
    dom = chromium(path, 5000, "--dump-dom").stdout
    body = dom.split('<table id="movement">', 1)[1].split("</table>", 1)[0]
    assert "range q3 (deg)" in body and "peak speed (deg/s)" in body and "SPARC" in body
    rows = body.split("<tbody>", 1)[1].split("</tr>")[:-1]
    assert len(rows) == 2
    m = session.records()[0]["movement"]
    cells = [c.split("</td>")[0] for c in rows[0].split("<td>")[1:]]
    assert float(cells[1]) == pytest.approx(np.rad2deg(m["range_of_motion"][0]), rel=5e-3)
    assert float(cells[-2]) == pytest.approx(m["sparc"], rel=5e-3)
