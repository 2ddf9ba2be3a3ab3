"""A command refused for bad input leaves no output folder behind (``replay.cli``: the
folders its ``--out`` named that did not exist are removed again when still empty)."""

from __future__ import annotations

from pathlib import Path

import pytest

from replay.cli import main

CASES = {
    "run, no such recording": ["run", "{tmp}/no_recording", "--out", "{out}"],
    "perceive, no such recording": ["perceive", "{tmp}/no_recording", "--out", "{out}"],
    "perceive, weights missing": ["perceive", "recordings/demo", "--out", "{out}",
                                  "--segmentation-weights", "{tmp}/none.pt"],
    "simulate, no estimates": ["simulate", "recordings/demo", "--estimates", "{tmp}/no.npz",
                               "--out", "{out}"],
    "batch, no dataset": ["batch", "{tmp}/no_dataset", "--out", "{out}", "--no-progress"],
    "evaluate, no dataset": ["evaluate", "{tmp}/no_dataset", "--out", "{out}"],
}


@pytest.mark.parametrize("argv", list(CASES.values()), ids=list(CASES))
def test_a_refused_command_leaves_no_output_folder(argv: list[str], tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "new" / "out"
    args = [a.format(tmp=tmp_path, out=out) for a in argv]
    args = [str(root / a) if a.startswith("recordings/") else a for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err, err
    assert not (tmp_path / "new").exists(), args
