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
from tests.test_session_report import session  # noqa: F401 - a fixture
from tests.test_session_serve import Browser, until
from tests.tools import CHROMIUM, need

#: Boxes (client rectangles) of every chart's plot area, legend entries and line labels.
BOXES = """
JSON.stringify(Array.from(document.querySelectorAll('.chart svg')).map(function (svg) {
  function box(e) { var r = e.getBoundingClientRect();
    return [r.left, r.top, r.right, r.bottom, e.textContent]; }
  return {plot: box(svg.querySelector('rect.plot')),
          labels: Array.from(svg.querySelectorAll('text.legend, text.hlabel')).map(box)};
}))
"""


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
