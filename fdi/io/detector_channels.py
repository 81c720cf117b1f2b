"""The detector channels of a run log, declared from the log itself.

A process reading a log need not have run its detectors: the channels
``/detector/<name>`` and ``/detector/<name>/threshold``
(:func:`fdi.records.detector_channels`) are rebuilt from the log's schemas, so
that the read run carries their series (:meth:`fdi.records.Run.statistic`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from fdi.errors import LogFormatError
from fdi.io.reader import McapLog
from fdi.io.schema import diagnosis_message
from fdi.records import (
    DETECTOR_TOPIC,
    ChannelDecl,
    SeriesDecl,
    declare_channel,
    detector_channels,
)
from fdi.records import DIAGNOSIS_CHANNELS as RECORD_CHANNELS

__all__ = ["declare_detectors"]


def declare_detectors(log: McapLog, metadata: Mapping[str, Any]) -> None:
    """Declare the detector channels of ``log`` as its schemas describe them.

    A detector's statistic channel has one field per watched output
    (:func:`fdi.records.detector_channels`); a ``double`` field is a per-step
    output, a ``repeated double`` one per joint. The statistic's name and unit come
    from the run's diagnosis settings when recorded.
    """
    prefix = DETECTOR_TOPIC.format(name="")
    settings = metadata.get("diagnosis", {}).get("detectors", {})
    for topic, info in log.channels.items():
        name = topic[len(prefix) :]
        # a threshold channel is /detector/<name>/threshold; /detector/threshold is the
        # statistic of the detector named "threshold"
        if (
            not topic.startswith(prefix)
            or "/" in name
            or info.message is None
            or info.widths is None
        ):
            continue
        fields = info.message.field_names
        watched = tuple(
            SeriesDecl(f, () if w == 0 else ("nv",), "")
            for f, w in zip(fields, info.widths, strict=True)
        )
        entry = settings.get(name, {})
        decls = detector_channels(
            name, watched, str(entry.get("statistic", "")), str(entry.get("unit", ""))
        )
        for decl in decls:
            got = log.channels.get(decl.topic)
            if got is None:
                continue
            if got.message is None or (
                decl.message != got.schema_name
                or diagnosis_message(decl).field_names != got.message.field_names
            ):
                raise LogFormatError(
                    f"{log.path}: channel {decl.topic} carries {got.schema_name}, not "
                    f"{decl.message} with the fields {[s.log_field for s in decl.series]}"
                )
            known = RECORD_CHANNELS.get(decl.topic)
            if known is None or _layout(known) != _layout(decl):
                declare_channel(decl, replace=True)


def _layout(decl: ChannelDecl) -> tuple[Any, ...]:
    return (decl.constant, *((s.name, s.log_field, s.dims) for s in decl.series))
