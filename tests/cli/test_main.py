"""The CLI edge: one-line errors, exit codes, --debug anywhere."""

import errno

import pytest

from mocapwhip import __version__
from mocapwhip.cli import main


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"mocapwhip {__version__}"


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    assert "usage: mocapwhip" in capsys.readouterr().err


def test_stray_os_error_becomes_one_line(monkeypatch, capsys, tmp_path):
    import mocapwhip.cli.inspect as inspect_cli

    def boom(args):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / "locked.tsv"))

    monkeypatch.setattr(inspect_cli, "run", boom)
    assert main(["inspect", str(tmp_path / "locked.tsv")]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {tmp_path / 'locked.tsv'}: Permission denied\n"
    # --debug (also after the subcommand) shows the traceback, with the same exit status
    assert main(["inspect", str(tmp_path / "locked.tsv"), "--debug"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback") and "PermissionError" in err


def test_debug_keeps_the_exit_status_of_input_errors(capsys, tmp_path):
    empty = tmp_path / "empty.tsv"
    empty.write_text("")
    assert main(["inspect", str(empty)]) == 2
    assert capsys.readouterr().err.startswith(f"error: {empty}: empty file")
    assert main(["--debug", "inspect", str(empty)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "empty file" in err


def test_usage_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--dt", "abc"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert "mocapwhip simulate --help" in err
    with pytest.raises(SystemExit) as info:
        main(["no-such-command"])
    assert info.value.code == 2
    assert capsys.readouterr().err.startswith("error: argument COMMAND: invalid choice")


def test_a_closed_stdout_is_not_an_input_error(monkeypatch, capsys):
    import mocapwhip.cli.inspect as inspect_cli

    def closed(args):
        raise BrokenPipeError(errno.EPIPE, "Broken pipe")

    monkeypatch.setattr(inspect_cli, "run", closed)
    monkeypatch.setattr("os.dup2", lambda *a: None)  # keep pytest's own stdout
    assert main(["inspect", "x.tsv"]) == 141
    assert capsys.readouterr().err == ""
