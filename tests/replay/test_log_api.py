"""The logging API refuses bad values naming the entity; files are reproducible;
logging off works."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from replay import schema
from replay.calibration import CameraCalibration
from replay.errors import SchemaError
from replay.log import RunLog, read_episode
from tests.logcheck import check_mcap, verify_rrd, write_sample_log

rr.set_strict_mode(True)
KP = schema.entity(schema.HAND_KEYPOINTS, side="left")


@pytest.fixture(autouse=True)
def _every_file_passes_the_real_checks(tmp_path: Path):
    """After each test: every log it wrote passes `rerun rrd verify` / `rerun mcap check`."""
    yield
    for path in sorted(tmp_path.rglob("*.rrd")):
        verify_rrd(path)
    for path in sorted(tmp_path.rglob("*.mcap")):
        check_mcap(path, strict_order=True)


@pytest.fixture
def log(tmp_path: Path):
    with RunLog(tmp_path, formats=("mcap",)) as run:
        yield run


@pytest.mark.parametrize(
    ("entity", "value", "kw", "match"),
    [
        (schema.ROBOT_JOINTS, [0.0] * 5, {"step": 0}, r"robot/joints \(vector\): shape \(5,\)"),
        (schema.ROBOT_JOINTS, [0.0, np.nan, 0, 0, 0, 0], {"step": 0}, "robot/joints.*NaN refused"),
        (schema.ROBOT_JOINTS, [np.inf] * 6, {"step": 0}, "robot/joints.*infinite"),
        (schema.ROBOT_JOINTS, "abc", {"step": 0}, "robot/joints.*not a float array"),
        (schema.ROBOT_JOINTS, [0.0] * 6, {"frame": 0}, "robot/joints: a sim_time entity"),
        (KP, np.zeros((20, 3)), {"frame": 0}, r"keypoints \(keypoints3d\): shape \(20, 3\)"),
        (schema.FILLING_DECISION, 3, {"frame": 0}, "perception/filling/decision.*expected str"),
        (schema.CONTAINER_SHAPE, np.zeros((4, 2)), {"frame": 0}, r"shape \(4, 2\).*\(N, 3\)"),
        (schema.CONTAINER_SHAPE, np.zeros((4, 3)), {"frame": -1}, "negative time"),
        (schema.HAND_KEYPOINTS, np.zeros((21, 3)), {"frame": 0}, "a template"),
        (schema.entity(schema.CAMERA_IMAGE, view="view1"), b"GIF89a", {"frame": 0},
         "neither JPEG nor PNG"),
        (schema.entity(schema.CAMERA_VIDEO, view="view1"), b"\x00", {"frame": 0},
         "declare the codec first"),
    ],
)  # fmt: skip
def test_refused_with_entity_named(log: RunLog, entity, value, kw, match) -> None:
    with pytest.raises(SchemaError, match=match):
        log.log(entity, value, **kw)


def test_static_and_records_refused(log: RunLog) -> None:
    with pytest.raises(SchemaError, match="meta/ground_truth.*JSON"):
        log.log_static(schema.META_GROUND_TRUTH, {"x": object()})
    with pytest.raises(SchemaError, match="meta/ground_truth.*expected a dict"):
        log.log_static(schema.META_GROUND_TRUTH, [1, 2])
    with pytest.raises(SchemaError, match="robot/joints: on the sim_time timeline"):
        log.log_static(schema.ROBOT_JOINTS, [0.0] * 6)
    with pytest.raises(SchemaError, match=r"world/cameras/view1 \(calibration\)"):
        bad = CameraCalibration(np.eye(3), np.eye(3), np.zeros((3, 4)), 10, 10)  # w not 4x4
        log.log_static(schema.entity(schema.CAMERA, view="view1"), bad)
    with pytest.raises(SchemaError, match="triangle index out of range"):
        log.log_static(schema.CONTAINER_MESH, schema.Mesh(np.zeros((3, 3)), [[0, 1, 3]]))
    with pytest.raises(SchemaError, match="video codec"):
        log.log_static(schema.entity(schema.CAMERA_VIDEO, view="view1"), "vp9")
    with pytest.raises(SchemaError, match="event level"):
        log.event("grasp", step=0, level="loud")
    with pytest.raises(SchemaError, match="different definition"):
        log.log(schema.Entity("robot/joints", schema.Kind.VECTOR, schema.Timeline.SIM_TIME,
                              "x", fields=("a_1",)), [0.0], step=0)  # fmt: skip


def test_nan_allowed_where_schema_says(tmp_path: Path) -> None:
    with RunLog(tmp_path, formats=("rrd",)) as log:
        kp = np.zeros((21, 3))
        kp[3] = np.nan
        log.log(KP, kp, frame=0)
        log.log(schema.GRASP_TARGET, [np.nan] * 3, frame=0)  # (3,) accepted for rows=1
    ep = read_episode(tmp_path / "run.rrd")
    assert np.isnan(ep.channels[KP.path].values[0, 3]).all()
    assert ep.channels[schema.GRASP_TARGET.path].values.shape == (1, 1, 3)


def test_both_timelines_on_every_row(tmp_path: Path) -> None:
    with RunLog(tmp_path) as log:
        log.log(schema.ROBOT_JOINTS, np.zeros(6), step=17)  # 17 / 240 s -> frame 2
        log.log(schema.FILLING_DECISION, "empty", frame=4)
        log.event("grasp", frame=3, force_n=2.0)
    for suffix in ("rrd", "mcap"):
        ep = read_episode(tmp_path / f"run.{suffix}")
        j = ep.channels["robot/joints"]
        assert j.frames.tolist() == [2] and j.times_ns.tolist() == [schema.step_to_ns(17)]
        d = ep.channels["perception/filling/decision"]
        assert d.frames.tolist() == [4] and d.times_ns.tolist() == [schema.frame_to_ns(4)]
        e = ep.channels["events"]
        assert e.times_ns.tolist() == [schema.step_to_ns(24)] and e.frames.tolist() == [3]


def test_metadata_record(tmp_path: Path) -> None:
    import replay

    with RunLog(tmp_path, stem="golden", recording_id="C2/s1", seed=7, run_id="r1",
                metadata={"config": {"a": 1}, "parameters": {"c": 0.9}}):  # fmt: skip
        pass
    ep = read_episode(tmp_path / "golden.mcap")
    meta = ep.metadata
    assert meta["schema_version"] == schema.SCHEMA_VERSION and meta["run_id"] == "r1"
    assert meta["recording_id"] == "C2/s1" and meta["seed"] == 7
    assert meta["package_version"] == replay.__version__
    assert len(meta["git_commit"]) == 40 or meta["git_commit"] == "unknown"
    assert meta["config"] == {"a": 1} and meta["parameters"] == {"c": 0.9}
    assert read_episode(tmp_path / "golden.rrd").metadata == meta
    with pytest.raises(ValueError, match="set by RunLog"):
        RunLog(tmp_path, metadata={"seed": 1})


def test_same_inputs_same_mcap_bytes(tmp_path: Path) -> None:
    digests = []
    for name in ("a", "b"):
        write_sample_log(tmp_path / name, n_frames=6, formats=("mcap", "rrd"))
        digests.append(hashlib.sha256((tmp_path / name / "run.mcap").read_bytes()).hexdigest())
        verify_rrd(tmp_path / name / "run.rrd")
    assert digests[0] == digests[1]
    check_mcap(tmp_path / "a" / "run.mcap", strict_order=True)


def test_logging_off_same_api_no_files(tmp_path: Path) -> None:
    with RunLog(tmp_path / "off", formats=()) as log:
        log.log_static(schema.entity(schema.CAMERA_VIDEO, view="view1"), "av1")
        log.log(schema.ROBOT_JOINTS, np.zeros(6), step=0)
        log.event("grasp", step=0)
    assert not (tmp_path / "off").exists()
    with pytest.raises(ValueError, match="unknown format"):
        RunLog(tmp_path, formats=("csv",))


def test_close_is_idempotent_and_final(tmp_path: Path) -> None:
    log = RunLog(tmp_path)
    log.close()
    log.close()
    with pytest.raises(SchemaError, match="closed"):
        log.log(schema.ROBOT_JOINTS, np.zeros(6), step=0)
    verify_rrd(tmp_path / "run.rrd")
    check_mcap(tmp_path / "run.mcap", strict_order=True)


def test_flushes_about_every_second_of_sim_time(tmp_path: Path) -> None:
    """Rows reach the file at least every 30 frames, not only at close."""
    log = RunLog(tmp_path, formats=("mcap",))
    for step in range(8 * 31):
        log.log(schema.ROBOT_JOINTS, np.zeros(6), step=step)
    size_mid = (tmp_path / "run.mcap").stat().st_size
    log.close()
    assert size_mid > 1000


def test_rrd_rows_reach_the_file_on_the_wall_clock(tmp_path: Path) -> None:
    """A stalled writer's .rrd rows are written by the flusher within RRD_FLUSH_EVERY_S;
    a burst of 10 s of sim time logged at once is sent as one batch per entity, not ten;
    the flusher thread ends with close()."""
    import threading
    import time

    from rerun.chunk import RrdReader

    from replay.log.api import RRD_FLUSH_EVERY_S

    threads = threading.active_count()
    log = RunLog(tmp_path, formats=("rrd",))
    for step in range(8 * 300):
        log.log(schema.ROBOT_JOINTS, np.full(6, float(step)), step=step)
    time.sleep(RRD_FLUSH_EVERY_S + 0.5)
    ep = read_episode(tmp_path / "run.rrd", allow_truncated=True)
    assert len(ep.channels["robot/joints"]) == 2400
    log.close()
    assert threading.active_count() == threads
    chunks = [c for c in RrdReader(tmp_path / "run.rrd").stream()
              if c.entity_path == "/robot/joints" and c.num_rows > 0]  # fmt: skip
    assert sum(c.num_rows for c in chunks) == 2400 + 2  # + the static descriptor rows
    assert len(chunks) <= 4


def test_a_failing_background_flush_is_raised_in_the_writer(tmp_path: Path) -> None:
    import time

    from replay.log.api import RRD_FLUSH_EVERY_S
    from replay.log.rerun_sink import RerunSink

    log = RunLog(tmp_path, formats=("rrd",))
    sink = log._sinks[0]
    assert isinstance(sink, RerunSink)

    def broken() -> None:
        raise OSError("disk full")

    sink.flush = broken  # type: ignore[method-assign]
    log.log(schema.ROBOT_JOINTS, np.zeros(6), step=0)
    time.sleep(RRD_FLUSH_EVERY_S + 0.5)
    with pytest.raises(OSError, match="disk full"):
        log.log(schema.ROBOT_JOINTS, np.zeros(6), step=1)
    del sink.flush
    log.close()


def test_rrd_blueprint_annotation_context_and_link_boxes(tmp_path: Path) -> None:
    """The .rrd opens laid out (a blueprint store), hands have their skeleton, and link boxes
    are drawn from ROBOT_LINK_GEOMETRY (centre = pose applied to the box offset)."""
    from rerun.chunk import RrdReader

    geometry = {"links": [{"name": f"l{i}", "half_size_m": [0.1, 0.2, 0.3],
                           "offset_m": [0.0, 0.0, 0.5]} for i in range(15)]}  # fmt: skip
    poses = np.zeros((15, 7))
    poses[:, 0] = np.arange(15)
    poses[:, 3:] = [np.sin(np.pi / 4), 0.0, 0.0, np.cos(np.pi / 4)]  # 90° about x
    with RunLog(tmp_path, formats=("rrd",)) as log:
        log.log_static(schema.ROBOT_LINK_GEOMETRY, geometry)
        log.log(schema.ROBOT_LINKS, poses, step=0)
    reader = RrdReader(tmp_path / "run.rrd")
    assert reader.blueprints(), "no default blueprint in the file"
    stream = reader.stream().filter(content=["/world/sim/robot/links", "/world"])
    batches = {}
    for chunk in stream:
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            batches[(chunk.entity_path, name)] = rb.column(name)
    centers = np.array(batches[("/world/sim/robot/links", "Boxes3D:centers")][0].as_py())
    half = np.array(batches[("/world/sim/robot/links", "Boxes3D:half_sizes")][0].as_py())
    assert np.allclose(half, [0.1, 0.2, 0.3])
    assert np.allclose(centers, np.c_[np.arange(15), -0.5 * np.ones(15), np.zeros(15)], atol=1e-6)
    (hand,) = batches[("/world", "AnnotationContext:context")][0].as_py()[0]
    bones = hand["class_description"]["keypoint_connections"]
    assert [(b["keypoint0"], b["keypoint1"]) for b in bones] == list(schema.HAND_SKELETON)
    assert len(hand["class_description"]["keypoint_annotations"]) == 21


def test_entities_outside_the_schema_round_trip(tmp_path: Path) -> None:
    """The descriptor travels with the data: ad-hoc entities read back from both formats."""
    vec = schema.Entity("custom/values", schema.Kind.VECTOR, schema.Timeline.FRAME, "no fields",
                        allow_nan=True)
    text = schema.Entity("custom/note", schema.Kind.TEXT, schema.Timeline.SIM_TIME, "notes")
    links = []
    with RunLog(tmp_path) as log:
        for f in range(40):
            log.log(vec, [f, f / 3, np.nan if f % 7 == 0 else 1.0], frame=f)
            log.log(text, f"ünïcode note {f}", step=8 * f + 1)
            links.append(np.random.default_rng(f).normal(size=(3 + f % 2, 7)))
            log.log(schema.ROBOT_LINKS, links[-1], step=8 * f)
    eps = [read_episode(tmp_path / f"run.{s}") for s in ("rrd", "mcap")]
    for ep in eps:
        v = ep.channels["custom/values"]
        assert v.entity == vec and v.values.shape == (40, 3)
        assert np.isnan(v.values[0, 2]) and v.values[39, 1] == 13.0
        assert ep.channels["custom/note"].values[5] == "ünïcode note 5"
        got = ep.channels["world/sim/robot/links"].values
        assert isinstance(got, list) and len(got) == 40
        assert all(np.array_equal(a, b) for a, b in zip(got, links, strict=True))
    assert np.array_equal(eps[0].channels["custom/values"].values,
                          eps[1].channels["custom/values"].values, equal_nan=True)  # fmt: skip


def test_records_and_event_details_are_json(tmp_path: Path) -> None:
    """numpy values become plain numbers/lists, NaN becomes None (JSON has no NaN)."""
    with RunLog(tmp_path) as log:
        log.log_static(schema.META_GROUND_TRUTH, {"mass_kg": np.float32(0.5),
                                                  "dims_m": np.array([0.1, 0.2]),
                                                  "capacity_ml": float("nan"), "n": np.int64(3)})
        log.event("grasp", step=4, force_n=np.float64(1.5), target=np.zeros(3), slip=float("nan"))
    for suffix in ("rrd", "mcap"):
        ep = read_episode(tmp_path / f"run.{suffix}")
        gt = ep.channels["meta/ground_truth"].values[0]
        assert gt == {"mass_kg": 0.5, "dims_m": [0.1, 0.2], "capacity_ml": None, "n": 3}
        (ev,) = ep.channels["events"].values
        assert ev.detail == {"force_n": 1.5, "target": [0.0, 0.0, 0.0], "slip": None}


def test_bad_metadata_refused_before_any_file(tmp_path: Path) -> None:
    with pytest.raises(SchemaError, match="meta/run.*JSON"):
        RunLog(tmp_path / "x", metadata={"config": object()})
    assert not (tmp_path / "x").exists()


def test_mcap_bytes_identical_across_processes(tmp_path: Path) -> None:
    """Two processes with different hash seeds write byte-identical .mcap files."""
    import os
    import subprocess
    import sys

    script = ("import sys; from tests.logcheck import write_sample_log; "
              "write_sample_log(sys.argv[1], n_frames=4, formats=('mcap',))")  # fmt: skip
    from replay.log.api import git_commit

    repo = Path(__file__).resolve().parents[2]
    # The git commit is part of the metadata: a commit landing between the two runs (the
    # work tree is shared) changes the bytes legitimately, so such an attempt is retried.
    for attempt in range(3):
        head = git_commit.__wrapped__()
        digests = []
        for i, seed in enumerate(("1", "2")):
            out = tmp_path / f"a{attempt}p{i}"
            subprocess.run([sys.executable, "-c", script, str(out)], check=True, cwd=repo,
                           env={**os.environ, "PYTHONHASHSEED": seed}, timeout=120,
                           capture_output=True)  # fmt: skip
            digests.append(hashlib.sha256((out / "run.mcap").read_bytes()).hexdigest())
        if git_commit.__wrapped__() == head:
            break
    assert digests[0] == digests[1]
