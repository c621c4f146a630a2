"""QTM TSV reader: every real export in ../shared/qtm, synthetic variants, every bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocapwhip.errors import InputError, QtmFormatError
from mocapwhip.ingest.qtm_tsv import read_qtm_tsv

from ingest_synth import tsv_text

# file -> (data rows, markers, Hz, first data line (1-based), Frame/Time columns, some names)
REAL = {
    "reiv27_Measurement1.tsv": (2000, 15, 100.0, 13, True, ["New 0000", "New 0002", "New 0015"]),
    "rula_reflexao_cotovelo.tsv": (910, 32, 100.0, 13, True, ["RFH", "C7", "RASI", "LLF_hand"]),
    "scmocap2_dyad7_50_1000lines.tsv": (989, 62, 120.0, 11, False, ["P1Head_FL", "P1Vio_down",
                                                                   "P2Curl"]),
    "handemb_recording.tsv": (6000, 21, 100.0, 13, True, ["hand_top", "thumb_tip",
                                                         "pillow_right"]),
    "ewexpfys_B1(1).tsv": (136, 6, 100.0, 11, False, ["cm2", "ed2", "New 0002", "cm1", "ed1",
                                                      "New 0005"]),
    "ahexpfys_Efter.tsv": (1000, 1, 100.0, 1, True, ["marker_1"]),
}


def _line_fields(path: Path, lineno: int) -> list[str]:
    with open(path, encoding="utf-8", newline="") as fh:
        for k, line in enumerate(fh, start=1):
            if k == lineno:
                return line.rstrip("\r\n").split("\t")
    raise AssertionError(f"{path} has no line {lineno}")


def _expected_xyz(fields: list[str], j: int, lead: int) -> np.ndarray:
    trio = fields[lead + 3 * j: lead + 3 * j + 3]
    vals = np.array([float(v) if v.strip() not in ("", "nan") else np.nan for v in trio])
    if np.all(vals == 0.0) or np.any(np.isnan(vals)):
        return np.full(3, np.nan)
    return vals / 1000.0


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_export_matches_its_own_text(shared_qtm: Path, name: str) -> None:
    rows, n_markers, freq, first_line, frame_time, some = REAL[name]
    path = shared_qtm / name
    before = path.read_bytes()
    rec = read_qtm_tsv(path)
    assert path.read_bytes() == before  # never modified
    assert rec.n_frames == rows
    assert len(rec.markers) == n_markers
    assert rec.frequency_hz == freq
    for nm in some:
        assert nm in rec.markers
    lead = 2 if frame_time else 0
    for row in (0, rows // 2, rows - 1):
        fields = _line_fields(path, first_line + row)
        if frame_time:
            assert rec.frame[row] == int(fields[0])
            assert rec.time[row] == pytest.approx(float(fields[1]), abs=1e-5)
        else:
            assert rec.frame[row] == row + 1
            assert rec.time[row] == pytest.approx(row / freq, abs=1e-12)
        for j in {0, n_markers // 2, n_markers - 1}:
            np.testing.assert_allclose(rec.positions[row, j], _expected_xyz(fields, j, lead),
                                       rtol=0, atol=1e-12)


def test_real_missing_counts(shared_qtm: Path) -> None:
    # SOURCES.md: rula 2037 zero triplets over 9 markers; handemb nan triplets per marker.
    rula = read_qtm_tsv(shared_qtm / "rula_reflexao_cotovelo.tsv")
    assert rula.missing.sum() == 2037
    assert np.count_nonzero(rula.missing.any(axis=0)) == 9
    hand = read_qtm_tsv(shared_qtm / "handemb_recording.tsv")
    miss = dict(zip(hand.markers, hand.missing.sum(axis=0), strict=True))
    assert (miss["thumb_tip"], miss["middle_tip"], miss["ring_tip"]) == (493, 78, 42)
    assert sum(miss.values()) == 493 + 78 + 42
    assert hand.header["trajectory_types"]["middle_tip"] == "Mixed"


def test_real_cut_export_and_all_missing_marker(shared_qtm: Path) -> None:
    rec = read_qtm_tsv(shared_qtm / "scmocap2_dyad7_50_1000lines.tsv")
    assert rec.header["frames_declared"] == 5580
    assert rec.header["frames_in_file"] == 989
    j = rec.markers.index("P1Vio_down")
    assert rec.missing[:, j].all()
    assert any("P1Vio_down" in n for n in rec.notes)
    assert rec.header["time_stamp"] == "2015-01-30, 11:39:14"
    assert rec.header["cameras"] == 8


def test_real_header_styles(shared_qtm: Path) -> None:
    new = read_qtm_tsv(shared_qtm / "ewexpfys_B1(1).tsv")
    assert new.header["file_version"] == "2.0.0"
    assert new.header["trajectory_types"]["New 0002"] == "Measured"
    assert "analog_channels" not in new.header
    recent = read_qtm_tsv(shared_qtm / "reiv27_Measurement1.tsv")
    assert recent.header["time_stamp"] == "2026-01-19, 10:19:43.755"
    assert recent.header["line_endings"] == "CRLF"
    bare = read_qtm_tsv(shared_qtm / "ahexpfys_Efter.tsv")
    assert bare.header["frequency_source"] == "Time column"
    assert bare.time[-1] == pytest.approx(9.99)


# -- synthetic variants -------------------------------------------------------------------------

def _data(rng: np.random.Generator, n: int = 50, m: int = 3) -> np.ndarray:
    return rng.uniform(-800, 1500, (n, m, 3)).round(3)


@pytest.mark.parametrize("kw", [
    dict(header="legacy"), dict(header="v2"), dict(header="legacy", column_header=False),
    dict(header="legacy", column_header=False, frame_time=False),
    dict(header="v2", column_header=False, frame_time=False),
    dict(header="legacy", frame_time=False), dict(header="none"),
    dict(header="none", frame_time=False), dict(crlf=False), dict(trailing_tab=False),
    dict(missing="nan"), dict(missing="empty"), dict(first_frame=701),
    dict(declared_frames=9000), dict(events=[("crack", 12, 0.11), ("start", 1, 0.0)]),
])
def test_variants_parse(write_tsv, rng: np.random.Generator, kw: dict) -> None:
    d = _data(rng)
    d[5:9, 1] = np.nan
    d[20, 0] = np.nan
    kw = dict(kw)
    if kw.get("header") == "none" and not kw.get("frame_time", True):
        pytest.raises(QtmFormatError, read_qtm_tsv,
                      write_tsv("x.tsv", ["a", "b", "c"], d, **kw))  # no frequency anywhere
        rec = read_qtm_tsv(write_tsv("y.tsv", ["a", "b", "c"], d, **kw), frequency_hz=100.0)
    else:
        rec = read_qtm_tsv(write_tsv("x.tsv", ["W01", "W02", "Handle"], d, **kw))
    first = kw.get("first_frame", 1)
    np.testing.assert_array_equal(rec.frame, np.arange(first, first + 50))
    np.testing.assert_allclose(rec.time, (rec.frame - 1) / 100.0, atol=1e-9)
    np.testing.assert_allclose(rec.positions, d / 1000.0, rtol=0, atol=1e-12)  # NaN match
    if kw.get("header") not in ("none",):
        assert rec.markers == ("W01", "W02", "Handle")
    if "events" in kw:
        assert [e["name"] for e in rec.header["events"]] == ["crack", "start"]
        assert rec.header["events"][0]["frame"] == 12
    if "declared_frames" in kw:
        assert rec.header["frames_declared"] == 9000 and rec.n_frames == 50


def test_custom_missing_token(write_tsv, rng: np.random.Generator) -> None:
    d = _data(rng)
    d[3, 2] = np.nan
    p = write_tsv("o.tsv", ["a", "b", "c"], d, missing="o")
    with pytest.raises(InputError, match=r"non-numeric value 'o'.*--missing-token o") as ei:
        read_qtm_tsv(p)
    assert ei.value.line == 13 + 3
    rec = read_qtm_tsv(p, missing_token="o")
    assert rec.missing[3, 2] and rec.missing.sum() == 1


def test_frame_holes_become_missing_rows(tmp_path: Path, rng: np.random.Generator) -> None:
    d = _data(rng, n=10)
    text = tsv_text(["a", "b", "c"], d).splitlines()
    del text[13 + 4]  # frame 6 absent
    p = tmp_path / "hole.tsv"
    p.write_text("\n".join(text) + "\n")
    rec = read_qtm_tsv(p)
    assert rec.n_frames == 10 and rec.missing[5].all() and not rec.missing[4].any()


# -- bad input ----------------------------------------------------------------------------------

def _good(rng: np.random.Generator, **kw) -> list[str]:
    return tsv_text(["a", "b", "c"], _data(rng, n=20), crlf=False, **kw).splitlines()


def _put(tmp_path: Path, lines: list[str] | str, name: str = "bad.tsv") -> Path:
    p = tmp_path / name
    p.write_text(lines if isinstance(lines, str) else "\n".join(lines) + "\n")
    return p


def test_bad_empty(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="empty file"):
        read_qtm_tsv(_put(tmp_path, ""))
    with pytest.raises(InputError, match="empty file"):
        read_qtm_tsv(_put(tmp_path, "\r\n  \n"))


def test_bad_not_qtm(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not a QTM export") as ei:
        read_qtm_tsv(_put(tmp_path, "time,x,y,z\n0,1,2,3\n"))
    assert ei.value.line == 1
    with pytest.raises(InputError, match="not a QTM export"):
        read_qtm_tsv(_put(tmp_path, "1\t2\t3\t4\n5\t6\t7\t8\n"))  # 4 fields: no layout
    p = tmp_path / "bin.tsv"
    p.write_bytes(b"\x02\x50\x00\x01" + bytes(600))
    with pytest.raises(InputError, match="binary"):
        read_qtm_tsv(p)


def test_bad_analysis_export(tmp_path: Path, rng: np.random.Generator) -> None:
    lines = _good(rng)
    lines[9] = lines[9].replace("MARKER_NAMES", "DATA_TYPES")
    with pytest.raises(InputError, match="not a marker export") as ei:
        read_qtm_tsv(_put(tmp_path, lines))
    assert ei.value.line == 10


def test_bad_truncated(tmp_path: Path, rng: np.random.Generator) -> None:
    lines = _good(rng)
    lines[-1] = "\t".join(lines[-1].split("\t")[:7])
    with pytest.raises(InputError, match="truncated") as ei:
        read_qtm_tsv(_put(tmp_path, lines))
    assert ei.value.line == len(lines)
    # cut at a row boundary: a valid cut export
    rec = read_qtm_tsv(_put(tmp_path, _good(rng, declared_frames=100)[:-5], "cut.tsv"))
    assert rec.n_frames == 15 and rec.header["frames_declared"] == 100


def test_bad_column_count(tmp_path: Path, rng: np.random.Generator) -> None:
    lines = _good(rng)
    lines[16] = lines[16] + "\t1.0\t2.0"
    with pytest.raises(InputError, match="inconsistent column count: expected 11 fields, "
                                         "found 13") as ei:
        read_qtm_tsv(_put(tmp_path, lines))
    assert ei.value.line == 17


def test_bad_column_count_balanced(tmp_path: Path, rng: np.random.Generator) -> None:
    # One row short and a later one long by the same amount: the total tab count is that of a
    # well-formed file, so the one-piece parse must still report the short row.
    lines = _good(rng)
    lines[15] = "\t".join(lines[15].split("\t")[:-1])
    lines[17] = lines[17] + "\t1.0"
    for crlf in (False, True):
        p = tmp_path / "bal.tsv"
        p.write_bytes(("\r\n" if crlf else "\n").join(lines).encode() + b"\n")
        with pytest.raises(InputError, match="inconsistent column count: expected 11 fields, "
                                             "found 10") as ei:
            read_qtm_tsv(p)
        assert ei.value.line == 16


def test_one_piece_and_row_by_row_agree(tmp_path: Path, rng: np.random.Generator) -> None:
    # The same rows with uniform LF, uniform CRLF, mixed line ends and a non-ASCII description
    # (the last two are read row by row) give identical recordings.
    lines = _good(rng)
    uni = tmp_path / "lf.tsv"
    uni.write_bytes("\n".join(lines).encode() + b"\n")
    ref = read_qtm_tsv(uni)
    crlf = tmp_path / "crlf.tsv"
    crlf.write_bytes("\r\n".join(lines).encode() + b"\r\n")
    mixed = tmp_path / "mixed.tsv"
    mixed.write_bytes("".join(ln + ("\r\n" if k % 3 else "\n")
                              for k, ln in enumerate(lines)).encode())
    desc = tmp_path / "desc.tsv"
    desc.write_bytes("\n".join(ln.replace("DESCRIPTION\t--", "DESCRIPTION\tm\u00e4tning")
                               for ln in lines).encode() + b"\n")
    assert any(ln.startswith("DESCRIPTION") for ln in lines)
    for p in (crlf, mixed, desc):
        rec = read_qtm_tsv(p)
        np.testing.assert_array_equal(rec.positions, ref.positions)
        np.testing.assert_array_equal(rec.time, ref.time)
        np.testing.assert_array_equal(rec.frame, ref.frame)
        assert rec.markers == ref.markers and rec.header["events"] == ref.header["events"]


def test_bad_non_numeric(tmp_path: Path, rng: np.random.Generator) -> None:
    lines = _good(rng)
    f = lines[18].split("\t")
    f[6] = "12,5"
    lines[18] = "\t".join(f)
    with pytest.raises(InputError, match=r"non-numeric value '12,5' in column 'b Y'; a decimal comma") as ei:
        read_qtm_tsv(_put(tmp_path, lines))
    assert ei.value.line == 19 and "line 19" in str(ei.value) and "bad.tsv" in str(ei.value)


def test_bad_duplicate_names(tmp_path: Path, rng: np.random.Generator) -> None:
    lines = tsv_text(["a", "b", "a"], _data(rng, n=5), crlf=False,
                     column_header=False).splitlines()
    with pytest.raises(InputError, match="duplicate marker name 'a'") as ei:
        read_qtm_tsv(_put(tmp_path, lines))
    assert ei.value.line == 10


def test_bad_no_valid_sample(tmp_path: Path) -> None:
    d = np.full((10, 2, 3), np.nan)
    with pytest.raises(InputError, match="no valid marker sample"):
        read_qtm_tsv(_put(tmp_path, tsv_text(["a", "b"], d)))
    with pytest.raises(InputError, match="no data rows"):
        read_qtm_tsv(_put(tmp_path, tsv_text(["a", "b"], np.zeros((0, 2, 3)))))


@pytest.mark.parametrize("value", ["0", "-100", "abc", "nan", ""])
def test_bad_frequency(tmp_path: Path, rng: np.random.Generator, value: str) -> None:
    lines = _good(rng)
    lines[3] = f"FREQUENCY\t{value}"
    with pytest.raises(InputError, match="FREQUENCY .* is not a positive number") as ei:
        read_qtm_tsv(_put(tmp_path, lines))
    assert ei.value.line == 4


def test_bad_frequency_disagrees_with_time(write_tsv, rng: np.random.Generator) -> None:
    d = _data(rng, n=60)
    p = write_tsv("f.tsv", ["a", "b", "c"], d, times=np.arange(60) / 120.0)
    with pytest.raises(InputError, match="Time column disagrees with FREQUENCY 100 Hz") as ei:
        read_qtm_tsv(p)
    assert ei.value.line is not None and ei.value.line > 13


def test_bad_marker_count(tmp_path: Path, rng: np.random.Generator) -> None:
    lines = _good(rng)
    lines[2] = "NO_OF_MARKERS\t4"
    with pytest.raises(InputError, match="NO_OF_MARKERS says 4 but 3"):
        read_qtm_tsv(_put(tmp_path, lines))


def test_bad_frames_not_increasing(tmp_path: Path, rng: np.random.Generator) -> None:
    lines = _good(rng)
    lines[14], lines[15] = lines[15], lines[14]
    with pytest.raises(InputError, match="frame numbers do not increase") as ei:
        read_qtm_tsv(_put(tmp_path, lines))
    assert ei.value.line == 16
