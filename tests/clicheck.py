"""Checks of the CLI's bad-input rule shared by the tests: one line on stderr, no traceback."""

from __future__ import annotations

import pytest


def one_error_line(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    """The captured stderr, asserted to be one ``error:`` line holding every ``needles``."""
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip().count("\n") == 0, err
    assert "error: " in err, err
    for n in needles:
        assert n in err, err
    return err
