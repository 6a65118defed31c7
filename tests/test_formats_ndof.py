"""Every file format with one column per joint: 3, 4 and 7 joints, numbered or named by joint.

Reference CSV (a header of numbered or joint-named columns, or none), trial CSV, feedforward
CSV, a session's reference.csv and OpenSim .mot: what is written is read back bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exo_ilc.arm import arm_from_anthropometry
from exo_ilc.config.scenario import load_scenario
from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import (
    TRIAL_SIGNALS,
    csv_bytes,
    joint_columns,
    read_reference_file,
    read_trial_csv,
    trial_columns,
)
from exo_ilc.reference import Reference
from exo_ilc.session.formats import (
    FEEDFORWARD_COLUMNS,
    feedforward_bytes,
    feedforward_columns,
    read_feedforward,
    read_session_reference,
    reference_bytes,
)
from exo_ilc.session.schema import check_record

SEVEN = arm_from_anthropometry(joints=7).joint_names
ARMS = {
    3: arm_from_anthropometry(joints=3).joint_names,
    4: ("shoulder_abduction", "shoulder_flexion", "elbow_flexion", "wrist_radial_deviation"),
    7: SEVEN,
}


def _motion(n: int, samples: int = 41, dt: float = 0.01):
    t = dt * np.arange(samples)
    q = np.outer(np.sin(np.pi * t / t[-1]) ** 2, np.linspace(0.1, 0.7, n))
    return t, q


def _named(prefix: str, names) -> list[str]:
    return [f"{prefix}_{name}" for name in names]


@pytest.mark.parametrize("n", sorted(ARMS))
@pytest.mark.parametrize("style", ["numbered", "named", "mixed", "headerless", "spreadsheet"])
def test_reference_csv_with_n_joints_reads_back_exactly(tmp_path, n, style):
    names = ARMS[n]
    t, q = _motion(n)
    header = {
        "numbered": ["t", *joint_columns("q", n)],
        "named": ["t", *_named("q", names)],
        "mixed": ["t", *_named("q", names[:1]), *joint_columns("q", n)[1:]],
    }.get(style, ["t", *joint_columns("q", n)])
    raw = csv_bytes(header, np.column_stack([t, q]))
    if style == "headerless":
        raw = raw.split(b"\n", 1)[1]
    if style == "spreadsheet":
        raw = b"\xef\xbb\xbf" + raw.replace(b"\n", b"\r\n") + b"\r\n# exported\r\n"
    path = tmp_path / "reach.csv"
    path.write_bytes(raw)
    got_t, got_q = read_reference_file(path, joints=names)
    np.testing.assert_array_equal(got_t, t)
    np.testing.assert_array_equal(got_q, q)
    ref = Reference.from_file(path, joints=names)
    assert ref.n == n
    np.testing.assert_array_equal(ref.q, q)


def test_joint_named_columns_in_any_order_go_to_their_joint(tmp_path):
    t, q = _motion(4)
    names = ARMS[4]
    order = [2, 0, 3, 1]
    path = tmp_path / "shuffled.csv"
    path.write_bytes(
        csv_bytes(["t", *(f"q_{names[j]}" for j in order)], np.column_stack([t, q[:, order]]))
    )
    np.testing.assert_array_equal(read_reference_file(path, joints=names)[1], q)


@pytest.mark.parametrize("n", sorted(ARMS))
@pytest.mark.parametrize("named", [False, True])
def test_trial_csv_with_every_signal_reads_back_exactly(tmp_path, n, named):
    names = ARMS[n]
    t, q = _motion(n)
    rng = np.random.default_rng(n)
    signals = {p: rng.normal(size=q.shape) for p in TRIAL_SIGNALS}
    columns = ["t"]
    for prefix in ("q", *TRIAL_SIGNALS):
        columns += _named(prefix, names) if named else list(joint_columns(prefix, n))
    path = tmp_path / "trial.csv"
    path.write_bytes(csv_bytes(columns, np.column_stack([t, q, *signals.values()])))
    table = read_trial_csv(path, joints=names)
    assert table.columns == tuple(columns)  # as the file spells them
    required, optional = trial_columns(n)
    assert len(required) == n + 1 and len(optional) == 4 * n
    for j in range(n):
        np.testing.assert_array_equal(table.column(f"q{j + 1}"), q[:, j])
        for prefix, x in signals.items():
            np.testing.assert_array_equal(table.column(f"{prefix}{j + 1}"), x[:, j])
            assert (
                table.label(f"{prefix}{j + 1}")
                == columns[1 + n * (1 + TRIAL_SIGNALS.index(prefix)) + j]
            )


@pytest.mark.parametrize("n", sorted(ARMS))
def test_feedforward_csv_with_n_joints_reads_back_exactly(tmp_path, n):
    t, q = _motion(n)
    u, tau = 3.0 * q, -7.0 * q + 0.25
    raw = feedforward_bytes(t, u, tau)
    header = raw.split(b"\n", 1)[0].decode()
    assert header == ",".join(feedforward_columns(n))
    assert header.split(",")[1 : n + 1] == [f"u_ff{j}" for j in range(1, n + 1)]
    path = tmp_path / "next_feedforward.csv"
    path.write_bytes(raw)
    for joints in (n, ARMS[n]):
        ff = read_feedforward(path, joints=joints)
        np.testing.assert_array_equal(ff.t, t)
        np.testing.assert_array_equal(ff.u_ff, u)
        np.testing.assert_array_equal(ff.tau_ff, tau)
    # the joint-named form of a hand-edited file is read too
    named = ["t", *_named("u_ff", ARMS[n]), *_named("tau_ff", ARMS[n])]
    path.write_bytes(csv_bytes(named, np.column_stack([t, u, tau])))
    np.testing.assert_array_equal(read_feedforward(path, joints=ARMS[n]).tau_ff, tau)


def test_the_three_joint_feedforward_file_keeps_its_bytes(tmp_path):
    t, q = _motion(3)
    raw = feedforward_bytes(t, q, 2 * q)
    assert FEEDFORWARD_COLUMNS == ("t", "u_ff1", "u_ff2", "u_ff3", "tau_ff1", "tau_ff2", "tau_ff3")
    assert raw == csv_bytes(FEEDFORWARD_COLUMNS, np.column_stack([t, q, 2 * q]))
    assert raw.startswith(b"t,u_ff1,u_ff2,u_ff3,tau_ff1,tau_ff2,tau_ff3\n0.0,0.0,")


@pytest.mark.parametrize("n", sorted(ARMS))
def test_a_session_reference_csv_with_n_joints_reads_back_exactly(tmp_path, n):
    t, q = _motion(n)
    ref = Reference.from_arrays(t, q)
    path = tmp_path / "reference.csv"
    raw = reference_bytes(ref)
    path.write_bytes(raw)
    got = read_session_reference(path, raw, joints=ARMS[n])
    for name in ("t", "q", "qd", "qdd"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))


def _mot(path: Path, labels, t, q, degrees: bool) -> None:
    values = np.rad2deg(q) if degrees else q
    head = (
        f"motion\nversion=1\nnRows={t.size}\nnColumns={len(labels) + 1}\n"
        f"inDegrees={'yes' if degrees else 'no'}\nendheader\n"
    )
    rows = "".join(
        "\t".join(repr(float(x)) for x in (ti, *row)) + "\n"
        for ti, row in zip(t, values, strict=True)
    )
    path.write_text(head + "\t".join(["time", *labels]) + "\n" + rows)


@pytest.mark.parametrize("n", sorted(ARMS))
def test_opensim_files_with_n_joints_map_their_columns(tmp_path, n):
    names = ARMS[n]
    t, q = _motion(n)
    extra = np.full((t.size, 1), 0.1)  # a coordinate of another body (pelvis_tilt)
    cases = {
        "named_like_the_joints.mot": list(names),
        "q_joint.sto": _named("q", names),
        "numbered.mot": list(joint_columns("q", n)),
    }
    for name, labels in cases.items():
        _mot(tmp_path / name, [*labels, "pelvis_tilt"], t, np.hstack([q, extra]), degrees=False)
        got_t, got_q = read_reference_file(tmp_path / name, joints=names)
        np.testing.assert_array_equal(got_t, t)
        np.testing.assert_array_equal(got_q, q)
    # the lab's own names, mapped by --columns (a sign flipped), in degrees
    lab = [f"coord_{j}" for j in range(n)]
    flipped = q.copy()
    flipped[:, 0] *= -1
    _mot(tmp_path / "lab.mot", [*lab, "pelvis_tilt"], t, np.hstack([flipped, extra]), degrees=True)
    got = read_reference_file(tmp_path / "lab.mot", ["-" + lab[0], *lab[1:]], joints=names)[1]
    np.testing.assert_allclose(got, q, rtol=1e-14, atol=1e-15)
    with pytest.raises(ExoIlcInputError, match=rf"lab.mot: {n + 1} coordinate columns"):
        read_reference_file(tmp_path / "lab.mot", joints=names)
    with pytest.raises(ExoIlcInputError, match=rf"--columns: expected \w+ names .*got {n - 1}"):
        read_reference_file(tmp_path / "lab.mot", lab[1:], joints=names)


@pytest.mark.parametrize(
    "header, message",
    [
        (
            "t,q1,q_shoulder_abduction,q2,q3,q4",
            "columns 'q1' and 'q_shoulder_abduction' are the same column 'q1'",
        ),
        ("t,q1,q2,q3", r"missing column 'q4' \(or 'q_wrist_radial_deviation'\)"),
        ("t,q1,q2,q3,q_wrist", r"unknown column 'q_wrist' \(allowed: t, q1..q4; or by joint"),
        ("t,q1,q2,q3,q4,q5", "unknown column 'q5'"),
    ],
)
def test_columns_that_do_not_fit_the_arm_are_one_line(tmp_path, header, message):
    m = header.count(",") + 1
    path = tmp_path / "ref.csv"
    path.write_text(header + "\n" + "".join(f"{0.1 * i}" + ",0" * (m - 1) + "\n" for i in range(8)))
    with pytest.raises(ExoIlcInputError, match=message) as info:
        read_reference_file(path, joints=ARMS[4])
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_a_headerless_file_holds_exactly_t_and_one_column_per_joint(tmp_path):
    t, q = _motion(7)
    path = tmp_path / "reach.csv"
    path.write_bytes(
        csv_bytes(["t", *joint_columns("q", 3)], np.column_stack([t, q[:, :3]])).split(b"\n", 1)[1]
    )
    with pytest.raises(
        ExoIlcInputError, match=r"line 1: no header line, so expected columns t, q1..q7, got 4"
    ):
        read_reference_file(path, joints=SEVEN)


def test_a_trial_with_part_of_a_signal_names_the_missing_joint(tmp_path):
    t, q = _motion(4)
    names = ARMS[4]
    path = tmp_path / "trial.csv"
    cols = ["t", *_named("q", names), "qd_shoulder_abduction", "qd2", "qd3"]
    path.write_bytes(csv_bytes(cols, np.column_stack([t, q, q[:, :3]])))
    with pytest.raises(
        ExoIlcInputError, match=r"some qd\* columns but not 'qd4' \(or 'qd_wrist_radial"
    ):
        read_trial_csv(path, joints=names)


# ----------------------------------------------------------------------------- scenarios
def _scenario_with_file(tmp_path, name: str, joints: int = 3):
    """A scenario of 0.4 s at 5 ms whose reference is the file ``name`` (an arm of 3 or 7)."""
    arm = ""
    if joints != 3:  # the paper's per-joint values are for three joints
        q_final = ", ".join(["0.3"] * joints)
        arm = f"[arm]\njoints = {joints}\n[feedback]\nkp = 10.0\nkv = 6.0\n"
        name_line = f"q_final = [{q_final}]\n"
    else:
        name_line = ""
    text = (
        f"{arm}[run]\nduration = 0.4\ndt = 0.005\n"
        f'[reference]\ntype = "file"\nfile = "{name}"\n{name_line}'
    )
    (tmp_path / "s.toml").write_text(text)
    return load_scenario(tmp_path / "s.toml")


def test_a_scenario_reads_the_reference_a_session_reads(tmp_path):
    """``paper``/``compare`` refused the header a session's reference needs."""
    t, q = _motion(3)
    raw = csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([t, q]))
    (tmp_path / "reach.csv").write_bytes(b"\xef\xbb\xbf" + raw)
    ref = _scenario_with_file(tmp_path, "reach.csv").reference()
    want = Reference.from_file(tmp_path / "reach.csv", dt=0.005)
    assert ref.dt == pytest.approx(0.005) and ref.n == 3
    np.testing.assert_array_equal(ref.q, want.q)


@pytest.mark.parametrize("suffix", [".csv", ".mot"])
def test_a_seven_joint_scenario_reads_joint_named_columns(tmp_path, suffix):
    t, q = _motion(7)
    if suffix == ".csv":
        (tmp_path / f"reach{suffix}").write_bytes(
            csv_bytes(["t", *_named("q", SEVEN)], np.column_stack([t, q]))
        )
    else:
        _mot(tmp_path / f"reach{suffix}", list(SEVEN), t, q, degrees=True)
    ref = _scenario_with_file(tmp_path, f"reach{suffix}", joints=7).reference()
    assert ref.n == 7 and ref.dt == pytest.approx(0.005)
    np.testing.assert_allclose(ref.q[::2], q, atol=1e-12)


def test_a_scenario_reference_error_is_one_line_naming_file_line_and_column(tmp_path):
    (tmp_path / "bad.csv").write_text("t,q1,q2,q3\n0,0,0,0\n0.1,0,nan,0\n")
    with pytest.raises(ExoIlcInputError) as info:
        _scenario_with_file(tmp_path, "bad.csv").reference()
    path = tmp_path / "bad.csv"
    assert str(info.value) == (
        f"reference.file {str(path)!r}: line 3 (sample 1), column q2: nan is not a finite number"
    )


# ----------------------------------------------------------------------------- records
def test_a_record_holds_one_number_per_joint_of_the_session(tmp_path):
    record = {
        "trial": 1,
        "file": "a.csv",
        "sha256": "0" * 64,
        "ran_feedforward": "feedforward/ff_000000.csv",
        "accepted": True,
        "reason": None,
        "max_abs_error": [0.1] * 7,
        "rms_error": [0.1] * 7,
        "peak_torque": [1.0] * 7,
        "torque_source": "computed",
        "next_feedforward": "feedforward/ff_000001.csv",
        "next_source": "x",
    }
    assert check_record(tmp_path / "r.json", record, 1, n=7) is record
    assert check_record(tmp_path / "r.json", record, 1, n=None) is record
    with pytest.raises(ExoIlcInputError, match="key 'max_abs_error' must be a list of 3 finite"):
        check_record(tmp_path / "r.json", record, 1)
    with pytest.raises(ExoIlcInputError, match="key 'peak_torque' must be a list of finite"):
        check_record(tmp_path / "r.json", {**record, "peak_torque": [1.0] * 4}, 1, n=None)
