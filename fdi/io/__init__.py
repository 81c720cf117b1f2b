"""MCAP run logs: protobuf channels Foxglove plots, written and read in bulk with numpy.

:func:`write_run` writes one :class:`fdi.records.Run` to one ``.mcap`` file and
:func:`load_run` reads it back bit for bit. The layers below are generic, for
further channels: :class:`MessageSpec` (protobuf schema), :class:`ChannelData`
(a channel's arrays), :class:`McapWriter` and :class:`McapLog`.
"""

from __future__ import annotations

from fdi.io.encode import EPOCH_ISO, EPOCH_NS, ChannelData, StepLayout, encode_payloads, log_times
from fdi.io.inspect import inspect_log
from fdi.io.reader import ChannelArrays, McapLog
from fdi.io.run_metadata import git_revision
from fdi.io.runlog import CHANNELS, EVENTS_TOPIC, ChannelMap, Source, load_run, write_run
from fdi.io.schema import FieldKind, FieldSpec, MessageSpec, spec_from_schema
from fdi.io.summary import ChannelInfo
from fdi.io.writer import DEFAULT_CHUNK_BYTES, DEFAULT_ZSTD_LEVEL, McapWriter

__all__ = [
    "CHANNELS",
    "DEFAULT_CHUNK_BYTES",
    "DEFAULT_ZSTD_LEVEL",
    "EPOCH_ISO",
    "EPOCH_NS",
    "EVENTS_TOPIC",
    "ChannelArrays",
    "ChannelData",
    "ChannelInfo",
    "ChannelMap",
    "FieldKind",
    "FieldSpec",
    "McapLog",
    "McapWriter",
    "MessageSpec",
    "Source",
    "StepLayout",
    "encode_payloads",
    "git_revision",
    "inspect_log",
    "load_run",
    "log_times",
    "spec_from_schema",
    "write_run",
]
