
import pytest

from mocapwhip.cli import main


def test_optimize_bad_whip_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "whip.json"
    bad.write_text('{"n_links": 20, "colour": "red"}')
    code = main(["optimize", "--target", "0.5", "-0.7", "--strategy", "strike", "--whip",
                 str(bad), "--out", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1
    assert not (tmp_path / "r.json").exists()


def test_hitmap_bad_grid_is_one_line_exit_2(tmp_path, capsys):
    code = main(["hitmap", "--out", str(tmp_path / "hm"), "--x-range", "0.3", "0.7",
                 "--step", "0.3"])
    err = capsys.readouterr().err
    assert code == 2 and "whole number of 0.3 m steps" in err and err.count("\n") == 1


def test_hitmap_existing_table_needs_resume(tmp_path, capsys):
    out = tmp_path / "hm"
    out.mkdir()
    (out / "hitmap.parquet").write_bytes(b"")
    code = main(["hitmap", "--out", str(out), "--step", "0.1"])
    assert code == 2 and "--resume" in capsys.readouterr().err


def test_strategy_choice_is_checked(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["optimize", "--target", "0.5", "-0.7", "--strategy", "whirl", "--out",
              str(tmp_path / "r.json")])
    assert exc.value.code == 2
