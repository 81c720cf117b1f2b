"""The ``/diagnostics`` and ``/fdi/ground_truth`` messages of an exported bag.

``/diagnostics`` carries what the arm's diagnosis would publish live, as a
``diagnostic_updater`` does: the state at a fixed rate for the whole run, each
message at the worst level since the one before, so that no alarm between two
messages is lost and monitoring tools never mark the diagnosis stale:

- ``fdi/diagnosis``: OK while the primary detector is quiet, WARN when it alarmed
  in the period and nothing is isolated to a joint, ERROR when it alarmed with an
  isolation to a joint in the current episode (an episode ends with a quiet
  period); the isolation's text is the message, its key ``joint`` the isolated
  joint's URDF name (``"none"``, :data:`fdi.records.NO_JOINT`, for none);
- ``fdi/joint/<name>``: ERROR on the isolated joint in such a period, OK otherwise;

and one status per diagnosis event at its own time (detections and isolations
to no joint WARN, isolations to a joint ERROR, the rest OK; key ``joint`` as
above). The injected
faults are ground truth, which a real arm's bag does not carry: they go to
``/fdi/ground_truth`` (per joint the fault label at the start and at every
change, ERROR while a fault is active; the fault onset and end events).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from fdi.analysis.alarm_state import in_alarm
from fdi.records import NO_JOINT, Event, Run

__all__ = ["ERROR", "OK", "TRUTH_EVENTS", "WARN", "diagnosis_messages", "ros_header"]

#: ``diagnostic_msgs/msg/DiagnosticStatus`` levels.
OK, WARN, ERROR = 0, 1, 2

#: Event kinds of the injected faults (ground truth, not the diagnosis).
TRUTH_EVENTS = ("fault_onset", "fault_end")

#: A message builder: the bag's type store's ``types`` -> the message.
Builder = Callable[[Any], Any]
#: One ``DiagnosticStatus``: level, name, message and its key -> value pairs.
_Status = tuple[int, str, str, dict[str, str]]


def diagnosis_messages(
    run: Run, names: tuple[str, ...], stamps: np.ndarray, every: int
) -> dict[int, list[tuple[str, Builder]]]:
    """Per step index, ``(topic, builder)`` of the diagnostics messages published there.

    Args:
        run: The run exported.
        names: Its joints' names.
        stamps: ``(n,)`` log times of its steps, ns.
        every: Steps between two ``/diagnostics`` state messages (at least 1).

    Returns:
        Step index -> messages, ``/diagnostics`` before ``/fdi/ground_truth``.
    """
    out: dict[int, list[tuple[str, Builder]]] = {}
    t = np.asarray(run.t, dtype=np.float64)
    hw = str(run.metadata.get("robot", ""))

    def at(time: float) -> int:
        return min(int(np.searchsorted(t, time - 1e-12)), len(t) - 1)

    for i, builder in _states(run, names, stamps, every, at, hw):
        out.setdefault(i, []).append(("/diagnostics", builder))
    for i, builder in _labels(run, names, stamps, hw):
        out.setdefault(i, []).append(("/fdi/ground_truth", builder))
    for event in run.events:  # a topic's events after its states or labels
        i = at(event.time)
        topic = "/fdi/ground_truth" if event.kind in TRUTH_EVENTS else "/diagnostics"
        out.setdefault(i, []).append((topic, _event_array(int(stamps[i]), event, names, hw)))
    return {i: sorted(msgs, key=lambda m: m[0] != "/diagnostics") for i, msgs in out.items()}


def _alarm_steps(run: Run, at: Callable[[float], int]) -> np.ndarray:
    """``(n,)`` booleans: the primary detector over its threshold (detections when not logged)."""
    primary = (run.metadata.get("diagnosis") or {}).get("primary")
    alarm = in_alarm(run, str(primary)) if primary else None
    if alarm is not None:
        return alarm
    out = np.zeros(len(run.t), dtype=bool)
    for e in run.events:
        if e.kind == "detection":
            out[at(e.time)] = True
    return out


def _states(
    run: Run,
    names: tuple[str, ...],
    stamps: np.ndarray,
    every: int,
    at: Callable[[float], int],
    hw: str,
) -> list[tuple[int, Builder]]:
    """The state messages: every ``every`` steps and at the last, worst level of the period."""
    n = len(run.t)
    alarm = _alarm_steps(run, at)
    isolations = sorted(
        (
            (at(e.time), e)
            for e in run.events
            if e.kind == "isolation" and _joint_name(e.joint, names)
        ),
        key=lambda p: p[0],
    )
    rows = list(range(0, n, every))
    if rows[-1] != n - 1:
        rows.append(n - 1)
    out: list[tuple[int, Builder]] = []
    episode: Event | None = None  # the isolation of the alarm episode under way
    start = 0
    for row in rows:
        in_period = [e for i, e in isolations if start <= i <= row]
        alarmed = bool(alarm[start : row + 1].any()) or bool(in_period)
        if in_period:
            episode = in_period[-1]
        if not alarmed:
            episode = None
        out.append((row, _state_array(int(stamps[row]), alarmed, episode, names, hw)))
        start = row + 1
    return out


def _joint_name(joint: str | None, names: tuple[str, ...]) -> str:
    """An event's joint as one of the run's URDF names, ``""`` for none or a name it lacks."""
    return joint if joint is not None and joint in names else ""


def _state_array(
    stamp: int, alarmed: bool, isolation: Event | None, names: tuple[str, ...], hw: str
) -> Builder:
    where = _joint_name(isolation.joint, names) if isolation is not None else ""
    if not alarmed:
        level, text = OK, "no alarm"
    elif isolation is None:
        level, text = WARN, "alarm, not isolated"
    else:
        level, text = ERROR, isolation.message
    joints: list[_Status] = []
    for n in names:
        hit = level == ERROR and n == where
        joints.append((ERROR if hit else OK, f"fdi/joint/{n}", "isolated" if hit else "ok", {}))
    return _array(
        stamp, hw, [(level, "fdi/diagnosis", text, {"joint": where or NO_JOINT}), *joints]
    )


def _labels(
    run: Run, names: tuple[str, ...], stamps: np.ndarray, hw: str
) -> list[tuple[int, Builder]]:
    """Per joint the ground-truth label, at the start and at every change."""
    if run.labels is None:
        return []
    from fdi.faults.registry import decode_labels

    labels = np.asarray(run.labels)
    kinds = decode_labels(labels, run.metadata.get("fault_codes"))
    change = np.ones(len(labels), dtype=bool)
    change[1:] = np.any(labels[1:] != labels[:-1], axis=1)
    out = []
    for i in np.flatnonzero(change).tolist():
        row = [(names[j], int(labels[i, j]), str(kinds[i, j])) for j in range(len(names))]
        out.append((i, _label_array(int(stamps[i]), row, hw)))
    return out


def _label_array(stamp: int, row: list[tuple[str, int, str]], hw: str) -> Builder:
    statuses = [
        (ERROR if code else OK, f"fdi/fault/{joint}", kind, {"code": str(code)})
        for joint, code, kind in row
    ]
    return _array(stamp, hw, statuses)


def _event_array(stamp: int, event: Event, names: tuple[str, ...], hw: str) -> Builder:
    joint = _joint_name(event.joint, names)
    level = {"detection": WARN, "isolation": ERROR if joint else WARN}.get(event.kind, OK)
    values = {
        "time": repr(float(event.time)),
        "joint": joint or NO_JOINT,
        "value": repr(float(event.value)),
    }
    return _array(stamp, hw, [(level, f"fdi/event/{event.kind}", event.message, values)])


def _array(stamp: int, hw: str, statuses: list[_Status]) -> Builder:
    """A ``DiagnosticArray`` of ``(level, name, message, key -> value)`` statuses at ``stamp``."""

    def build(T: Any) -> Any:
        status, kv = T["diagnostic_msgs/msg/DiagnosticStatus"], T["diagnostic_msgs/msg/KeyValue"]
        return T["diagnostic_msgs/msg/DiagnosticArray"](
            header=ros_header(T, stamp),
            status=[
                status(
                    level=level,
                    name=name,
                    message=message,
                    hardware_id=hw,
                    values=[kv(key=k, value=v) for k, v in values.items()],
                )
                for level, name, message, values in statuses
            ],
        )

    return build


def ros_header(T: Any, stamp_ns: int, frame: str = "") -> Any:
    """A ``std_msgs/msg/Header`` stamped ``stamp_ns`` (ns since the epoch) in ``frame``."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
    )
