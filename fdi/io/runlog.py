"""One :class:`fdi.records.Run` per MCAP file, and back.

Channels (protobuf, one message per control step, log time
``EPOCH_NS + round(t * 1e9)`` ns with the epoch 2000-01-01T00:00:00Z):

=========================  ======================  ==========================================
topic                      message                 fields (Run series)
=========================  ======================  ==========================================
``/reference``             ``fdi.Reference``       t (t), position (q_ref), velocity (v_ref),
                                                   acceleration (a_ref), ee_position (ee_ref)
``/joint_state/measured``  ``fdi.JointState``      position (q_meas), velocity (v_meas)
``/joint_state/true``      ``fdi.JointState``      position (q), velocity (v)
``/torque``                ``fdi.Torque``          commanded (tau_cmd), applied (tau_applied)
``/gains``                 ``fdi.Gains``           kp, ki, kd (gains[..., 0|1|2])
``/controller/estimate``   ``fdi.                  velocity (v_hat), when the controller read
                           ControllerEstimate``    the observer's estimate
``/tracking_error``        ``fdi.TrackingError``   joint (q_ref - q), cartesian (ee_ref - ee_pos)
``/end_effector``          ``fdi.EndEffector``     position (ee_pos)
``/faults/labels``         ``fdi.FaultLabels``     code (labels), when diagnosed
``/residual/momentum``     ``fdi.Residual``        residual (residual), when diagnosed
``/observer/kalman``       ``fdi.KalmanObserver``  d_hat, d_std, nis, when diagnosed
``/residual/consistency``  ``fdi.Consistency``     consistency (consistency), when diagnosed
``/detector/<name>``       ``fdi.detector.<name>`` per watched output ``o``: ``o``, the
                                                   statistic, when detected (see below)
``/detector/<name>/        ``fdi.detector.         per watched output ``o``: ``o``, the
threshold``                <name>_threshold``      threshold, at the first and last step
``/events``                ``fdi.Event``           one message per :class:`~fdi.records.Event`
=========================  ======================  ==========================================

The diagnosis channels are derived from their declarations in
:data:`fdi.records.DIAGNOSIS_CHANNELS`: the four above, one per further
registered observer (:mod:`fdi.observers.registry`), and one per detector of the
run and its threshold (:func:`fdi.records.detector_channels`, from the detector
table's ``watches``, ``statistic`` and ``unit``): e.g.
``/detector/cusum.residual[0]`` is the CUSUM statistic on joint 1's momentum
residual, ``/detector/cusum/threshold.consistency[0]`` its threshold on joint
1's consistency residual (constant over the run, so two messages that Foxglove
joins with a line), ``/detector/chi2.nis`` the windowed NIS. A read run keeps
these series in :attr:`Run.observed` (``run.cusum_residual``;
:meth:`Run.statistic` stacks them channel-wise); a log read in a process that
has not run the detector rebuilds the channel's declaration from its schema.
Each diagnosis channel is in chunks of its own, so that it reads alone.

Every per-joint field is a packed ``repeated double`` (one value per joint, in
joint order); ``t`` is a ``double`` (s). Foxglove plots e.g.
``/joint_state/measured.position[0]`` against ``/reference.position[0]``.

The Metadata records (``pin-fdi``, ``scenario``, ``run.metadata``,
``run.metrics``) are built and read by :mod:`fdi.io.run_metadata`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdi._output import confined
from fdi._version import __version__
from fdi.errors import LogFormatError
from fdi.io.detector_channels import declare_detectors
from fdi.io.encode import ChannelData, log_times
from fdi.io.foreign import MessageBatch
from fdi.io.reader import McapLog
from fdi.io.run_metadata import (
    FORMAT_VERSION,
    ScenarioRecord,
    git_revision,
    metadata_records,
    read_info,
    read_json_record,
)
from fdi.io.schema import (
    CONTROLLER_ESTIMATE,
    END_EFFECTOR,
    EVENT,
    GAINS,
    JOINT_STATE,
    REFERENCE,
    TORQUE,
    TRACKING_ERROR,
    MessageSpec,
    diagnosis_message,
)
from fdi.io.writer import DEFAULT_CHUNK_BYTES, DEFAULT_ZSTD_LEVEL, McapWriter
from fdi.records import (
    CONTROLLER_SERIES,
    DIAGNOSIS_SERIES,
    SERIES,
    ChannelDecl,
    Event,
    Run,
)
from fdi.records import DIAGNOSIS_CHANNELS as RECORD_CHANNELS

__all__ = [
    "CHANNELS",
    "CONTROLLER_CHANNELS",
    "DIAGNOSIS_CHANNELS",
    "EVENTS_TOPIC",
    "FORMAT_VERSION",
    "ChannelMap",
    "Source",
    "diagnosis_channels",
    "git_revision",
    "load_run",
    "event_payloads",
    "log_events",
    "metadata_joint_names",
    "read_json_record",
    "write_run",
]

#: Topic of the events channel.
EVENTS_TOPIC = "/events"


@dataclass(frozen=True)
class Source:
    """Where one message field comes from.

    Attributes:
        field: Message field name.
        series: :class:`Run` attribute written to the field and read back from it
            (``"t"`` or a name in :data:`fdi.records.SERIES` or
            :data:`fdi.records.CONTROLLER_SERIES`); ``None`` for a derived field.
        component: Index into the series' last axis (e.g. ``0`` for ``Kp`` of ``gains``).
        derive: For a derived field, computes it from the run (written only).
    """

    field: str
    series: str | None = None
    component: int | None = None
    derive: Callable[[Run], np.ndarray] | None = None

    def value(self, run: Run) -> np.ndarray:
        """The field's values over the run."""
        if self.derive is not None:
            return self.derive(run)
        a = getattr(run, str(self.series))
        return a if self.component is None else a[..., self.component]


@dataclass(frozen=True)
class ChannelMap:
    """A channel of the run log and the Run arrays behind its fields.

    A ``constant`` channel's values hold over the run: it is written at the first and
    the last step only and read back repeated at every step.
    """

    topic: str
    message: MessageSpec
    sources: tuple[Source, ...]
    constant: bool = False


#: The per-step channels of a run log, in the order of the records of each step.
CHANNELS: tuple[ChannelMap, ...] = (
    ChannelMap(
        "/reference",
        REFERENCE,
        (
            Source("t", "t"),
            Source("position", "q_ref"),
            Source("velocity", "v_ref"),
            Source("acceleration", "a_ref"),
            Source("ee_position", "ee_ref"),
        ),
    ),
    ChannelMap(
        "/joint_state/measured",
        JOINT_STATE,
        (Source("position", "q_meas"), Source("velocity", "v_meas")),
    ),
    ChannelMap(
        "/joint_state/true", JOINT_STATE, (Source("position", "q"), Source("velocity", "v"))
    ),
    ChannelMap(
        "/torque", TORQUE, (Source("commanded", "tau_cmd"), Source("applied", "tau_applied"))
    ),
    ChannelMap(
        "/gains",
        GAINS,
        (Source("kp", "gains", 0), Source("ki", "gains", 1), Source("kd", "gains", 2)),
    ),
    ChannelMap(
        "/tracking_error",
        TRACKING_ERROR,
        (
            Source("joint", derive=lambda r: r.q_ref - r.q),  # e = q_ref - q
            Source("cartesian", derive=lambda r: r.ee_ref - r.ee_pos),  # e_x = ee_ref - ee_pos
        ),
    ),
    ChannelMap("/end_effector", END_EFFECTOR, (Source("position", "ee_pos"),)),
)

#: The per-step channels of the controller's series that only some runs carry
#: (:data:`fdi.records.CONTROLLER_SERIES`), written with :data:`CHANNELS` when the run
#: carries them (not ``None``) and read back when the log has them.
CONTROLLER_CHANNELS: tuple[ChannelMap, ...] = (
    ChannelMap("/controller/estimate", CONTROLLER_ESTIMATE, (Source("velocity", "v_hat"),)),
)


@functools.lru_cache(maxsize=256)
def _channel_map(decl: ChannelDecl) -> ChannelMap:
    return ChannelMap(
        decl.topic,
        diagnosis_message(decl),
        tuple(Source(x.log_field, x.name) for x in decl.series),
        decl.constant,
    )


def diagnosis_channels() -> tuple[ChannelMap, ...]:
    """Channels of the diagnosis series, written when the run carries them (not ``None``).

    Derived from the declarations of :data:`fdi.records.DIAGNOSIS_CHANNELS`: the fault
    labels and every registered observer's outputs.
    """
    return tuple(_channel_map(d) for d in RECORD_CHANNELS.values())


#: The shipped diagnosis channels (labels, momentum residual, Kalman observer);
#: :func:`diagnosis_channels` adds those of registered observers.
DIAGNOSIS_CHANNELS: tuple[ChannelMap, ...] = diagnosis_channels()


#: The attributes of :class:`Run` proper; other series go to ``Run.observed``.
_RUN_FIELDS = frozenset(f.name for f in dataclasses.fields(Run))


def _check_table() -> None:
    stored = {s.series for c in (*CHANNELS, *CONTROLLER_CHANNELS) for s in c.sources if s.series}
    missing = sorted({"t", *SERIES, *CONTROLLER_SERIES} - stored)
    if missing:
        raise LogFormatError(f"the run-log channel table stores no field for Run.{missing}")


def write_run(
    run: Run,
    path: str | os.PathLike[str],
    *,
    scenario_text: str = "",
    scenario: Mapping[str, Any] | None = None,
    scenario_format: str = "toml",
    seed: int | None = None,
    git_rev: str | None = None,
    zstd_level: int = DEFAULT_ZSTD_LEVEL,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
    extra: Sequence[MessageBatch] = (),
) -> Path:
    """Write a run's log: one ``.mcap`` file, complete or absent.

    The file is written as ``<file>.partial`` and renamed when complete; on any
    error nothing is left behind. The same run and arguments give the same bytes.

    Args:
        run: The run; its arrays are stored bit for bit.
        path: The ``.mcap`` file, or an existing folder to write ``<run.name>.mcap`` into.
        scenario_text: The scenario file's text as given (TOML or JSON); default: the
            TOML of ``scenario``.
        scenario: The scenario as a JSON-compatible mapping; default:
            ``run.metadata["scenario"]`` when present.
        scenario_format: ``"toml"`` or ``"json"``: the format of ``scenario_text``.
        seed: The scenario's seed; defaults to ``run.metadata["seed"]`` when present.
        git_rev: Git revision to record; defaults to :func:`git_revision`.
        zstd_level: zstd level of the chunks.
        chunk_bytes: Target uncompressed bytes per chunk.
        extra: Further channels with foreign schemas (e.g. the 3D scene's
            ``/tf`` and ``/robot_description``), each in chunks of its own;
            :func:`load_run` does not read them back.

    Returns:
        The written file.

    Raises:
        LogFormatError: If an array has the wrong shape, the times are not finite and
            non-decreasing, or a metadata or metric value cannot be stored as JSON.
    """
    _check_table()
    target = Path(path)
    if target.is_dir():
        target = confined(target, run.name, ".mcap", what="run name", source=str(target))
    t, arrays = _validated(run, target)
    log_time = log_times(t)
    channels = [
        ChannelData(c.topic, c.message, {s.field: s.value(arrays) for s in c.sources})
        for c in (*CHANNELS, *_carried(arrays, CONTROLLER_CHANNELS))
    ]
    # Each diagnosis channel goes in chunks of its own, so that reading one (say, the
    # residuals of a whole dataset) decompresses that channel only.
    diagnosis = [
        ChannelData(c.topic, c.message, {s.field: s.value(arrays) for s in c.sources})
        for c in _carried(arrays, diagnosis_channels())
        if not c.constant
    ]
    # A constant channel (a detector's threshold) at the first and the last step only.
    ends = np.unique(np.array([0, t.shape[0] - 1])) if t.shape[0] else np.zeros(0, int)
    constant = [
        ChannelData(c.topic, c.message, {s.field: s.value(arrays)[ends] for s in c.sources})
        for c in _carried(arrays, diagnosis_channels())
        if c.constant
    ]
    events = sorted(run.events, key=lambda e: e.time)
    event_times = log_times(np.array([e.time for e in events], dtype=np.float64))
    payloads = event_payloads(events, run.joint_names)
    record = ScenarioRecord.of(
        run, target, text=scenario_text, scenario=scenario, format=scenario_format, seed=seed
    )
    with McapWriter(
        target, chunk_bytes=chunk_bytes, zstd_level=zstd_level, library=f"pin-fdi/{__version__}"
    ) as w:
        w.write_steps(log_time, channels)
        for channel in diagnosis:
            w.write_steps(log_time, [channel])
        for channel in constant:
            w.write_steps(log_time[ends], [channel])
        w.write_messages(EVENTS_TOPIC, EVENT, event_times.tolist(), payloads)
        for batch in extra:
            w.write_messages(batch.topic, batch.schema, batch.log_time, batch.payloads)
        records = metadata_records(
            run,
            target,
            record,
            n_steps=t.shape[0],
            nv=arrays.q.shape[1],
            n_events=len(events),
            git_rev=git_rev,
        )
        for name, fields in records.items():
            w.add_metadata(name, fields)
    return target


def load_run(path: str | os.PathLike[str]) -> Run:
    """Read a run log written by :func:`write_run` back into the same :class:`Run`.

    Arrays come back bit-identical (float64); events, metadata, metrics, name and
    status equal those written (numpy scalars in metadata come back as Python numbers,
    arrays as lists); :attr:`Run.path` is set to ``path``.

    Raises:
        LogFormatError: If the file is missing, not an MCAP file, truncated, corrupt,
            or not a pin-fdi run log.
    """
    _check_table()
    log = McapLog(path)
    info = read_info(log)
    n = int(info["n_steps"])
    metadata = read_json_record(log, "run.metadata")
    declare_detectors(log, metadata)
    wanted = [c for c in CHANNELS if any(s.series for s in c.sources)]
    wanted += [c for c in CONTROLLER_CHANNELS if c.topic in log.channels]
    wanted += [c for c in diagnosis_channels() if c.topic in log.channels]
    data = log.read([c.topic for c in wanted])
    series: dict[str, np.ndarray] = {}
    parts: dict[str, dict[int, np.ndarray]] = {}
    for c in wanted:
        fields = data[c.topic].fields
        for s in c.sources:
            if s.series is None:
                continue
            a = fields[s.field]
            if c.constant and n > 0 and a.shape[0] in (1, 2):
                a = np.repeat(a[:1], n, axis=0)  # the value over the run, at every step
            if a.shape[0] != n:
                raise LogFormatError(f"{log.path}: {c.topic} has {a.shape[0]} of {n} steps")
            if s.component is None:
                series[s.series] = a
            else:
                parts.setdefault(s.series, {})[s.component] = a
    for name, comps in parts.items():
        series[name] = np.stack([comps[k] for k in sorted(comps)], axis=-1)
    kwargs: dict[str, Any] = {k: v for k, v in series.items() if k in _RUN_FIELDS}
    kwargs["observed"] = {k: v for k, v in series.items() if k not in _RUN_FIELDS}
    kwargs.update(
        name=info.get("name", ""),
        events=log_events(log, metadata_joint_names(metadata)),
        metadata=metadata,
        metrics=read_json_record(log, "run.metrics"),
        status=info.get("status", ""),
        path=log.path,
    )
    return Run(**kwargs)


# -- helpers -------------------------------------------------------------------------------
def _validated(run: Run, target: Path) -> tuple[np.ndarray, Run]:
    """``run.t`` and a shallow copy of the run whose arrays are checked float64."""
    t = np.asarray(run.t, dtype=np.float64)
    if t.ndim != 1:
        raise LogFormatError(f"{target}: Run.t has shape {t.shape}, expected (n,)")
    q = np.asarray(run.q)
    if q.ndim != 2:
        raise LogFormatError(f"{target}: Run.q has shape {q.shape}, expected (n, nv)")
    nv = q.shape[1]
    arrays: dict[str, Any] = {"t": t}
    for name, dims in SERIES.items():
        a = np.asarray(getattr(run, name), dtype=np.float64)
        want = (t.shape[0], *(nv if d == "nv" else d for d in dims))
        if a.shape != want:
            raise LogFormatError(f"{target}: Run.{name} has shape {a.shape}, expected {want}")
        arrays[name] = a
    for name, dims in (*CONTROLLER_SERIES.items(), *DIAGNOSIS_SERIES.items()):
        if getattr(run, name) is None:
            continue
        a = np.asarray(getattr(run, name), dtype=np.float64)
        want = (t.shape[0], *(nv if d == "nv" else d for d in dims))
        if a.shape != want:
            raise LogFormatError(f"{target}: Run.{name} has shape {a.shape}, expected {want}")
        arrays[name] = a
    try:
        log_times(t)
    except LogFormatError as e:
        raise LogFormatError(f"{target}: Run.t: {e}") from e
    for ev in run.events:
        if not math.isfinite(ev.time) or ev.time < 0:
            raise LogFormatError(
                f"{target}: event {ev.kind!r} at {ev.time} s: its time must be finite and >= 0"
            )
    observed = {k: arrays.pop(k) for k in list(arrays) if k not in _RUN_FIELDS}
    return t, dataclasses.replace(run, **arrays, observed=observed)


def _carried(run: Run, channels: Sequence[ChannelMap]) -> list[ChannelMap]:
    """The channels of ``channels`` whose every series the run carries."""
    return [
        c
        for c in channels
        if all(s.series is not None and getattr(run, s.series) is not None for s in c.sources)
    ]


def event_payloads(events: list[Event], joint_names: tuple[str, ...]) -> list[bytes]:
    """The ``/events`` messages of ``events``: every typed field, and the joint from 1.

    ``joint`` (index from 1, 0 for none) is written beside ``joint_name`` for readers
    that number the joints.

    Raises:
        LogFormatError: If an event names a joint the robot does not have.
    """
    cls = EVENT.message_class()
    index = {n: j for j, n in enumerate(joint_names, start=1)}
    out = []
    for e in events:
        if e.joint is not None and e.joint not in index:
            raise LogFormatError(
                f"event {e.kind!r} at {e.time} s names joint {e.joint!r}; the robot has "
                f"{', '.join(joint_names)}"
            )
        m = cls(
            time=e.time,
            kind=e.kind,
            joint=0 if e.joint is None else index[e.joint],
            value=e.value,
            message=e.message,
            joint_name=e.joint or "",
            detector=e.detector or "",
            channel=e.channel or "",
            attempt=e.attempt or 0,
        )
        out.append(m.SerializeToString(deterministic=True))
    return out


def log_events(log: McapLog, joint_names: tuple[str, ...] = ()) -> list[Event]:
    """The events of an open run log (``/events``), in log order; none without the channel.

    A log written before the events carried ``joint_name``, ``detector`` and ``channel``
    reads with ``detector`` and ``channel`` ``None`` and the joint named from its index
    (from 1) in ``joint_names``.

    Args:
        log: The open log.
        joint_names: The run's joint names (``run.metadata["joint_names"]``).

    Raises:
        LogFormatError: If ``/events`` carries another schema, or an event's joint
            index is not one of ``joint_names``.
    """
    if EVENTS_TOPIC not in log.channels:
        return []
    if log.channels[EVENTS_TOPIC].schema_name != EVENT.full_name:
        raise LogFormatError(f"{log.path}: {EVENTS_TOPIC} does not carry {EVENT.full_name}")
    cls = EVENT.message_class()
    events = []
    for _, payload in log.read_messages(EVENTS_TOPIC):
        try:
            m = cls.FromString(payload)
        except Exception as e:  # protobuf DecodeError
            raise LogFormatError(f"{log.path}: bad {EVENTS_TOPIC} message: {e}") from e
        joint: str | None = m.joint_name or None
        if joint is None and m.joint:
            if not 1 <= m.joint <= len(joint_names):
                raise LogFormatError(
                    f"{log.path}: {EVENTS_TOPIC} event {m.kind!r} at {m.time} s names joint "
                    f"{m.joint}; the run has {len(joint_names)} named joints"
                )
            joint = joint_names[m.joint - 1]
        events.append(
            Event(
                time=m.time,
                kind=m.kind,
                joint=joint,
                value=m.value,
                message=m.message,
                detector=m.detector or None,
                channel=m.channel or None,
                attempt=m.attempt or None,
            )
        )
    return events


def metadata_joint_names(metadata: dict[str, Any]) -> tuple[str, ...]:
    """The joint names a run's metadata records (``joint_names``), or none."""
    names = metadata.get("joint_names")
    return tuple(str(n) for n in names) if isinstance(names, list) else ()
