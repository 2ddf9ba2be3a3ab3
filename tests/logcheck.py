"""Checks every test runs on the log files it writes, with the real tools.

* :func:`verify_rrd` runs ``rerun rrd verify`` (the real CLI of the pinned rerun-sdk).
* :func:`check_mcap` runs ``rerun mcap check`` and then decodes every message
  of every channel independently of our reader: protobuf channels with
  mcap-protobuf-support's decoder factory (built from the schema stored in
  the file), JSON channels with ``json`` against their JSON schema's
  properties. Both raise AssertionError with the tool's output.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def rerun_cli() -> str:
    """The ``rerun`` executable beside this interpreter (the venv's), else on PATH."""
    here = Path(sys.executable).parent / "rerun"
    if here.exists():
        return str(here)
    found = shutil.which("rerun")
    assert found, "the rerun CLI (rerun-sdk) is not installed"
    return found


def _run(*args: str) -> str:
    proc = subprocess.run([rerun_cli(), *args], capture_output=True, text=True, timeout=120,
                          env={"RERUN_ANALYTICS": "0", "PATH": "/usr/bin:/bin"})
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"rerun {' '.join(args)} failed ({proc.returncode}):\n{out}"
    return out


def verify_rrd(path: str | Path) -> None:
    """Assert ``rerun rrd verify PATH`` succeeds."""
    _run("rrd", "verify", str(path))


def check_mcap(path: str | Path, strict_order: bool = False) -> int:
    """Assert ``rerun mcap check`` passes and every message decodes with its schema.

    ``rerun mcap check`` exits 0 but marks a topic PROBLEM when its chunks are
    out of time order (a topic logged backwards in time across a flush);
    that fails here only with ``strict_order``; any other issue always fails.
    Returns the number of messages decoded.
    """
    out = _run("mcap", "check", str(path))
    for line in out.splitlines():
        if line.startswith("PROBLEM"):
            issues = line.split("  ")[-1]
            only_order = all("unordered chunks" in part for part in issues.split(","))
            assert only_order and not strict_order, (
                f"rerun mcap check reported issues on {path}:\n{out}")
    factory = DecoderFactory()
    decoders: dict[int, object] = {}
    n = 0
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, f"{path}: no summary"
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None, f"{path}: channel {channel.topic} has no schema"
            if channel.message_encoding == "json":
                assert schema.encoding == "jsonschema", (channel.topic, schema.encoding)
                props = json.loads(schema.data).get("properties", {})
                obj = json.loads(message.data)
                assert isinstance(obj, dict), channel.topic
                missing = set(props) - set(obj)
                assert not missing, f"{channel.topic}: fields {missing} missing"
            else:
                assert channel.message_encoding == "protobuf", channel.message_encoding
                decode = decoders.get(schema.id)
                if decode is None:
                    decode = decoders[schema.id] = factory.decoder_for(
                        channel.message_encoding, schema)
                assert decode is not None, f"{channel.topic}: no decoder for {schema.name}"
                decoded = decode(message.data)  # type: ignore[operator]
                assert type(decoded).DESCRIPTOR.full_name == schema.name
            assert message.log_time == message.publish_time, channel.topic
            n += 1
        assert n == summary.statistics.message_count, (n, summary.statistics.message_count)
    return n


# --------------------------------------------------------------------------
# A small episode holding every Kind, for the log tests (and anyone who needs
# a real log file to read): returns what was logged, per entity path, as
# (frame, sim_time_ns, value) rows.




def _av1_packets(n: int, width: int = 128, height: int = 64) -> list[bytes]:
    """``n`` real AV1 access units (SVT-AV1, low delay) of a moving bar."""
    from fractions import Fraction

    import av
    import numpy as np

    from replay.schema import FRAME_RATE_HZ

    ctx = av.CodecContext.create("libsvtav1", "w")
    ctx.width, ctx.height, ctx.pix_fmt = width, height, "yuv420p"
    ctx.time_base, ctx.framerate = Fraction(1, FRAME_RATE_HZ), Fraction(FRAME_RATE_HZ)
    ctx.options = {"preset": "12", "svtav1-params": "pred-struct=1"}
    packets: list[bytes] = []
    for i in range(n):
        img = np.zeros((height, width, 3), np.uint8)
        img[:, (8 * i) % width : (8 * i) % width + 16] = 255
        frame = av.VideoFrame.from_ndarray(img, format="rgb24").reformat(format="yuv420p")
        frame.pts = i
        packets += [bytes(p) for p in ctx.encode(frame)]
    packets += [bytes(p) for p in ctx.encode(None)]
    return packets


def _jpeg(i: int) -> bytes:
    import io

    import numpy as np
    from PIL import Image

    img = np.full((48, 64, 3), 10 * i % 255, np.uint8)
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="JPEG")
    return buf.getvalue()


def write_sample_log(out_dir, stem="run", n_frames=12, formats=("rrd", "mcap"),
                     seed=0, recording_id="C1/s0_fi3_fu2_b0_l0"):
    """Log an episode with every Kind into ``out_dir``.

    Returns ``{path: [(frame, t_ns, value), ...]}`` of what was logged."""
    import numpy as np

    from replay import schema as s
    from replay.calibration import from_world_from_camera
    from replay.log import RunLog

    rng = np.random.default_rng(seed)
    logged: dict[str, list] = {}
    record_entity = s.Entity("test/record", s.Kind.RECORD, s.Timeline.FRAME, "a temporal record")

    def put(log, entity, value, frame=None, step=None):
        if entity.timeline is s.Timeline.STATIC:
            log.log_static(entity, value)
            t, f = 0, 0
        elif frame is not None:
            log.log(entity, value, frame=frame)
            t, f = s.frame_to_ns(frame), frame
        else:
            log.log(entity, value, step=step)
            t = s.step_to_ns(step)
            f = s.ns_to_frame(t)
        logged.setdefault(entity.path, []).append((f, t, value))

    video = s.entity(s.CAMERA_VIDEO, view="view1")
    image = s.entity(s.CAMERA_IMAGE, view="view2")
    kp2d = s.entity(s.HAND_KEYPOINTS_2D, view="view1", side="left")
    box = s.entity(s.CONTAINER_BOX, view="view1")
    mask = s.entity(s.CONTAINER_MASK, view="view1")
    kp3d = s.entity(s.HAND_KEYPOINTS, side="left")
    packets = _av1_packets(n_frames)
    with RunLog(out_dir, stem=stem, recording_id=recording_id, seed=seed, formats=formats,
                metadata={"config": {"solver_iterations": 50}, "parameters": {"c": 0.995},
                          "source": "test"}) as log:
        for view in s.VIEWS:
            k = np.array([[900.0, 0, 640.1], [0, 901.5, 360.2], [0, 0, 1]])
            w = np.eye(4)
            w[:3, 3] = rng.normal(size=3)
            put(log, s.entity(s.CAMERA, view=view), from_world_from_camera(k, w, 1280, 720))
        log.log_static(video, "av1")
        verts = rng.normal(size=(8, 3))
        put(log, s.CONTAINER_MESH, s.Mesh(verts, np.array([[0, 1, 2], [2, 3, 4], [5, 6, 7]])))
        put(log, s.GT_CONTAINER_SHAPE, rng.normal(size=(50, 3)))
        put(log, s.MASSES, np.array([0.25, np.nan]))
        put(log, s.SIM_TABLES, np.c_[rng.normal(size=(2, 6)), np.tile([0.0, 0, 0, 1], (2, 1))])
        put(log, s.META_GROUND_TRUTH, {"container_id": "C1", "mass_kg": 0.31, "dims": [1, 2]})
        for f in range(n_frames):
            put(log, video, packets[f], frame=f)
            put(log, image, _jpeg(f), frame=f)
            pts = rng.normal(size=(21, 3)) * 100
            pts[f % 21] = np.nan
            put(log, kp2d, pts, frame=f)
            put(log, box, np.array([f, 2.0, 30.5 + f, 40.25]), frame=f)
            put(log, mask, rng.normal(size=(f % 5, 2)) * 50, frame=f)
            kp = rng.normal(size=(21, 3))
            if f % 3 == 0:
                kp[:5] = np.nan
            put(log, kp3d, kp, frame=f)
            put(log, s.CONTAINER_SHAPE, rng.normal(size=(10 + f, 3)), frame=f)
            c = rng.normal(size=(1, 3)) if f % 4 else np.full((1, 3), np.nan)
            put(log, s.CONTAINER_CENTROID, c, frame=f)
            pose = np.r_[rng.normal(size=3), 0.0, 0.0, 0.0, 1.0]
            put(log, s.CONTAINER_POSE, pose if f != 2 else np.full(7, np.nan), frame=f)
            put(log, s.CONTAINER_DIMENSIONS, rng.random(5), frame=f)
            body = np.c_[rng.normal(size=(6, 6)), np.tile([0.0, 0.6, 0, 0.8], (6, 1))]
            body[4 + f % 2] = np.nan  # a box not shown
            put(log, s.SIM_PERSON, body, frame=f)
            put(log, s.FILLING_DECISION, s.FILLING_CLASSES[f % 8], frame=f)
            put(log, record_entity, {"frame": f, "nested": {"x": [f, 0.5]}}, frame=f)
            for step in range(f * s.STEPS_PER_FRAME, (f + 1) * s.STEPS_PER_FRAME):
                put(log, s.ROBOT_JOINTS, rng.normal(size=6), step=step)
                links = rng.normal(size=(15, 7))
                put(log, s.ROBOT_LINKS, links, step=step)
                put(log, s.CONTACT_FORCES, rng.random(4), step=step)
            put(log, s.PHASE, s.PHASES[f % 6], step=f * 8 + 3)
            scores = np.array([0.9, np.nan, 0.5, np.nan, 0.1]) if f % 2 else rng.random(5)
            put(log, s.SCORES, scores, step=f * 8)
            ev1 = s.Event("grasp", "info", {"force_n": 1.25, "f": f})
            ev2 = s.Event("slip", "warn", {})
            put(log, s.EVENTS, ev1, step=f * 8 + 1)
            put(log, s.EVENTS, ev2, step=f * 8 + 1)  # same step: both rows kept, in order
    return logged
