"""What both readers share: header checks, entity selection, the truncation hint."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from replay import schema
from replay.errors import LogReadError
from replay.schema import HEAVY_KINDS, Entity


def read_hint() -> str:
    """What to do with a truncated file."""
    return ("--allow-truncated (every command that reads logs) or "
            "read_episode(..., allow_truncated=True) reads its complete prefix")  # fmt: skip


def check_header(path: Path, header: Mapping[str, Any]) -> None:
    """LogReadError unless ``header`` has a schema_version of our major."""
    version = str(header.get("schema_version", ""))
    if not version:
        raise LogReadError(f"{path}: not a handover run log (no schema_version in its metadata)")
    ours = schema.SCHEMA_VERSION.split(".")[0]
    if version.split(".")[0] != ours:
        raise LogReadError(
            f"{path}: log schema version {version} is not readable by this version "
            f"(reads {ours}.x); use the handover release that wrote it"
        )


def select(
    entities: Mapping[str, Entity], wanted: set[str] | None, include_heavy: bool
) -> list[Entity]:
    """Entities to read, sorted by path: the named ones, else all but heavy (unless asked)."""
    if wanted is not None:
        chosen = [e for p, e in entities.items() if p in wanted]
    else:
        chosen = [e for e in entities.values() if include_heavy or e.kind not in HEAVY_KINDS]
    return sorted(chosen, key=lambda e: e.path)
