"""Writing and reading run logs: one logging API, a Rerun sink and an MCAP sink.

>>> from replay.log import RunLog, read_episode

Writing (see :mod:`replay.log.api`)::

    with RunLog(out_dir, stem="run", recording_id="C1/s0_fi3_fu2_b0_l0",
                metadata={"config": ..., "parameters": ...}, seed=0) as log:
        log.log_static(schema.entity(schema.CAMERA, view="view1"), CameraCalibration(...))
        log.log_static(schema.entity(schema.CAMERA_VIDEO, view="view1"), "av1")  # codec first
        log.log(schema.entity(schema.CAMERA_VIDEO, view="view1"), packet_bytes, frame=f)
        log.log(schema.ROBOT_JOINTS, q, step=s)
        log.event("grasp", step=s, force_n=1.2)

``formats=()`` keeps the API and writes nothing (to measure logging overhead).

Reading (see :mod:`replay.log.read`; the model is :mod:`replay.log_contents`):
``read_episode(path, entities=None, include_heavy=False, allow_truncated=False)`` gives the same
:class:`~replay.log_contents.Episode` from a ``.rrd`` or an ``.mcap`` — exactly the
values logged (float64 in both files), rows ordered by sim time.

Modules: ``api`` (RunLog), ``validate`` (checks per Kind), ``rerun_sink`` /
``blueprint``, ``mcap_sink`` / ``mcap_wire``, ``read`` (read_episode), ``read_rrd`` /
``rrd_framing`` (a killed writer's complete prefix),
``read_mcap`` / ``mcap_index`` (an MCAP's summary and indexed messages),
``read_common``, ``encoding`` (exact text encodings) and ``keys`` (magic bytes, key
and component names); sinks and readers share only ``keys``, ``encoding`` and
``validate``, and never import each other (tests/test_import_cycles.py).
"""

from replay.log.api import RunLog
from replay.log.read import read_episode
from replay.log_contents import Channel, Episode

__all__ = ["Channel", "Episode", "RunLog", "read_episode"]
