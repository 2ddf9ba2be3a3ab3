"""Bad perception options (perceive, run, evaluate): one line ``error: ...``, exit 2, checked
before any work and before a log is opened (an earlier run's logs in --out stay as they were),
never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from perception.filling.model import FillingClassifier
from perception.perceive import PerceptionConfig
from perception.perceive_log import perceive_to_dir
from perception.pixels import parse_cues
from perception.segmentation import DEFAULT_WEIGHTS as SEGMENTATION_WEIGHTS
from perception.segmentation import ContainerSegmenter
from pipeline.run import run_recording
from replay.cli import main
from replay.dataset import RecordingPaths
from replay.errors import InputError

FILLING_WEIGHTS = Path(__file__).resolve().parents[2] / "perception" / "models" / "filling.pt"


def _one_error_line(capsys: pytest.CaptureFixture[str], *words: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "error:" in err[0] and "Traceback" not in err[0]
    for w in words:
        assert w in err[0], err[0]
    return err[0]


def _earlier_logs(out: Path, stem: str) -> dict[Path, bytes]:
    """Stand-ins for an earlier good run's logs in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    logs = {out / f"{stem}.{ext}": f"earlier good {ext}".encode() for ext in ("rrd", "mcap")}
    for path, data in logs.items():
        path.write_bytes(data)
    return logs


def _text_file(tmp_path: Path) -> Path:
    path = tmp_path / "passwd"
    path.write_text("root:x:0:0:root:/root:/bin/bash\n")
    return path


@pytest.mark.parametrize("command,stem", [("perceive", "perception"), ("run", "run")])
@pytest.mark.parametrize("option", ["--segmentation-weights", "--filling-weights"])
def test_weights_of_the_wrong_network_leave_earlier_logs_alone(
        command: str, stem: str, option: str, tiny_recording: RecordingPaths, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    out = tmp_path / "good"
    logs = _earlier_logs(out, stem)
    wrong = FILLING_WEIGHTS if option == "--segmentation-weights" else SEGMENTATION_WEIGHTS
    argv = [command, str(tiny_recording.root), "--out", str(out), option, str(wrong),
            "--no-progress"]  # fmt: skip
    assert main(argv) == 2
    _one_error_line(capsys, option, str(wrong), "weights")
    for path, data in logs.items():
        assert path.read_bytes() == data


@pytest.mark.parametrize("command", ["perceive", "run", "evaluate"])
@pytest.mark.parametrize("option", ["--segmentation-weights", "--filling-weights"])
def test_a_file_that_is_no_weights_is_one_line(
        command: str, option: str, tiny_recording: RecordingPaths, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    bad = _text_file(tmp_path)
    argv = [command, str(tiny_recording.root), "--out", str(tmp_path / "out"), option, str(bad),
            "--no-progress"]  # fmt: skip
    assert main(argv) == 2
    _one_error_line(capsys, option, str(bad), "not a saved weights file")


@pytest.mark.parametrize("command", ["perceive", "run", "evaluate"])
@pytest.mark.parametrize("args,words", [
    (["--max-frames", "-1"], ["--max-frames -1", "at least 1"]),
    (["--max-frames", "0"], ["--max-frames 0", "at least 1"]),
    (["--filling-every", "0"], ["--filling-every 0", "at least 1"]),
    (["--filling-every", "-3"], ["--filling-every -3", "at least 1"]),
    (["--cues", ","], ["--cues", "no cue named"]),
    (["--cues="], ["--cues", "no cue named"]),
    (["--cues", "hands,colour"], ["--cues", "colour"]),
])  # fmt: skip
def test_bad_numbers_and_cues_are_refused_before_any_work(
        command: str, args: list[str], words: list[str], tiny_recording: RecordingPaths,
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    out = tmp_path / "out"
    stem = {"perceive": "perception", "run": "run", "evaluate": "x"}[command]
    logs = _earlier_logs(out, stem)
    argv = [command, str(tiny_recording.root), "--out", str(out), *args, "--no-progress"]
    assert main(argv) == 2
    _one_error_line(capsys, *words)
    assert sorted(out.iterdir()) == sorted(logs)  # nothing written: no estimates, no logs
    for path, data in logs.items():
        assert path.read_bytes() == data


@pytest.mark.parametrize("limit", ["0", "-1"])
def test_evaluate_limit_below_one_is_refused(
        limit: str, tiny_recording: RecordingPaths, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    argv = ["evaluate", str(tiny_recording.root), "--out", str(tmp_path / "e"), "--limit", limit,
            "--no-progress"]  # fmt: skip
    assert main(argv) == 2
    _one_error_line(capsys, f"--limit {limit}", "at least 1")


def test_evaluate_out_that_is_a_file_is_refused_first(
        tiny_recording: RecordingPaths, tmp_path: Path,
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    import pipeline.evaluate

    def no_work(*a: object, **k: object) -> None:
        raise AssertionError("evaluated before checking --out")

    monkeypatch.setattr(pipeline.evaluate, "evaluate_root", no_work)
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(["evaluate", str(tiny_recording.root), "--out", str(afile), "--no-progress"]) == 2
    _one_error_line(capsys, f"--out {afile}", "not a folder")


@pytest.mark.parametrize("config", [
    PerceptionConfig(max_frames=0), PerceptionConfig(filling_every=0), PerceptionConfig(cues=","),
    PerceptionConfig(segmentation_weights=str(FILLING_WEIGHTS)),
])  # fmt: skip
def test_the_api_checks_before_opening_a_log(
        config: PerceptionConfig, tiny_recording: RecordingPaths, tmp_path: Path) -> None:
    logs = _earlier_logs(tmp_path / "p", "perception") | _earlier_logs(tmp_path / "r", "run")
    with pytest.raises(InputError):
        perceive_to_dir(tiny_recording.root, tmp_path / "p", config, progress=False)
    with pytest.raises(InputError):
        run_recording(tiny_recording.root, tmp_path / "r", config, progress=False)
    for path, data in logs.items():
        assert path.read_bytes() == data


@pytest.mark.parametrize("content", ["text", "list", "dict"])
def test_any_unreadable_weights_file_is_one_input_error(content: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.pt"
    if content == "text":
        path.write_text("root:x:0:0:root:/root:/bin/bash\n")
    else:
        torch.save([1, 2] if content == "list" else {"format": 3}, path)
    for load in (ContainerSegmenter.load, FillingClassifier.load):
        with pytest.raises(InputError, match="not a saved weights file") as info:
            load(path)
        assert "\n" not in str(info.value)


def test_parse_cues_refuses_a_list_of_no_names() -> None:
    for text in (",", " , ,"):
        with pytest.raises(ValueError, match="no cue named"):
            parse_cues(text)
    assert parse_cues("none") == frozenset() and parse_cues("hands,none") == {"hands"}
