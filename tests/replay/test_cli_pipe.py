"""A reader that closes stdout early (``handover inspect LOG | head -3``): the command ends
quietly (no traceback, no "Exception ignored" at exit), as the Python docs' SIGPIPE note
recommends."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from replay.cli import main

REPO = Path(__file__).resolve().parents[2]
HANDOVER = [sys.executable, "-c", "import sys; from replay.cli import main; sys.exit(main())"]


def committed_log() -> Path:
    """A committed run log of the sample recordings."""
    logs = sorted((REPO / "recordings").rglob("*.mcap"))
    if not logs:
        pytest.skip("no committed .mcap log under recordings/")
    return logs[0]


@pytest.mark.parametrize("extra", [[], ["--json"]])
def test_inspect_into_a_closed_pipe_ends_quietly(extra: list[str]) -> None:
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first write: every write fails
    try:
        proc = subprocess.run([*HANDOVER, "inspect", str(committed_log()), *extra],
                              stdout=write_end, stderr=subprocess.PIPE, text=True,
                              cwd=REPO, timeout=120, check=False)  # fmt: skip
    finally:
        os.close(write_end)
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr, proc.stderr
    assert proc.stderr == ""
    assert proc.returncode == 1


def test_broken_pipe_in_process_returns_1(monkeypatch: pytest.MonkeyPatch) -> None:
    import replay.cli

    def closed(_: list[str]) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(replay.cli, "_dispatch", closed)
    assert main(["inspect", "x"]) == 1
