"""replay.errors.cli_main: an InputError ends a script with one line on stderr and exit 2."""

from __future__ import annotations

import pytest

from replay.errors import InputError, LogReadError, cli_main


@cli_main
def _main(argv: list[str] | None = None) -> int:
    """A script's main."""
    what = (argv or ["ok"])[0]
    if what == "input":
        raise InputError("--out x.csv: is a file; give a folder")
    if what == "log":
        raise LogReadError("run.mcap: truncated; write the log again")
    if what == "bug":
        raise ValueError("a bug")
    print("done")
    return 1 if what == "one" else 0


@pytest.mark.parametrize(("argv", "line"), [
    (["input"], "error: --out x.csv: is a file; give a folder"),
    (["log"], "error: run.mcap: truncated; write the log again"),
])  # fmt: skip
def test_an_input_error_is_one_line_on_stderr_and_exit_2(
        argv: list[str], line: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == line + "\n"


def test_the_status_and_output_of_a_normal_run_pass_through(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert _main() == 0
    assert _main(["one"]) == 1
    assert capsys.readouterr() == ("done\ndone\n", "")
    assert _main.__name__ == "_main" and _main.__doc__ == "A script's main."


def test_other_exceptions_are_not_caught(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match="a bug"):
        _main(["bug"])
    assert capsys.readouterr().err == ""
