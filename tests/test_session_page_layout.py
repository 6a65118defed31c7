"""The therapist's page in a real browser: a therapist's units, labels clear of the data.

Angles and errors in degrees, torques in N m and as % of each joint's limit (no rad or
rad/s^2 on the page), the robot share explained in one line, a column per joint, and no
legend entry or line label over a chart's plot area or over another label.
"""

from __future__ import annotations

import json
import math

import pytest

from exo_ilc.session.report import page_data, write_report
from tests.support.browser import Browser
from tests.support.machine import CHROMIUM, need
from tests.support.robots import SEVEN_JOINT_CONFIG
from tests.support.serving import until
from tests.support.sessions import two_trial_session

#: Every test here measures the page in a headless Chromium.
pytestmark = pytest.mark.browser

#: Boxes (client rectangles) of every chart's plot area, legend entries and line labels.
BOXES = """
JSON.stringify(Array.from(document.querySelectorAll('.chart svg')).map(function (svg) {
  function box(e) { var r = e.getBoundingClientRect();
    return [r.left, r.top, r.right, r.bottom, e.textContent]; }
  return {plot: box(svg.querySelector('rect.plot')),
          labels: Array.from(svg.querySelectorAll('text.legend, text.hlabel')).map(box)};
}))
"""


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    return two_trial_session(tmp_path_factory.mktemp("report"))


def _overlap(a, b) -> bool:
    return a[0] < b[2] - 0.5 and b[0] < a[2] - 0.5 and a[1] < b[3] - 0.5 and b[1] < a[3] - 0.5


@pytest.fixture(scope="module")
def page(session, tmp_path_factory):  # noqa: F811 - the fixture imported above
    chromium = need("chromium", CHROMIUM, "apt-get install chromium")
    work = tmp_path_factory.mktemp("page")
    path = write_report(session.root, work / "report.html")
    browser = Browser(chromium, work / "profile")
    try:
        browser.call("Page.enable")
        browser.call("Page.navigate", url=path.as_uri())
        assert until(lambda: browser.js("document.querySelectorAll('.chart').length") > 5, 30)
        yield browser
    finally:
        browser.close()


def test_the_page_speaks_degrees_newton_metres_and_percent_of_limit(session, page):  # noqa: F811
    text = page.js("document.body.innerText")
    assert "rad" not in text.replace("radial", ""), [
        line for line in text.splitlines() if "rad" in line
    ]
    heads = page.js("Array.from(document.querySelectorAll('#trials th')).map(x => x.textContent)")
    joints = page_data(session)["joints"]
    assert heads[2 : 2 + len(joints)] == [f"max |e| {q} (deg)" for q in joints]
    assert "peak torque (% of limit)" in heads and "robot share (%)" in heads
    cells = page.js(
        "Array.from(document.querySelectorAll('#trials tbody tr:first-child td'))"
        ".map(x => x.textContent)"
    )
    first = page_data(session)["trials"][0]
    assert float(cells[2]) == pytest.approx(math.degrees(first["max_abs_error"][0]), rel=5e-3)
    assert cells[2 + len(joints) + 1] == "100"  # robot share of a trial without a patient
    assert "Robot share: how much of the work" in text
    assert "tolerance 0.0573 deg" in text


def test_legends_and_line_labels_stay_off_the_data_and_each_other(page):
    charts = json.loads(page.js(BOXES))
    assert len(charts) >= 8
    for chart in charts:
        for i, label in enumerate(chart["labels"]):
            assert not _overlap(label, chart["plot"]), (label, chart["plot"])
            for other in chart["labels"][:i]:
                assert not _overlap(label, other), (label, other)


def test_a_seven_joint_session_has_a_column_and_a_chart_per_joint_by_its_names(tmp_path):
    """The 7-joint arm: seven error columns, each chart named by the arm's own joint names,
    and still no label over the data."""
    import numpy as np

    from exo_ilc.config.scenario import load_scenario
    from exo_ilc.io import csv_bytes
    from exo_ilc.session.session import Session
    from exo_ilc.sim.setup import build_arms, build_plant

    chromium = need("chromium", CHROMIUM, "apt-get install chromium")
    (tmp_path / "arm7.toml").write_text(SEVEN_JOINT_CONFIG)
    scenario = load_scenario(tmp_path / "arm7.toml")
    ref = scenario.reference()
    (tmp_path / "ref.csv").write_bytes(csv_bytes(["t", *(f"q{j + 1}" for j in range(7))],
                                                 np.column_stack([ref.t, ref.q])))  # fmt: skip
    s = Session.create(tmp_path / "S", tmp_path / "ref.csv", config=tmp_path / "arm7.toml")
    res = build_plant(scenario, "nonlinear", build_arms(scenario)).run_trial(
        s.next_feedforward().u_ff, s.reference, scenario.feedback()
    )
    d = res.data
    cols = ["t", *(f"{p}{j + 1}" for p in ("q", "qd", "qdd", "tau") for j in range(7))]
    path = tmp_path / "trial_1.csv"
    path.write_bytes(csv_bytes(cols, np.column_stack([d.t, d.q, d.qd, d.qdd, res.torque])))
    s.add(path)
    report = write_report(s.root, tmp_path / "report.html")
    browser = Browser(chromium, tmp_path / "profile")
    try:
        browser.call("Page.enable")
        browser.call("Page.navigate", url=report.as_uri())
        assert until(lambda: browser.js("document.querySelectorAll('.chart').length") > 10, 30)
        heads = browser.js(
            "Array.from(document.querySelectorAll('#trials th')).map(x => x.textContent)"
        )
        assert heads[2:9] == [f"max |e| q{j + 1} (deg)" for j in range(7)], heads
        titles = browser.js(
            "Array.from(document.querySelectorAll('#angles .chart svg text.title'))"
            ".map(x => x.textContent)"
        )
        names = [n.replace("_", " ") for n in scenario.joint_names]
        assert titles == [f"q{j + 1} {n}" for j, n in enumerate(names)], titles
        for chart in json.loads(browser.js(BOXES)):
            for i, label in enumerate(chart["labels"]):
                assert not _overlap(label, chart["plot"]), label
                assert not any(_overlap(label, o) for o in chart["labels"][:i]), label
    finally:
        browser.close()
