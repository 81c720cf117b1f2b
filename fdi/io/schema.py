"""Protobuf message descriptions for the run logs, built without ``protoc``.

A :class:`MessageSpec` names a protobuf message and its ordered fields; field
``i`` (from 0) gets the field number ``i + 1``. From it come the complete
schema an MCAP Schema record carries (a serialized
``google.protobuf.FileDescriptorSet`` holding one ``proto3`` file with the one
message) and, for variable-size messages, a message class built at run time.

Fixed-size messages (every field :attr:`FieldKind.DOUBLE` or
:attr:`FieldKind.REPEATED_DOUBLE`) are encoded in bulk by :mod:`fdi.io.encode`;
the rest (e.g. :data:`EVENT`) go through the protobuf runtime message by
message.
"""

from __future__ import annotations

import functools
import keyword
import re
from dataclasses import dataclass
from enum import Enum
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from fdi.errors import LogFormatError
from fdi.records import (
    CONSISTENCY_CHANNEL,
    KALMAN_CHANNEL,
    LABELS_CHANNEL,
    MOMENTUM_CHANNEL,
    ChannelDecl,
)

__all__ = [
    "CONSISTENCY",
    "CONTROLLER_ESTIMATE",
    "END_EFFECTOR",
    "EVENT",
    "FAULT_LABELS",
    "GAINS",
    "KALMAN",
    "JOINT_STATE",
    "REFERENCE",
    "RESIDUAL",
    "TORQUE",
    "TRACKING_ERROR",
    "FieldKind",
    "FieldSpec",
    "MessageSpec",
    "diagnosis_message",
    "spec_from_schema",
]

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_FDP = descriptor_pb2.FieldDescriptorProto


class FieldKind(Enum):
    """Protobuf type of one message field."""

    DOUBLE = "double"
    REPEATED_DOUBLE = "repeated double"
    INT32 = "int32"
    STRING = "string"

    @property
    def fixed_width(self) -> bool:
        """Whether the field encodes to a size that depends on its width only."""
        return self in (FieldKind.DOUBLE, FieldKind.REPEATED_DOUBLE)


_PROTO_TYPE = {
    FieldKind.DOUBLE: _FDP.TYPE_DOUBLE,
    FieldKind.REPEATED_DOUBLE: _FDP.TYPE_DOUBLE,
    FieldKind.INT32: _FDP.TYPE_INT32,
    FieldKind.STRING: _FDP.TYPE_STRING,
}


@dataclass(frozen=True)
class FieldSpec:
    """One field of a message.

    Attributes:
        name: Field name (an identifier, e.g. ``"position"``).
        kind: Protobuf type; per-joint arrays are ``repeated double`` (packed).
    """

    name: str
    kind: FieldKind = FieldKind.REPEATED_DOUBLE

    def __post_init__(self) -> None:
        if not _IDENT.match(self.name) or keyword.iskeyword(self.name):
            raise LogFormatError(f"field name {self.name!r} is not an identifier")


@dataclass(frozen=True)
class MessageSpec:
    """A protobuf message: full name and ordered fields (numbers 1, 2, ...).

    Attributes:
        full_name: Dotted message name with its package, e.g. ``"fdi.JointState"``.
        fields: Fields in field-number order.
    """

    full_name: str
    fields: tuple[FieldSpec, ...]

    def __post_init__(self) -> None:
        parts = self.full_name.split(".")
        if len(parts) < 2 or not all(_IDENT.match(p) for p in parts):
            raise LogFormatError(
                f"message name {self.full_name!r} must be dotted identifiers with a package, "
                "e.g. 'fdi.JointState'"
            )
        if not self.fields:
            raise LogFormatError(f"message {self.full_name} has no fields")
        names = [f.name for f in self.fields]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise LogFormatError(f"message {self.full_name} repeats field names {dup}")

    def __hash__(self) -> int:
        return self._hash

    @functools.cached_property
    def _hash(self) -> int:
        return hash((self.full_name, self.fields))

    @property
    def package(self) -> str:
        """Protobuf package, e.g. ``"fdi"``."""
        return self.full_name.rpartition(".")[0]

    @property
    def name(self) -> str:
        """Message name without the package, e.g. ``"JointState"``."""
        return self.full_name.rpartition(".")[2]

    @property
    def field_names(self) -> tuple[str, ...]:
        """Field names in field-number order."""
        return tuple(f.name for f in self.fields)

    @property
    def fixed_width(self) -> bool:
        """Whether every field is a double or packed repeated double."""
        return all(f.kind.fixed_width for f in self.fields)

    def file_descriptor(self) -> descriptor_pb2.FileDescriptorProto:
        """The ``proto3`` file that declares this message alone."""
        fdp = descriptor_pb2.FileDescriptorProto(
            name=f"{self.package.replace('.', '/')}/{self.name}.proto",
            package=self.package,
            syntax="proto3",
        )
        msg = fdp.message_type.add(name=self.name)
        for number, spec in enumerate(self.fields, start=1):
            repeated = spec.kind is FieldKind.REPEATED_DOUBLE
            msg.field.add(
                name=spec.name,
                number=number,
                type=_PROTO_TYPE[spec.kind],
                label=_FDP.LABEL_REPEATED if repeated else _FDP.LABEL_OPTIONAL,
                json_name=_json_name(spec.name),
            )
        return fdp

    def descriptor_set(self) -> bytes:
        """Serialized ``FileDescriptorSet``: the data of this message's MCAP Schema record."""
        return _descriptor_set(self)

    def message_class(self) -> Any:
        """A protobuf message class for this message, built at run time (cached)."""
        return _message_class(self)


def spec_from_schema(full_name: str, data: bytes) -> MessageSpec:
    """Rebuild the :class:`MessageSpec` of a message from an MCAP Schema record's data.

    Args:
        full_name: The schema's name, the message's full name.
        data: Serialized ``FileDescriptorSet``.

    Returns:
        The message description, for messages whose fields are numbered 1, 2, ... in order
        and whose types are among :class:`FieldKind`.

    Raises:
        LogFormatError: If the data does not parse, lacks the message, or uses other types.
    """
    try:
        fds = descriptor_pb2.FileDescriptorSet.FromString(data)
    except Exception as e:  # protobuf's DecodeError and friends
        raise LogFormatError(f"schema {full_name!r} is not a FileDescriptorSet: {e}") from e
    package, _, name = full_name.rpartition(".")
    for fdp in fds.file:
        if fdp.package != package:
            continue
        for msg in fdp.message_type:
            if msg.name == name:
                return _spec_from_descriptor(full_name, msg)
    raise LogFormatError(f"schema {full_name!r} does not declare message {full_name}")


def _spec_from_descriptor(full_name: str, msg: descriptor_pb2.DescriptorProto) -> MessageSpec:
    fields = []
    for number, f in enumerate(msg.field, start=1):
        repeated = f.label == _FDP.LABEL_REPEATED
        if f.number != number:
            raise LogFormatError(
                f"message {full_name}: field {f.name!r} has number {f.number}, expected {number}"
            )
        if f.type == _FDP.TYPE_DOUBLE:
            kind = FieldKind.REPEATED_DOUBLE if repeated else FieldKind.DOUBLE
        elif f.type == _FDP.TYPE_INT32 and not repeated:
            kind = FieldKind.INT32
        elif f.type == _FDP.TYPE_STRING and not repeated:
            kind = FieldKind.STRING
        else:
            valid = ", ".join(k.value for k in FieldKind)
            raise LogFormatError(
                f"message {full_name}: field {f.name!r} has an unsupported type; valid: {valid}"
            )
        fields.append(FieldSpec(f.name, kind))
    return MessageSpec(full_name, tuple(fields))


def _json_name(name: str) -> str:
    """Protobuf's lowerCamelCase JSON name of a snake_case field name."""
    head, *rest = name.split("_")
    return head + "".join(p[:1].upper() + p[1:] for p in rest)


@functools.lru_cache(maxsize=256)
def _descriptor_set(spec: MessageSpec) -> bytes:
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(spec.file_descriptor())
    return fds.SerializeToString(deterministic=True)


@functools.lru_cache(maxsize=256)
def _message_class(spec: MessageSpec) -> Any:
    pool = descriptor_pool.DescriptorPool()
    pool.Add(spec.file_descriptor())
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(spec.full_name))


def _doubles(full_name: str, *names: str, scalars: tuple[str, ...] = ()) -> MessageSpec:
    return MessageSpec(
        full_name,
        tuple(
            FieldSpec(n, FieldKind.DOUBLE if n in scalars else FieldKind.REPEATED_DOUBLE)
            for n in names
        ),
    )


#: ``/reference``: time since the start ``t`` (s), joint reference ``position`` (rad),
#: ``velocity`` (rad/s), ``acceleration`` (rad/s²), Cartesian ``ee_position`` (m, world).
REFERENCE = _doubles(
    "fdi.Reference", "t", "position", "velocity", "acceleration", "ee_position", scalars=("t",)
)
#: ``/joint_state/measured`` and ``/joint_state/true``: ``position`` (rad), ``velocity`` (rad/s).
JOINT_STATE = _doubles("fdi.JointState", "position", "velocity")
#: ``/torque``: controller output ``commanded`` and ``applied`` torque at the plant (N·m).
TORQUE = _doubles("fdi.Torque", "commanded", "applied")
#: ``/gains``: PID gains per joint.
GAINS = _doubles("fdi.Gains", "kp", "ki", "kd")
#: ``/controller/estimate``: the joint ``velocity`` estimate the controller read (rad/s).
CONTROLLER_ESTIMATE = _doubles("fdi.ControllerEstimate", "velocity")
#: ``/tracking_error``: ``joint`` = q_ref - q (rad), ``cartesian`` = ee_ref - ee_pos (m).
TRACKING_ERROR = _doubles("fdi.TrackingError", "joint", "cartesian")
#: ``/end_effector``: true end-effector ``position`` (m, world).
END_EFFECTOR = _doubles("fdi.EndEffector", "position")


def diagnosis_message(channel: ChannelDecl) -> MessageSpec:
    """The message of a declared diagnosis channel (:class:`fdi.records.ChannelDecl`).

    A per-joint series is a repeated double, a per-step value a double, in the
    order of its declaration.
    """
    return _doubles(
        channel.message,
        *(s.log_field for s in channel.series),
        scalars=tuple(s.log_field for s in channel.series if s.dims == ()),
    )


#: ``/faults/labels``: ground-truth fault ``code`` per joint (0 healthy, see ``fdi.faults``).
FAULT_LABELS = diagnosis_message(LABELS_CHANNEL)
#: ``/residual/momentum``: momentum-observer ``residual`` per joint (N·m).
RESIDUAL = diagnosis_message(MOMENTUM_CHANNEL)
#: ``/observer/kalman``: disturbance estimate ``d_hat`` and its ``d_std`` (N·m), ``nis``.
KALMAN = diagnosis_message(KALMAN_CHANNEL)
#: ``/residual/consistency``: kinematic ``consistency`` residual per joint (rad/s).
CONSISTENCY = diagnosis_message(CONSISTENCY_CHANNEL)
#: ``/events``: one :class:`fdi.records.Event` (``joint`` from 1, 0 for none; ``attempt``
#: 0 for none).
EVENT = MessageSpec(
    "fdi.Event",
    (
        FieldSpec("time", FieldKind.DOUBLE),
        FieldSpec("kind", FieldKind.STRING),
        FieldSpec("joint", FieldKind.INT32),
        FieldSpec("value", FieldKind.DOUBLE),
        FieldSpec("message", FieldKind.STRING),
        FieldSpec("joint_name", FieldKind.STRING),
        FieldSpec("detector", FieldKind.STRING),
        FieldSpec("channel", FieldKind.STRING),
        FieldSpec("attempt", FieldKind.INT32),
    ),
)
