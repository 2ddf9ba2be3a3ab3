"""The names both log formats are written and read by: magic bytes, metadata keys, components.

One module the sinks (writers) and the readers both import, so a reader never
imports a writer to learn a key (and neither side imports the other). Values
only: no functions, no imports beyond the schema's kinds.
"""

from __future__ import annotations

from replay.schema import Kind

RRD_MAGIC = b"RRF2"
"""First bytes of a Rerun ``.rrd``."""
MCAP_MAGIC = b"\x89MCAP0\r\n"
"""First (and last) bytes of an ``.mcap``."""

# --- MCAP -----------------------------------------------------------------------------------
MCAP_METADATA_NAME = "handover"
"""Name of the MCAP metadata record that marks a file as ours."""
ENTITY_KEY = "handover.entity"
"""Channel metadata: the entity descriptor JSON."""
CODEC_KEY = "handover.codec"
"""Channel metadata of a VIDEO channel: its codec."""
WORLD_FROM_CAMERA_KEY = "handover.world_from_camera"
"""Channel metadata of a CALIBRATION channel: the exact 4x4 world_from_camera, JSON."""
COMPANION_KEY = "handover.companion"
"""Channel metadata of a viewer-only companion channel: the entity path it belongs to."""
VALUES_KEY = "handover.values_f64le_b64"
"""Message metadata: exact float64 values (little-endian, base64) beside a Foxglove message."""
EXACT_HEX_KEY = "exact_f64le_hex"
"""First property of every VECTOR message: the row as little-endian float64, hex."""
EXACT_HEX_PREFIX = ('{"' + EXACT_HEX_KEY + '":"').encode()
"""How every VECTOR message starts; the hex (16 characters per value) follows."""
WORLD_FRAME = "world"
"""The Foxglove parent frame id of world poses."""
JSON_SCHEMA_NAME = {Kind.VECTOR: "handover.Vector", Kind.RECORD: "handover.Record"}
"""Schema names of the kinds written as JSON messages (the others are Foxglove protobuf)."""

# --- Rerun ----------------------------------------------------------------------------------
RRD_APP_ID = "handover"
COMPONENT_PREFIX = "Handover"
"""Archetype name of the extra Rerun components below."""
ENTITY_COMPONENT = COMPONENT_PREFIX + ":entity"
"""Static: the entity descriptor JSON."""
VALUES_COMPONENT = COMPONENT_PREFIX + ":values"
"""A float64 row, flattened (array kinds other than VECTOR)."""
JSON_COMPONENT = COMPONENT_PREFIX + ":json"
"""Exact JSON of a MESH / CALIBRATION value."""
