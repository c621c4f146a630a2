import json
import os
import stat

import numpy as np
import pytest

from mocapwhip._io import atomic_path, read_json, write_json
from mocapwhip.errors import InputError


def test_atomic_write_leaves_old_file_when_writer_fails(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_atomic_write_uses_umask_mode(tmp_path):
    old = os.umask(0o022)
    try:
        with atomic_path(tmp_path / "a.txt") as tmp:
            tmp.write_text("x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o644


def test_write_json_converts_numpy_and_nan(tmp_path):
    path = write_json(tmp_path / "a.json", {"a": np.float64(1.5), "b": np.array([1, 2]),
                                            "c": float("nan"), "d": np.bool_(True)})
    assert json.loads(path.read_text()) == {"a": 1.5, "b": [1, 2], "c": None, "d": True}


def test_read_json_errors_name_file_and_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{\n  "a": 1,\n  oops\n}')
    with pytest.raises(InputError, match=r"bad\.json: line 3: not valid JSON"):
        read_json(bad)
    with pytest.raises(InputError, match="file not found"):
        read_json(tmp_path / "missing.json")


def test_atomic_path_errors_name_the_target_not_the_temp_file(tmp_path):
    folder = tmp_path / "adir"
    folder.mkdir()
    with (pytest.raises(InputError, match=r"adir: is a folder; give an output file name"),
          atomic_path(folder)):
        pass
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with (pytest.raises(InputError, match=r"file/x\.csv: cannot write") as info,
          atomic_path(blocker / "x.csv")):
        pass
    assert ".tmp" not in str(info.value)


def test_a_writer_failing_inside_the_block_names_the_output(tmp_path):
    import errno

    target = tmp_path / "out.parquet"
    target.write_text("old")
    # pyarrow on a full disk: an OSError, no file name
    with pytest.raises(InputError) as info, atomic_path(target) as tmp:
        tmp.write_text("half")
        raise OSError(errno.ENOSPC, "No space left on device")
    assert str(info.value) == f"{target}: cannot write (No space left on device)"
    assert target.read_text() == "old" and [q.name for q in tmp_path.iterdir()] == ["out.parquet"]
    other = tmp_path / "input.tsv"
    # about another file: passed on as it is
    with pytest.raises(FileNotFoundError) as err, atomic_path(tmp_path / "b.txt"), open(other):
        pass
    assert err.value.filename == str(other)


def test_read_json_refuses_folders_and_binary(tmp_path):
    with pytest.raises(InputError, match="is a folder, not a file"):
        read_json(tmp_path)
    png = tmp_path / "image.json"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64) + b"\xff\xfe")
    with pytest.raises(InputError, match="binary or non-UTF-8"):
        read_json(png)
