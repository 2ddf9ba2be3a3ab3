"""Calibration loading: real CCM pickles, round trips, and refusal of unsafe pickles."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from replay.calibration import (
    from_extrinsics,
    load_calibration,
    safe_load_pickle,
    write_calibration_json,
    write_ccm_pickle,
)
from replay.errors import InputError

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "corsmal"
REAL = sorted((SHARED / "calibration").glob("c[123]_calib.pickle"))
MOVING = SHARED / "calibration" / "c4_calib.pickle"

K = np.array([[923.6, 0.0, 649.8], [0.0, 923.5, 361.2], [0.0, 0.0, 1.0]])


def _rot(rx: float, rz: float) -> np.ndarray:
    cx, sx, cz, sz = np.cos(rx), np.sin(rx), np.cos(rz), np.sin(rz)
    a = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    b = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return a @ b


@pytest.mark.skipif(not REAL, reason="real CORSMAL calibration absent")
@pytest.mark.parametrize("path", REAL, ids=lambda p: p.name)
def test_real_ccm_pickles_load_and_match_their_projection(path: Path) -> None:
    cal = load_calibration(path)
    assert cal.k.shape == (3, 3) and cal.world_from_camera.shape == (4, 4)
    # our projection equals the pickle's own projMatrix for the rgb stream
    raw = safe_load_pickle(path)
    np.testing.assert_allclose(cal.projection, raw[1]["rgb"]["projMatrix"], rtol=1e-6, atol=1e-6)
    # the board origin is in front of the camera and the camera is 0.5-3 m away
    assert 0.5 < np.linalg.norm(cal.center_m) < 3.0
    uv = cal.project(np.zeros((1, 3)))
    assert 0 < uv[0, 0] < 1280 and 0 < uv[0, 1] < 720


@pytest.mark.skipif(not MOVING.exists(), reason="real CORSMAL calibration absent")
def test_real_view4_pickle_without_extrinsics_is_a_clear_error() -> None:
    with pytest.raises(InputError, match="c4_calib.pickle: .*no board extrinsics"):
        load_calibration(MOVING)


def test_pickle_roundtrip_and_json_twin(tmp_path: Path) -> None:
    r, t = _rot(2.0, 0.4), np.array([0.1, 0.3, 1.5])
    p = write_ccm_pickle(tmp_path / "c1_calib.pickle", K, r, t)
    cal = load_calibration(p)
    expected = from_extrinsics(K, r, t)
    np.testing.assert_allclose(cal.world_from_camera, expected.world_from_camera, atol=1e-12)
    np.testing.assert_allclose(cal.world_from_camera @ cal.camera_from_world, np.eye(4), atol=1e-12)
    # a plain latin1 pickle.load reads it as the CCM layout
    raw = pickle.loads(p.read_bytes(), encoding="latin1")
    assert set(raw[0]) == {"rgb", "ir1", "ir2"} and raw[1]["rgb"]["tvec"].shape == (3, 1)
    j = write_calibration_json(tmp_path / "c1_calib.json", cal)
    cal2 = load_calibration(j)
    np.testing.assert_allclose(cal2.projection, cal.projection, atol=1e-9)
    assert json.loads(j.read_text())["width_px"] == 1280
    # projecting the camera centre + forward ray lands on the principal point
    fwd = cal.world_from_camera[:3, :3] @ np.array([0, 0, 1.0])
    uv = cal.project((cal.center_m + fwd)[None])
    np.testing.assert_allclose(uv[0], K[:2, 2], atol=1e-6)


class _Evil:
    def __init__(self, target: str) -> None:
        self.target = target

    def __reduce__(self):  # type: ignore[no-untyped-def]
        import os

        return (os.system, (f"touch {self.target}",))


def test_malicious_pickle_is_refused_and_nothing_runs(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    evil = tmp_path / "c1_calib.pickle"
    evil.write_bytes(pickle.dumps([{"rgb": _Evil(str(marker))}, {}], protocol=2))
    with pytest.raises(InputError, match="c1_calib.pickle.*refused.*system"):
        load_calibration(evil)
    assert not marker.exists()
    # the same pickle, loaded unsafely, really would have run the command
    pickle.loads(evil.read_bytes())
    assert marker.exists()


def test_object_arrays_and_eval_are_refused(tmp_path: Path) -> None:
    bad = tmp_path / "obj.pickle"
    bad.write_bytes(pickle.dumps([np.array([1, "x"], dtype=object)], protocol=2))
    with pytest.raises(InputError, match="obj.pickle"):
        load_calibration(bad)
    ev = tmp_path / "eval.pickle"
    ev.write_bytes(b"cbuiltins\neval\n(S'1+1'\ntR.")
    with pytest.raises(InputError, match="eval.pickle.*builtins.eval"):
        load_calibration(ev)


def test_bad_files_raise_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        load_calibration(tmp_path / "nope.pickle")
    trunc = tmp_path / "t.pickle"
    good = write_ccm_pickle(tmp_path / "x.pickle", K, np.eye(3), np.array([0.0, 0, 1]))
    trunc.write_bytes(good.read_bytes()[:50])
    with pytest.raises(InputError, match="t.pickle"):
        load_calibration(trunc)
    wrong = tmp_path / "w.pickle"
    wrong.write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(InputError, match="not a CCM calibration"):
        load_calibration(wrong)


def test_nan_intrinsics_are_refused_when_read(tmp_path: Path) -> None:
    """A calibration with a NaN is one line at read time, not a traceback later."""
    bad_k = K.copy()
    bad_k[0, 0] = np.nan
    path = tmp_path / "nan_calib.pickle"
    obj = [{"rgb": bad_k}, {"rgb": {"rvec": _rot(0.3, 0.2), "tvec": np.zeros((3, 1)) + 0.5}}]
    path.write_bytes(pickle.dumps(obj, protocol=4))
    with pytest.raises(InputError, match="non-finite intrinsics K of 'rgb'") as err:
        load_calibration(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    twin = tmp_path / "nan.json"
    twin.write_text(json.dumps({"k": K.tolist(), "rotation": _rot(0.1, 0.1).tolist(),
                                "translation_m": [0.1, float("inf"), 0.2]}))
    with pytest.raises(InputError, match="non-finite extrinsic translation"):
        load_calibration(twin)
