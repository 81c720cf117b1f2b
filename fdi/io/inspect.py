"""A summary of a run log for people and scripts: channels, counts, times, metadata."""

from __future__ import annotations

import json
import os
from typing import Any

from fdi.io.encode import EPOCH_NS
from fdi.io.reader import McapLog

__all__ = ["inspect_log"]


def inspect_log(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Summarise a run log from its summary section, without decoding any message.

    Args:
        path: An ``.mcap`` file.

    Returns:
        ``messages`` (total), ``start_time_ns`` and ``end_time_ns`` (log times),
        ``start_s`` and ``duration_s`` (from the stated epoch), ``chunks``,
        ``channels`` (one dict per channel: ``topic``, ``schema``, ``count``) and
        ``metadata`` (record name -> its values, JSON strings decoded).

    Raises:
        LogFormatError: If the file is not a readable MCAP file.
    """
    log = McapLog(path, validate_crcs=False)
    stats = log.statistics
    start = int(stats.message_start_time) if stats else 0
    end = int(stats.message_end_time) if stats else 0
    metadata = {name: _decoded(log.metadata(name)) for name in log.metadata_names}
    return {
        "file": os.fspath(path),
        "messages": int(stats.message_count) if stats else 0,
        "start_time_ns": start,
        "end_time_ns": end,
        "start_s": (start - EPOCH_NS) / 1e9 if stats else 0.0,
        "duration_s": (end - start) / 1e9,
        "chunks": len(log.chunk_indexes),
        "channels": [
            {"topic": c.topic, "schema": c.schema_name, "count": c.message_count}
            for c in sorted(log.channels.values(), key=lambda c: c.id)
        ],
        "metadata": metadata,
    }


def _decoded(record: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, text in record.items():
        try:
            out[key] = json.loads(text)
        except ValueError:
            out[key] = text
    return out
