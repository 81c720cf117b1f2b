"""The record layer: a run's time series, events, metadata and metrics.

It imports nothing of fdi but :mod:`fdi.frames` (which imports nothing of it), lazily.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "COMPLETED_STATUSES",
    "CONSISTENCY_CHANNEL",
    "CONTROLLER_SERIES",
    "DETECTOR_TOPIC",
    "DIAGNOSIS_CHANNELS",
    "DIAGNOSIS_SERIES",
    "EVENT_COLUMNS",
    "KALMAN_CHANNEL",
    "LABELS_CHANNEL",
    "MOMENTUM_CHANNEL",
    "NO_JOINT",
    "RUN_STATUSES",
    "SERIES",
    "THRESHOLD_SUFFIX",
    "THRESHOLD_TOPIC",
    "Alarms",
    "ChannelDecl",
    "Event",
    "Run",
    "SeriesDecl",
    "channel_label",
    "declare_channel",
    "detector_channels",
    "events_frame",
    "joint_label",
    "joint_name",
    "statistic_channels",
    "withdraw_channel",
]

#: Statuses of a simulated run, from best to worst: ``ok``; ``saturated`` and
#: ``chattering`` (completed, but a joint's command sat at the effort limit or
#: switched sign there beyond the levels of :mod:`fdi.analysis.effort`); ``diverged``
#: (stopped when the state left the divergence bounds).
RUN_STATUSES = ("ok", "saturated", "chattering", "diverged")
#: The statuses of a run that reached its end.
COMPLETED_STATUSES = ("ok", "saturated", "chattering")

#: Names of the per-step arrays a :class:`Run` carries, with their shape after
#: the leading time axis (``"nv"`` stands for the number of joints).
SERIES: dict[str, tuple[int | str, ...]] = {
    "q": ("nv",),
    "v": ("nv",),
    "q_meas": ("nv",),
    "v_meas": ("nv",),
    "q_ref": ("nv",),
    "v_ref": ("nv",),
    "a_ref": ("nv",),
    "tau_cmd": ("nv",),
    "tau_applied": ("nv",),
    "gains": ("nv", 3),
    "ee_pos": (3,),
    "ee_ref": (3,),
}

#: Per-step arrays of the controller that a run carries only when its controller
#: had them (else ``None``), with their shape after the time axis: ``v_hat``, the
#: velocity estimate a controller reading the observer's estimate read
#: (``[controller] error_rate = "observer"`` or ``error = "observer"``).
CONTROLLER_SERIES: dict[str, tuple[int | str, ...]] = {"v_hat": ("nv",)}


@dataclass(frozen=True)
class SeriesDecl:
    """One per-step output of the diagnosis: a :class:`Run` series and a log field.

    Attributes:
        name: The :class:`Run` attribute (``run.residual``).
        dims: Shape after the time axis: ``("nv",)`` per joint, ``()`` one value per step.
        unit: Its unit (``"N·m"``, ``"1"`` for a pure number).
        description: What it is, in a few words.
        field: Its field in the log message (default: ``name``).
    """

    name: str
    dims: tuple[int | str, ...]
    unit: str
    description: str = ""
    field: str = ""

    @property
    def log_field(self) -> str:
        """The message field the series is written to."""
        return self.field or self.name


@dataclass(frozen=True)
class ChannelDecl:
    """A log channel of diagnosis series (one message per step).

    Attributes:
        topic: The channel's topic, e.g. ``"/residual/momentum"``.
        message: Full name of its message, e.g. ``"fdi.Residual"``; per-joint
            series are repeated doubles, per-step values doubles, in this order.
        series: The series it carries.
        constant: Its series hold one value over the run: written at the first and
            the last step only, read back repeated at every step.
    """

    topic: str
    message: str
    series: tuple[SeriesDecl, ...]
    constant: bool = False


#: Ground-truth fault codes per joint (0 healthy, see :attr:`fdi.faults.FaultKind.code`).
LABELS_CHANNEL = ChannelDecl(
    "/faults/labels",
    "fdi.FaultLabels",
    (SeriesDecl("labels", ("nv",), "1", "ground-truth fault code per joint", "code"),),
)
#: The momentum observer's residual (declared by :mod:`fdi.observers.registry`).
MOMENTUM_CHANNEL = ChannelDecl(
    "/residual/momentum",
    "fdi.Residual",
    (SeriesDecl("residual", ("nv",), "N·m", "momentum-observer residual"),),
)
#: The Kalman observer's outputs (declared by :mod:`fdi.observers.registry`).
KALMAN_CHANNEL = ChannelDecl(
    "/observer/kalman",
    "fdi.KalmanObserver",
    (
        SeriesDecl("d_hat", ("nv",), "N·m", "Kalman disturbance-torque estimate"),
        SeriesDecl("d_std", ("nv",), "N·m", "standard deviation of d_hat"),
        SeriesDecl("nis", (), "1", "Kalman normalised innovation squared"),
    ),
)

#: The diagnosis's kinematic consistency residual (see :mod:`fdi.monitor.pipeline`).
CONSISTENCY_CHANNEL = ChannelDecl(
    "/residual/consistency",
    "fdi.Consistency",
    (SeriesDecl("consistency", ("nv",), "rad/s", "kinematic consistency residual"),),
)
_SHIPPED = (LABELS_CHANNEL, MOMENTUM_CHANNEL, KALMAN_CHANNEL, CONSISTENCY_CHANNEL)

#: Topic of a detector's channel: ``DETECTOR_TOPIC.format(name="cusum")``.
DETECTOR_TOPIC = "/detector/{name}"
#: Suffix of a detector's threshold series (and message) beside its statistic's.
THRESHOLD_SUFFIX = "_threshold"
#: Suffix of the topic of a detector's threshold beside its statistic's.
THRESHOLD_TOPIC = "/threshold"

#: The diagnosis channels a log may carry, by topic: the fault labels, the consistency
#: residual, every registered observer's outputs and every detector run so far
#: (:func:`declare_channel`); read by the run log.
DIAGNOSIS_CHANNELS: dict[str, ChannelDecl] = {c.topic: c for c in _SHIPPED}

#: Per-step arrays of the diagnosis, present when the run had it (else ``None``),
#: with their shape after the time axis; derived from :data:`DIAGNOSIS_CHANNELS`.
DIAGNOSIS_SERIES: dict[str, tuple[int | str, ...]] = {}


def _derive() -> None:
    DIAGNOSIS_SERIES.clear()
    for c in DIAGNOSIS_CHANNELS.values():
        DIAGNOSIS_SERIES.update({s.name: s.dims for s in c.series})


_derive()


def detector_channels(
    name: str, watches: tuple[SeriesDecl, ...], statistic: str, unit: str
) -> tuple[ChannelDecl, ChannelDecl]:
    """The log channels of a detector: its statistic, and its threshold, per watched output.

    A detector on the outputs ``watches`` (e.g. the momentum and consistency residuals)
    has one statistic and one threshold per input channel; both channels split them
    by output. With ``name = "cusum"``, ``/detector/cusum`` (message
    ``fdi.detector.cusum``) carries the statistic at every step in the fields
    ``residual`` and ``consistency`` (one value per joint), and
    ``/detector/cusum/threshold`` (``fdi.detector.cusum_threshold``) the threshold
    in fields of the same names, constant over the run and so written at the first
    and the last step only: Foxglove plots ``/detector/cusum.consistency[0]`` against
    ``/detector/cusum/threshold.consistency[0]``, a line across the run. The series
    of a run are ``{name}_{output}`` and ``{name}_{output}_threshold``
    (``run.cusum_residual``), each shaped like the output at every step;
    :meth:`Run.statistic` and :meth:`Run.threshold` stack them channel-wise.

    Args:
        name: The detector's name (its kind), an identifier.
        watches: The declarations of the outputs it watches, in its channel order.
        statistic: Name of its decision statistic.
        unit: Unit of the statistic and threshold.
    """
    topic = DETECTOR_TOPIC.format(name=name)
    stats = tuple(
        SeriesDecl(f"{name}_{w.name}", w.dims, unit, f"{name} {statistic} on {w.name}", w.name)
        for w in watches
    )
    limits = tuple(
        SeriesDecl(
            f"{name}_{w.name}{THRESHOLD_SUFFIX}",
            w.dims,
            unit,
            f"{name} threshold on {w.name}",
            w.name,
        )
        for w in watches
    )
    return (
        ChannelDecl(topic, f"fdi.detector.{name}", stats),
        ChannelDecl(
            topic + THRESHOLD_TOPIC, f"fdi.detector.{name}{THRESHOLD_SUFFIX}", limits, True
        ),
    )


def statistic_channels(channel: ChannelDecl, joint_names: Sequence[str]) -> tuple[str, ...]:
    """The labels of a detector channel's statistic columns (:func:`channel_label`), in order.

    Args:
        channel: A detector's statistic channel (:func:`detector_channels`).
        joint_names: The robot's joint names, in joint-space order.
    """
    out: list[str] = []
    for s in channel.series:
        if s.dims:
            out += [channel_label(s.log_field, str(j)) for j in joint_names]
        else:
            out.append(channel_label(s.log_field, None))
    return tuple(out)


def declare_channel(channel: ChannelDecl, *, replace: bool = False) -> None:
    """Add a diagnosis channel (an observer's outputs) to the log and to :class:`Run`.

    Args:
        channel: The channel.
        replace: Replace a channel of the same topic (a detector's, see
            :func:`detector_channels`, re-declared for the run at hand).

    Raises:
        ValueError: If its topic, or one of its series names, is declared already.
    """
    old = DIAGNOSIS_CHANNELS.get(channel.topic)
    if old is not None and not replace:
        raise ValueError(f"diagnosis channel {channel.topic!r} is declared already")
    if old == channel:
        return
    if old is not None:
        if old.topic in {c.topic for c in _SHIPPED}:
            raise ValueError(f"diagnosis channel {old.topic!r} is shipped and stays")
        del DIAGNOSIS_CHANNELS[old.topic]
        _derive()
    taken = set(DIAGNOSIS_SERIES) | set(SERIES) | {f.name for f in fields(Run)}
    for s in channel.series:
        if s.name in taken:
            raise ValueError(f"diagnosis series {s.name!r} is declared already")
    DIAGNOSIS_CHANNELS[channel.topic] = channel
    _derive()


def withdraw_channel(topic: str) -> None:
    """Remove a channel added by :func:`declare_channel` (the shipped ones stay)."""
    if topic in {c.topic for c in _SHIPPED}:
        raise ValueError(f"diagnosis channel {topic!r} is shipped and stays")
    DIAGNOSIS_CHANNELS.pop(topic, None)
    _derive()


@dataclass(frozen=True)
class Event:
    """Something that happened at one instant of a run.

    Every field a program reads is typed; ``message`` is for people only.

    Attributes:
        time: Seconds from the start of the run.
        kind: Short machine-readable kind, e.g. ``"detection"``, ``"isolation"``,
            ``"fault_onset"``, ``"disturbance_onset"``, ``"limit_violation"``.
        joint: URDF name of the joint it concerns, or ``None`` when it concerns no
            single joint (a statistic over every joint, a payload, a reference step).
        value: The event's magnitude in its natural unit (0 when none): the decision
            statistic of a detection, the confidence of an isolation, a fault's size.
        message: Human-readable description.
        detector: The detector that raised a ``detection``; ``None`` for other kinds.
        channel: What the event acts on: for a detection the statistic column that
            alarmed (:func:`channel_label`, e.g. ``"residual:shoulder_pan_joint"``,
            a column of ``run.alarms[detector]``); for a disturbance its injection
            point (``"actuator"``, ``"sensor"``, ``"reference"``); for a fault its
            type (``"actuator_bias"``); for an isolation the isolated class
            (``"none"`` when not isolated); ``None`` otherwise.
        attempt: For an isolation, which one of its detection's window: 1, or 2 for the
            second attempt on a longer window after a first that named no class
            (:mod:`fdi.isolate.retry`); ``None`` for other kinds.
    """

    time: float
    kind: str
    joint: str | None = None
    value: float = 0.0
    message: str = ""
    detector: str | None = None
    channel: str | None = None
    attempt: int | None = None


#: The label of a channel of no single joint, and of "not isolated", in tables and CSVs.
NO_JOINT = "none"


def joint_name(names: Sequence[str], joint: int) -> str | None:
    """The URDF name of joint ``joint`` (from 1), or ``None`` for 0 (no single joint).

    Raises:
        ValueError: If ``joint`` is outside ``0..len(names)``.
    """
    if joint == 0:
        return None
    if not 1 <= joint <= len(names):
        raise ValueError(f"joint {joint} is not one of 1..{len(names)} ({', '.join(names)})")
    return str(names[joint - 1])


def joint_label(names: Sequence[str], joint: str | int | None) -> str:
    """A joint of ``run.metrics`` as its table label: the URDF name, or ``"none"``.

    ``joint`` is a name (or ``"none"``), as the metrics give it; a number from 1 (0 or
    ``None``: none), as logs of earlier versions give it, is named from ``names``.

    Raises:
        ValueError: If a number is outside ``0..len(names)``.
    """
    if isinstance(joint, str):
        return joint
    return joint_name(names, int(joint or 0)) or NO_JOINT


def channel_label(output: str, joint: str | None) -> str:
    """The label of a statistic column: ``"{output}:{joint}"``, or ``output`` for a scalar.

    ``channel_label("residual", "elbow_joint")`` is ``"residual:elbow_joint"``, the
    column of a cusum's ``run.alarms["cusum"]`` and the ``channel`` of its events.
    """
    return output if joint is None else f"{output}:{joint}"


@dataclass
class Run:
    """Arrays of one closed-loop run, sampled at every control step.

    Shapes: ``t`` is ``(n,)``; joint-space series are ``(n, nv)``; ``gains`` is
    ``(n, nv, 3)`` holding ``Kp, Ki, Kd`` per joint; ``ee_pos`` and ``ee_ref``
    are ``(n, 3)`` in metres in the world frame. Angles in rad, velocities in
    rad/s, torques in N·m.

    Attributes:
        name: Run name (scenario name plus a suffix for the controller).
        t: Time since the start of the run, s.
        q: True joint positions.
        v: True joint velocities.
        q_meas: Measured joint positions (noise, quantisation, sensor faults).
        v_meas: Measured joint velocities.
        q_ref: Reference joint positions (with any reference disturbance).
        v_ref: Reference joint velocities.
        a_ref: Reference joint accelerations.
        tau_cmd: Controller output.
        tau_applied: Torque acting on the plant (after actuator faults and
            saturation).
        gains: Controller gains ``Kp, Ki, Kd`` per joint and step.
        ee_pos: True end-effector position.
        ee_ref: Nominal end-effector reference (without reference disturbance).
        events: Events in time order.
        metadata: Scenario, seed, versions, and run notes (JSON-compatible).
        metrics: Scalar summaries (JSON-compatible).
        status: One of :data:`RUN_STATUSES`: ``"ok"``, ``"saturated"``,
            ``"chattering"`` or ``"diverged"``.
        path: The run's log file, when it was written.
        v_hat: The velocity estimate the controller read, rad/s (the held measured
            sample where the estimate was not valid), or ``None`` when it read none.
        labels: Ground-truth fault code per step and joint (0 healthy), or ``None``.
        tau_meas: The joint torque the observers read, N·m (motor current or torque
            sensor, :mod:`fdi.sim.torque_sensing`), or ``None`` when they read the
            command; held in memory only (the run log does not carry it).
        residual: Momentum-observer residual, N·m, or ``None``.
        d_hat: Kalman disturbance-torque estimate, N·m, or ``None``.
        d_std: Its standard deviation, N·m, or ``None``.
        nis: Kalman normalised innovation squared ``(n,)``, or ``None``.
        consistency: Kinematic consistency residual, rad/s, or ``None``.
        observed: The series of further declared diagnosis channels (a registered
            observer's outputs, each detector's statistic and threshold, see
            :func:`detector_channels`) by name; each also reads as an attribute
            (``run.lowpass``, ``run.cusum_residual``).
        alarm_flags: Each detector's alarms ``(n, channels)`` as it raised them (after
            its debounce and resets), by detector; labelled as :attr:`alarms`. Held
            in memory only (the run log does not carry them).
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_meas: np.ndarray
    v_meas: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    a_ref: np.ndarray
    tau_cmd: np.ndarray
    tau_applied: np.ndarray
    gains: np.ndarray
    ee_pos: np.ndarray
    ee_ref: np.ndarray
    events: list[Event] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    status: str = "ok"
    path: Path | None = None
    v_hat: np.ndarray | None = None
    labels: np.ndarray | None = None
    tau_meas: np.ndarray | None = None
    residual: np.ndarray | None = None
    d_hat: np.ndarray | None = None
    d_std: np.ndarray | None = None
    nis: np.ndarray | None = None
    consistency: np.ndarray | None = None
    observed: dict[str, np.ndarray] = field(default_factory=dict)
    alarm_flags: dict[str, np.ndarray] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:
        # only reached when normal lookup fails: a declared series kept in `observed`
        if name != "observed":
            observed = self.__dict__.get("observed", {})
            if name in observed or name in DIAGNOSIS_SERIES:
                return observed.get(name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def detectors(self) -> tuple[str, ...]:
        """Names of the detectors whose statistic the run carries (see :meth:`statistic`).

        In the order of the run's diagnosis settings (``metadata["diagnosis"]["detectors"]``),
        whatever order the channels were registered in; a detector the settings do not name
        comes after them, in channel order.
        """
        prefix = DETECTOR_TOPIC.format(name="")
        names = [
            c.topic[len(prefix) :]
            for c in DIAGNOSIS_CHANNELS.values()
            if c.topic.startswith(prefix)
            and not c.constant
            and c.series
            and c.series[0].name in self.observed
        ]
        diagnosis = self.metadata.get("diagnosis")
        settings = diagnosis.get("detectors") if isinstance(diagnosis, Mapping) else None
        named = list(settings) if isinstance(settings, Mapping | list | tuple) else []
        order = {name: k for k, name in enumerate(named) if isinstance(name, str)}
        return tuple(sorted(names, key=lambda n: order.get(n, len(order))))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The URDF names of the joints, in joint-space order (``metadata["joint_names"]``).

        ``joint1 .. jointN`` for a run whose metadata names none.
        """
        names = self.metadata.get("joint_names")
        if isinstance(names, list | tuple) and len(names) == self.nv:
            return tuple(str(n) for n in names)
        return tuple(f"joint{j}" for j in range(1, self.nv + 1))

    def joint_number(self, joint: str | None) -> int:
        """The index from 1 of the joint named ``joint`` (0 for ``None``: no single joint).

        Raises:
            ValueError: If the run has no joint of that name.
        """
        if joint is None:
            return 0
        names = self.joint_names
        if joint not in names:
            raise ValueError(f"run {self.name!r} has no joint {joint!r}; it has {', '.join(names)}")
        return names.index(joint) + 1

    def channels(self, detector: str) -> tuple[str, ...]:
        """The labels of a detector's statistic columns (:func:`channel_label`), in order.

        ``("residual:j1", ..., "consistency:j1", ...)`` for a detector on the momentum
        and consistency residuals, ``("nis",)`` for one on the Kalman NIS.

        Raises:
            KeyError: If the run carries no statistic of ``detector``.
        """
        return statistic_channels(self._detector_decl(detector, threshold=False), self.joint_names)

    @property
    def alarms(self) -> Alarms:
        """Each detector's alarms as it raised them, labelled: ``run.alarms["cusum"]``.

        A read-only mapping from detector name to a boolean :class:`pandas.DataFrame`,
        index ``t`` (s), one column per statistic channel (:meth:`channels`); its
        onsets (:func:`fdi.detect.events.alarm_onsets` with the diagnosis's
        ``min_separation``) are the run's ``detection`` events of that detector.
        """
        return Alarms(self)

    def statistic(self, detector: str) -> np.ndarray:
        """A detector's decision statistic ``(n, channels)``, its input's channels in order.

        Columns are labelled by :meth:`channels`.

        NaN before the detector watches (the observers' warm-up).

        Raises:
            KeyError: If the run carries no statistic of ``detector``.
        """
        return self._detector_series(detector, threshold=False)

    def threshold(self, detector: str) -> np.ndarray:
        """A detector's threshold ``(n, channels)`` at each step, in the statistic's unit.

        Raises:
            KeyError: If the run carries no statistic of ``detector``.
        """
        return self._detector_series(detector, threshold=True)

    def to_dataframe(self) -> Any:
        """The run's per-step series as one wide :class:`pandas.DataFrame` (:mod:`fdi.frames`)."""
        from fdi.frames import run_frame

        return run_frame(self)

    @classmethod
    def from_dataframe(cls, frame: Any) -> Run:
        """The run a :meth:`to_dataframe` frame holds (see :func:`fdi.frames.frame_run`)."""
        from fdi.frames import frame_run

        return frame_run(frame, cls, Event)

    def _detector_series(self, detector: str, *, threshold: bool) -> np.ndarray:
        decl = self._detector_decl(detector, threshold=threshold)
        parts = [self.observed[s.name] for s in decl.series]
        return np.concatenate([p[:, None] if p.ndim == 1 else p for p in parts], axis=1)

    def _detector_decl(self, detector: str, *, threshold: bool) -> ChannelDecl:
        topic = DETECTOR_TOPIC.format(name=detector) + (THRESHOLD_TOPIC if threshold else "")
        decl = DIAGNOSIS_CHANNELS.get(topic)
        if (
            decl is None
            or detector not in self.detectors
            or any(s.name not in self.observed for s in decl.series)
        ):
            raise KeyError(
                f"run {self.name!r} has no {'threshold' if threshold else 'statistic'} of "
                f"detector {detector!r}; it has {', '.join(self.detectors) or 'none'}"
            )
        return decl

    @property
    def n_steps(self) -> int:
        """Number of control steps."""
        return int(self.t.shape[0])

    @property
    def nv(self) -> int:
        """Number of joints."""
        return int(self.q.shape[1])

    @property
    def error(self) -> np.ndarray:
        """Joint tracking error ``q_ref - q`` (true state), rad, ``(n, nv)``."""
        return self.q_ref - self.q

    @property
    def ee_error(self) -> np.ndarray:
        """End-effector tracking error ``ee_ref - ee_pos``, m, ``(n, 3)``."""
        return self.ee_ref - self.ee_pos


class Alarms(Mapping[str, Any]):
    """A run's alarms by detector, each a labelled boolean frame (see :attr:`Run.alarms`)."""

    def __init__(self, run: Run) -> None:
        self._run = run

    def __getitem__(self, detector: str) -> Any:
        import pandas as pd

        flags = self._run.alarm_flags.get(detector)
        if flags is None:
            have = ", ".join(self._run.alarm_flags) or "none"
            raise KeyError(
                f"run {self._run.name!r} holds no alarms of detector {detector!r}; it has "
                f"{have} (alarms are kept in memory, a run read from its log has none)"
            )
        columns = pd.Index(self._run.channels(detector), name="channel")
        index = pd.Index(self._run.t, name="t")
        return pd.DataFrame(flags, index=index, columns=columns, copy=False)

    def __iter__(self) -> Iterator[str]:
        return iter(self._run.alarm_flags)

    def __len__(self) -> int:
        return len(self._run.alarm_flags)


#: Columns of :func:`events_frame`, in order.
EVENT_COLUMNS = ("run", "time", "kind", "detector", "joint", "channel", "value", "message")


def events_frame(runs: Run | Iterable[Run]) -> Any:
    """The events of ``runs``, one row each, in run then time order (long).

    Columns :data:`EVENT_COLUMNS`; ``joint`` is the URDF name, ``"none"`` for an event
    of no single joint; ``detector`` and ``channel`` are ``None`` where the event has
    none (see :class:`Event`).

    Returns:
        A :class:`pandas.DataFrame`.
    """
    import pandas as pd

    many: Iterable[Run] = [runs] if isinstance(runs, Run) else runs
    rows = [
        (run.name, e.time, e.kind, e.detector, e.joint or NO_JOINT, e.channel, e.value, e.message)
        for run in many
        for e in sorted(run.events, key=lambda e: e.time)
    ]
    frame = pd.DataFrame(rows, columns=list(EVENT_COLUMNS))
    return frame.astype({"time": np.float64, "value": np.float64})
