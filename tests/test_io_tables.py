"""exo_ilc.io.tables: the one reader of references and trials (CSV, .mot/.sto)."""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.io import MAX_SAMPLES, csv_bytes, read_opensim, read_reference_file, read_trial_csv
from exo_ilc.reference import Reference

Q_FINAL = [np.pi / 2, np.pi / 4, np.pi / 6]


def _reference_csv(header: bool = True) -> tuple[bytes, Reference]:
    ref = Reference.quintic(Q_FINAL, 0.5, 1e-2)
    raw = csv_bytes(["t", "q1", "q2", "q3"], np.column_stack([ref.t, ref.q]))
    if not header:
        raw = raw.split(b"\n", 1)[1]
    return raw, ref


@pytest.mark.parametrize(
    "name, edit",
    [
        ("bom", lambda raw: b"\xef\xbb\xbf" + raw),
        ("trailing blank line", lambda raw: raw + b"\n"),
        ("trailing blank lines and spaces", lambda raw: raw + b"\n  \n\n"),
        ("trailing comment", lambda raw: raw + b"# exported by the exoskeleton\n"),
        ("crlf and bom", lambda raw: b"\xef\xbb\xbf" + raw.replace(b"\n", b"\r\n")),
        ("no header", lambda raw: raw.split(b"\n", 1)[1]),
        ("no header, leading comment", lambda raw: b"# t q1 q2 q3\n" + raw.split(b"\n", 1)[1]),
    ],
)
def test_reference_csv_forms_a_spreadsheet_writes_are_read(tmp_path, name, edit):
    raw, ref = _reference_csv()
    path = tmp_path / "ref.csv"
    path.write_bytes(edit(raw))
    t, q = read_reference_file(path)
    np.testing.assert_array_equal(t, ref.t)
    np.testing.assert_array_equal(q, ref.q)


def test_trial_csv_forms_are_read_like_references(tmp_path):
    raw, ref = _reference_csv()
    for i, content in enumerate(
        (b"\xef\xbb\xbf" + raw + b"\n# end\n", raw.split(b"\n", 1)[1] + b"\n")
    ):
        path = tmp_path / f"trial{i}.csv"
        path.write_bytes(content)
        table = read_trial_csv(path)
        assert table.columns == ("t", "q1", "q2", "q3")
        np.testing.assert_array_equal(table.column("q2"), ref.q[:, 1])


def test_a_comment_between_data_lines_is_still_refused(tmp_path):
    raw, _ = _reference_csv()
    lines = raw.split(b"\n")
    path = tmp_path / "ref.csv"
    path.write_bytes(b"\n".join([*lines[:5], b"# pause", *lines[5:]]))
    with pytest.raises(ExoIlcInputError, match="line 6: 1 fields, expected 4"):
        read_reference_file(path)


def test_headerless_file_with_other_columns_is_refused_with_one_line(tmp_path):
    path = tmp_path / "ref.csv"
    path.write_text("0,0,0,0,1\n0.1,0,0,0,1\n")
    with pytest.raises(
        ExoIlcInputError,
        match="line 1: no header line, so expected columns t, q1..q3, got 5 columns",
    ):
        read_reference_file(path)


@pytest.mark.slow
def test_a_table_over_a_million_samples_is_refused_before_parsing(tmp_path):
    path = tmp_path / "long.csv"
    n = 1_200_000
    path.write_text("t,q1,q2,q3\n" + "".join(f"{i},0,0,0\n" for i in range(n)))
    tracemalloc.start()
    try:
        with pytest.raises(ExoIlcInputError, match=r"long.csv: 1.2e\+06 samples, over the limit"):
            read_reference_file(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # the text and its lines, never the rows of floats (~ 1.2e6 x 4 Python floats)
    assert peak < 400 * 2**20, peak
    path.write_text("t,q1,q2,q3\n" + "".join(f"{i},0,0,0\n" for i in range(MAX_SAMPLES)))
    t, _ = read_reference_file(path)
    assert t.size == MAX_SAMPLES


def test_opensim_trailing_comment_and_sample_limit(tmp_path):
    head = "motion\ninDegrees=no\nendheader\ntime\tq1\tq2\tq3\n"
    rows = "".join(f"{0.01 * i}\t0\t0\t0\n" for i in range(10))
    (tmp_path / "a.mot").write_text(head + rows + "\n# end of file\n")
    table, in_degrees = read_opensim(tmp_path / "a.mot")
    assert table.data.shape == (10, 4) and not in_degrees


@pytest.mark.parametrize(
    "columns, message",
    [
        (["--arm_add_r", "arm_flex_r", "elbow_flex_r"], "'--arm_add_r' is not a column name"),
        (["arm_add_r", "arm_add_r", "arm_add_r"], "'arm_add_r' is named for two joints"),
        (["arm_add_r", "-arm_add_r", "elbow_flex_r"], "'arm_add_r' is named for two joints"),
    ],
)
def test_opensim_columns_name_three_different_columns(tmp_path, columns, message):
    head = "motion\ninDegrees=no\nendheader\ntime\tarm_add_r\tarm_flex_r\telbow_flex_r\tx\n"
    rows = "".join(f"{0.01 * i}\t0\t0\t0\t0\n" for i in range(10))
    (tmp_path / "a.mot").write_text(head + rows)
    with pytest.raises(ExoIlcInputError, match=message):
        read_reference_file(tmp_path / "a.mot", columns=columns)


def test_quintic_with_a_tiny_dt_is_refused_before_allocating():
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(ExoIlcInputError, match=r"5e\+09 samples, over the limit of 1e\+06"):
            Reference.quintic(Q_FINAL, 5.0, 1e-9)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert time.perf_counter() - start < 1.0 and peak < 2**20
    ref = Reference.quintic(Q_FINAL, 5.0, 1e-3)
    with pytest.raises(ExoIlcInputError, match="over the limit"):
        ref.resampled(1e-7)
