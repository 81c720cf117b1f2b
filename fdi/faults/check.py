"""Conformance check of a fault kind, in the spirit of Gymnasium's ``check_env``.

:func:`check_fault_kind` builds an example fault of the kind (its default size,
its grid keys) on a robot and drives a :class:`~fdi.faults.FaultSchedule` over
synthetic signals, open loop: positions ``q = 0.3 sin(2 pi t + j)``, velocities
``v = 0.6 pi cos(2 pi t + j)`` and a command ``tau_cmd = tau_max,j sin(4 pi t + j)``
(rad, rad/s, N·m; ``j`` from 0). The *injected series* are what the schedule
returns for them at every step: the measured signals, the delivered, external
and friction torques, the payload mass and the labels. It checks that

- the declared keys are accepted, an unknown key is refused naming it and the
  valid keys, and the command-line form round-trips;
- the default size validates against the robot;
- the labels carry the pinned code on the fault's joints during the window and
  0 elsewhere, and ``fault_type_of_code`` gives the kind back;
- the fault changes an injected series in its window and none outside it;
- the same seed gives the same series (bit for bit);
- a row's series are the same alone as in a batch of 3 (with a healthy row and
  a row with another fault of the kind);
- the class is the one ``fdi faults`` prints.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from fdi.errors import ConfigError
from fdi.faults.kinds import FaultKind
from fdi.faults.parse import fault_from_dict, format_fault, parse_fault
from fdi.faults.schedule import FaultSchedule
from fdi.faults.sizing import fault_size
from fdi.faults.spec import FaultSpec, fault_kind, fault_type_of_code
from fdi.faults.validate import validate_faults
from fdi.robot import Robot

__all__ = ["check_fault_kind", "example_fault", "injected_series"]

_DT = 1e-3
_STEPS = 400
_ONSET, _DURATION = 0.1, 0.2  # s


def example_fault(
    kind: FaultKind | str, robot: Robot, *, t: float = _ONSET, joint: int = 1
) -> FaultSpec:
    """A fault of the kind at its default size: onset ``t`` s, 0.2 s long unless its grid says.

    Args:
        kind: The kind, its type or its name.
        robot: The robot it is sized for.
        t: Onset, s.
        joint: Joint (from 1) of a kind acting on a joint.

    Raises:
        ConfigError: When a required key has no value (a kind gives one in its ``grid``).
    """
    k = kind if isinstance(kind, FaultKind) else fault_kind(kind)
    table: dict[str, Any] = {"type": k.name, "t": t, "duration": _DURATION, **k.grid}
    if k.target == "joint":
        table["joint"] = joint
    if k.size is not None and k.default_size is not None:
        sjoint = tool_joint_of(robot) if k.target == "link" else joint
        size = fault_size(k.name, k.default_size, robot, sjoint)
        table[k.size.key] = float(f"{size:.12g}")
    for name in k.keys_of(required=True):
        if name not in table:
            raise ConfigError(
                f"required key {name!r} has no example value; give one in the kind's grid",
                key="grid",
                source=f"fault kind {k.name!r}",
            )
    return fault_from_dict(table, source=f"fault kind {k.name!r}")


def injected_series(
    robot: Robot, rows: list[list[FaultSpec]], seeds: list[int], n_steps: int = _STEPS
) -> dict[str, np.ndarray]:
    """What a schedule of these rows returns for the synthetic signals: name -> ``(n, B, ...)``."""
    schedule = FaultSchedule(robot, rows, dt=_DT, n_steps=n_steps, seeds=seeds)
    b, nv = len(rows), robot.nv
    phase = np.arange(nv)[None, :] + np.zeros((b, 1))
    effort = np.where(np.isfinite(robot.effort_max), robot.effort_max, 100.0)
    names = ("q_meas", "v_meas", "tau", "external", "friction", "payload_kg", "labels")
    out: dict[str, list[np.ndarray]] = {n: [] for n in names}
    for k in range(n_steps):
        t = k * _DT
        q = 0.3 * np.sin(2 * np.pi * t + phase)
        v = 0.6 * np.pi * np.cos(2 * np.pi * t + phase)
        tau_cmd = effort * np.sin(4 * np.pi * t + phase)
        y_q, y_v = schedule.sensor(q, v, k)
        values = (
            y_q,
            y_v,
            schedule.actuator(tau_cmd, k),
            schedule.external(q, k),
            schedule.friction(v, k),
            schedule.payload_kg(k),
            schedule.labels(k),
        )
        for n, x in zip(names, values, strict=True):
            out[n].append(x)
    return {n: np.array(x) for n, x in out.items()}


def check_fault_kind(kind: FaultKind | str, robot: Robot | None = None) -> None:
    """Check that a registered fault kind behaves as the schedule and the datasets expect.

    Args:
        kind: The kind, its type or its name (it must be registered).
        robot: The robot to check it on (default ``arm2dof``).

    Raises:
        ConfigError: On the first failed check; ``key`` names it (``keys``,
            ``default_size``, ``labels``, ``window``, ``determinism``,
            ``batch_invariance``, ``class``), the message says what differed.
    """
    k = kind if isinstance(kind, FaultKind) else fault_kind(kind)
    robot = robot if robot is not None else Robot.load("arm2dof")
    src = f"fault kind {k.name!r}"

    def fail(check: str, message: str) -> ConfigError:
        return ConfigError(message, key=check, source=src)

    # keys: the example parses, round-trips, and a key the kind does not declare is refused
    try:
        spec = example_fault(k, robot)
    except ConfigError as e:
        raise fail("default_size", f"the example at the default size is refused: {e}") from e
    if parse_fault(format_fault(spec)) != spec:
        raise fail("keys", f"{format_fault(spec)!r} does not parse back to the same fault")
    _check_unknown_keys(k, spec, fail)
    # default size: valid on the robot and the run
    try:
        (resolved,) = validate_faults([spec], robot, duration=_STEPS * _DT, dt=_DT)
    except ConfigError as e:
        raise fail("default_size", f"the example does not validate on {robot.name!r}: {e}") from e
    if fault_type_of_code(k.code) != k.name:
        raise fail("labels", f"fault_type_of_code({k.code}) is not {k.name}")
    # labels: the pinned code on the fault's joints in the window, 0 elsewhere
    alone = injected_series(robot, [[spec]], [7])
    want = np.zeros((_STEPS, robot.nv), dtype=alone["labels"].dtype)
    want[resolved.k_start : resolved.k_end, list(resolved.label_joints)] = k.code
    if not np.array_equal(alone["labels"][:, 0], want):
        bad = np.argwhere(alone["labels"][:, 0] != want)[0]
        raise fail(
            "labels",
            f"step {bad[0]}, joint {bad[1] + 1}: label {alone['labels'][bad[0], 0, bad[1]]}, "
            f"expected {want[bad[0], bad[1]]} (code {k.code} in steps "
            f"[{resolved.k_start}, {resolved.k_end}) on joints "
            f"{[j + 1 for j in resolved.label_joints]})",
        )
    # window: an effect in the window, none outside it
    healthy = injected_series(robot, [[]], [7])
    inside = np.zeros(_STEPS, dtype=bool)
    inside[resolved.k_start : resolved.k_end] = True
    changed = np.zeros(_STEPS, dtype=bool)
    for name, x in alone.items():
        if name != "labels":
            diff = ~_same(x[:, 0], healthy[name][:, 0])
            changed |= diff.reshape(_STEPS, -1).any(axis=1)
    if not changed[inside].any():
        raise fail("window", "the fault changes no injected series in its window")
    if changed[~inside].any():
        step = int(np.flatnonzero(changed & ~inside)[0])
        raise fail("window", f"the fault changes an injected series at step {step}, outside "
                   f"its window [{resolved.k_start}, {resolved.k_end})")  # fmt: skip
    # determinism and batch invariance
    again = injected_series(robot, [[spec]], [7])
    for name, x in alone.items():
        if not _same(x, again[name]).all():
            raise fail("determinism", f"two runs with seed 7 differ in {name}")
    other = dataclasses.replace(spec, t=0.05)
    batch = injected_series(robot, [[other], [spec], []], [11, 7, 5])
    for name, x in alone.items():
        if not _same(x[:, 0], batch[name][:, 1]).all():
            raise fail("batch_invariance", f"{name} of the row differs alone and in a batch of 3")
    # class: as fdi faults prints it
    if k.describe().split(";")[0] != k.fault_class.value:
        raise fail("class", f"fdi faults prints {k.describe()!r}, the class is {k.fault_class}")


def _check_unknown_keys(k: FaultKind, spec: FaultSpec, fail: Any) -> None:
    table = spec.to_dict()
    declared = set(k.keys_of(required=True)) | set(k.keys_of(required=False))
    undeclared = sorted(f.name for f in dataclasses.fields(FaultSpec) if f.name not in declared)
    for name in ["not_a_fault_key"] + undeclared[:1]:
        try:
            fault_from_dict({**table, name: 1.0}, key="fault")
        except ConfigError as e:
            if e.key != f"fault.{name}" or not all(key in e.detail for key in declared):
                raise fail("keys", f"the error for {name!r} names {e.key!r}: {e.detail}") from e
        else:
            raise fail("keys", f"a key the kind does not declare is accepted: {name!r}")


def _same(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise equality, NaN equal to NaN."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind != "f":
        return a == b
    return (a == b) | (np.isnan(a) & np.isnan(b))


def tool_joint_of(robot: Robot) -> int:
    """Joint (from 1) that carries the end-effector frame."""
    parent = int(robot.model.frames[robot.ee_frame_id].parentJoint)
    return int(robot.model.joints[parent].idx_v) + 1
