"""exo_ilc.session.report: the therapist's page data, the self-contained report, playback."""

from __future__ import annotations

import re

import numpy as np
import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.session.playback import playback_data, session_playback
from exo_ilc.session.report import MAX_POINTS, page_data, write_report
from exo_ilc.viz.scene import build_playback
from tests.support.browser import arm_pixels, chromium, screenshot
from tests.support.machine import CHROMIUM, need
from tests.support.sessions import make_session, two_trial_session


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    return two_trial_session(tmp_path_factory.mktemp("report"))


@pytest.mark.slow
def test_page_data_holds_what_the_page_draws(session):
    data = page_data(session)
    ref = session.reference
    assert len(data["t"]) <= MAX_POINTS and data["t"][0] == 0 and data["t"][-1] == ref.t[-1]
    assert data["q_ref_deg"][0][-1] == pytest.approx(np.rad2deg(ref.q[-1, 0]), rel=1e-5)
    one, two = data["trials"]
    assert one["verdict"] == "accepted" and one["reason"] is None
    assert two["verdict"] == "excluded" and two["reason"] == "the patient <coughed> & moved"
    trial = session.trial_table(session.records()[0])
    q_last = np.rad2deg(trial.data[-1, 1:4])
    assert [q[-1] for q in one["q_deg"]] == pytest.approx(q_last, rel=1e-5)
    # the plant logs the robot's torque and no patient acts: the robot does all the work
    assert one["tau_source"] == "measured" and one["robot_share"] == pytest.approx(1.0, abs=1e-6)
    assert data["effort_limit"] == list(session.effort_limit)
    assert data["tolerance"] == 1e-3 and data["band"] == 0.05
    # excluding the last trial: the next one runs what it ran
    assert data["next"]["file"] == session.records()[1]["ran_feedforward"]


@pytest.mark.browser
def test_the_report_is_one_self_contained_page(session, tmp_path):
    path = write_report(session.root, tmp_path / "report.html")
    text = path.read_text()
    assert not re.search(r"""(src|href)=["']?https?:""", text)  # nothing fetched at run time
    assert "<coughed>" not in text  # inlined data cannot close or open a tag
    need("chromium", CHROMIUM, "apt-get install chromium")
    dom = chromium(path, 5000, "--dump-dom").stdout
    assert dom.count("<tr class=") == 2, dom[:2000]
    assert "excluded: the patient &lt;coughed&gt; &amp; moved" in dom
    assert "next trial runs" in dom and "<svg" in dom
    assert "<button" not in dom  # a record, not a control


@pytest.mark.browser
def test_the_session_playback_draws_the_arm(session, tmp_path):
    need("chromium", CHROMIUM, "apt-get install chromium")
    data = playback_data(session.root)
    assert sorted(data.q) == [1, 2] and data.plant == "recorded"
    html = tmp_path / "play.html"
    build_playback(session_playback(session.root, [2])).write_html(html)
    early = arm_pixels(screenshot(html, tmp_path / "early.png", 500))
    late = arm_pixels(screenshot(html, tmp_path / "late.png", 1500))
    assert early.sum() > 400 and late.sum() > 400
    assert (early ^ late).sum() > 100, "the arm does not move"


def test_playback_of_a_session_names_what_is_missing(tmp_path):
    s = make_session(tmp_path / "S")
    with pytest.raises(ExoIlcInputError, match="no trials recorded yet"):
        playback_data(s.root)
    with pytest.raises(ExoIlcInputError, match="--plant is for runs"):
        playback_data(s.root, plant="nonlinear")
