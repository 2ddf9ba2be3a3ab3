"""``handover lode``'s segmentation of views without masks: the scene picks the weights."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from perception.hand_models import models_present
from perception.lode_cli import segment_views
from perception.segmentation import REAL_FOOTAGE_WEIGHTS, TABLETOP_WEIGHTS

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "corsmal" / "real"


@pytest.mark.skipif(not REAL.is_dir() or not models_present(),
                    reason="../shared/corsmal/real or the hand model files absent")
@pytest.mark.parametrize(("image", "weights"), [
    ("frames/ccm_s3.png", REAL_FOOTAGE_WEIGHTS),  # hands found: a person in view
    ("frames/ccm_frontal_3.png", REAL_FOOTAGE_WEIGHTS),  # blurred hands, a person still
    ("containers/object_21.jpeg", TABLETOP_WEIGHTS),  # a cup on a table, nobody
])  # fmt: skip
def test_the_scene_picks_the_weights(image: str, weights: Path) -> None:
    frame = cv2.imread(str(REAL / image), cv2.IMREAD_COLOR)
    if image.endswith("frontal_3.png"):  # no container there: only the choice is asked
        from perception.lode_cli import _hands
        from perception.segmentation import scene_weights

        assert scene_weights(_hands([frame, frame])[1]) == weights
        return
    masks, used = segment_views([frame, frame], None, "auto")
    assert used == weights
    assert all(m.shape == frame.shape[:2] and m.any() for m in masks)
    masks, used = segment_views([frame, frame], REAL_FOOTAGE_WEIGHTS, "none")  # given: kept
    assert used == REAL_FOOTAGE_WEIGHTS


def test_without_hand_models_a_person_is_assumed(monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """No hand models installed: the scene cannot be told, so the weights that never take a
    person for the container are used, with a warning."""
    import numpy as np

    import perception.hand_models as hand_models
    from perception.lode_cli import _hands
    from perception.segmentation import scene_weights

    monkeypatch.setattr(hand_models, "models_present", lambda *a, **k: False)
    frame = np.zeros((90, 160, 3), np.uint8)
    hands, person = _hands([frame, frame])
    assert hands == [None, None] and scene_weights(person) == REAL_FOOTAGE_WEIGHTS
    assert "hand models absent" in capsys.readouterr().err
