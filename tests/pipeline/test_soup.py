"""The uniform soup of segmentation weights (pipeline.training.soup)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from perception.segmentation import ContainerSegmenter, SegNet
from pipeline.training.soup import main, mean_state


def _weights(path: Path, seed: int) -> Path:
    torch.manual_seed(seed)
    path.write_bytes(ContainerSegmenter(SegNet()).save_bytes())
    return path


def test_the_soup_is_the_parameter_mean_of_its_ingredients(tmp_path: Path) -> None:
    a, b = _weights(tmp_path / "a.pt", 0), _weights(tmp_path / "b.pt", 1)
    assert main([str(a), str(b), "--out", str(tmp_path / "soup.pt")]) == 0
    soup = ContainerSegmenter.load(tmp_path / "soup.pt")
    sa, sb = (ContainerSegmenter.load(p).net.float().state_dict() for p in (a, b))
    for k, v in soup.net.float().state_dict().items():
        if v.is_floating_point():  # stored as float16, so to its precision
            want = (sa[k] + sb[k]) / 2
            assert torch.allclose(v, want, atol=2e-3 * float(want.abs().max()) + 1e-4), k
    assert [i["file"] for i in soup.meta["soup_of"]] == ["a.pt", "b.pt"]
    assert all(len(i["sha256"]) == 64 for i in soup.meta["soup_of"])
    # a soup of one network twice is that network, and it segments like it
    assert main([str(a), str(a), "--out", str(tmp_path / "same.pt")]) == 0
    frame = np.random.default_rng(0).integers(0, 255, (90, 160, 3), np.uint8)
    assert np.allclose(ContainerSegmenter.load(tmp_path / "same.pt").probabilities([frame]),
                       ContainerSegmenter.load(a).probabilities([frame]), atol=1e-5)


def test_mismatched_networks_are_refused() -> None:
    s = SegNet().state_dict()
    t = dict(s)
    t.pop(next(iter(t)))
    with pytest.raises(Exception, match="different networks"):
        mean_state([s, t])


@pytest.mark.parametrize("case", ["one", "missing", "not_weights"])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(
        case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = _weights(tmp_path / "a.pt", 0)
    other = {"one": [], "missing": [tmp_path / "nope.pt"],
             "not_weights": [tmp_path / "junk.pt"]}[case]
    (tmp_path / "junk.pt").write_bytes(b"not a weights file")
    out = tmp_path / "soup.pt"
    assert main([str(a), *map(str, other), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
    assert not out.exists()
