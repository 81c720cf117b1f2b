"""Which diagnosis outputs each detector watches, and fitting them all on fault-free series.

A detector of the registry (:mod:`fdi.detect.registry`) names the diagnosis outputs
it watches; :func:`detector_slots` lays them out channel-wise for a robot: a
per-joint output gives ``nv`` channels (joints ``1..nv``), a scalar one a single
channel (joint 0). The residual detectors thus watch ``2 nv`` channels, the
momentum residual (N·m) and then the kinematic consistency residual (rad/s) of
each joint (see :mod:`fdi.monitor.pipeline`); the χ² test the Kalman NIS.

:func:`calibrate_series` fits every detector of a :class:`DiagnosisSpec` on the
outputs of fault-free runs to the spec's false-alarm target, each with its
entry's fitting function. The first ``warmup`` seconds of each run (five
observer time constants, while the observers converge from their initial
state) are left out of the fit, and the loop's detectors watch only from then on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.fitting import calibrate
from fdi.detect.record import CalibrationTarget
from fdi.detect.registry import DETECTORS, DetectorContext, DetectorEntry
from fdi.errors import ConfigError, ShortDataError
from fdi.monitor.spec import DiagnosisSpec
from fdi.observers.registry import OBSERVERS
from fdi.records import CONSISTENCY_CHANNEL, SeriesDecl, channel_label

__all__ = [
    "CONSISTENCY",
    "DetectorSlot",
    "calibrate_series",
    "channel_quanta",
    "detector_slots",
    "diagnosis_outputs",
    "stack",
    "warmup_steps",
]

#: The diagnosis's own output besides its observers': the kinematic consistency
#: residual per joint, rad/s (see :mod:`fdi.monitor.pipeline`; logged on
#: ``/residual/consistency``, :data:`fdi.records.CONSISTENCY_CHANNEL`).
CONSISTENCY = CONSISTENCY_CHANNEL.series[0]


def diagnosis_outputs(spec: DiagnosisSpec) -> dict[str, SeriesDecl]:
    """Every output of the diagnosis ``spec`` runs, by name: its observers' and the consistency."""
    out = {s.name: s for name in spec.observers for s in OBSERVERS.get(name).outputs}
    out[CONSISTENCY.name] = CONSISTENCY
    return out


def warmup_steps(spec: DiagnosisSpec, dt: float) -> int:
    """Steps before the detectors watch: five momentum-observer time constants ``5 / K``.

    With the model adaptation on, at least its ``settle`` time (the estimate
    converges from 0 meanwhile, :mod:`fdi.monitor.adaptation`).
    """
    steps = int(math.ceil(5.0 / spec.momentum_gain / dt))
    if spec.adaptation.enabled:
        steps = max(steps, int(math.ceil(spec.adaptation.settle / dt)))
    return steps


@dataclass(frozen=True)
class DetectorSlot:
    """One detector of a diagnosis, laid out for a robot.

    Attributes:
        name: Its name (the kind).
        entry: Its table entry.
        config: Its uncalibrated configuration (the threshold is fitted).
        joints: Joint of each input channel (0: a scalar output).
        channel_names: Name of each input channel (recorded in its calibration).
    """

    name: str
    entry: DetectorEntry
    config: Any
    joints: tuple[int, ...]
    channel_names: tuple[str, ...]

    @property
    def channels(self) -> int:
        """Input channels."""
        return len(self.joints)

    def channel_labels(self, joint_names: tuple[str, ...]) -> tuple[str, ...]:
        """The label of each input channel (:func:`fdi.records.channel_label`).

        ``"residual:<joint>"`` per joint of a per-joint output, the output's name for a
        per-step one (``"nis"``); the columns of ``run.alarms[name]``.
        """
        out: list[str] = []
        for output in self.entry.watches:
            if self.joints[len(out)] == 0:
                out.append(channel_label(output, None))
            else:
                out += [channel_label(output, j) for j in joint_names]
        return tuple(out)


def detector_slots(
    spec: DiagnosisSpec, nv: int, joint_names: tuple[str, ...] = ()
) -> list[DetectorSlot]:
    """Every detector of ``spec`` with its configuration and channels on ``nv`` joints.

    Raises:
        ConfigError: If a detector watches an output the diagnosis does not have.
    """
    names = tuple(joint_names) or tuple(f"joint{j}" for j in range(1, nv + 1))
    ctx = DetectorContext(nv=nv, window=spec.chi2_window)
    outputs = diagnosis_outputs(spec)
    out = []
    for i, name in enumerate(spec.detector_names):
        entry = DETECTORS.get(name)
        joints: list[int] = []
        labels: list[str] = []
        for output in entry.watches:
            decl = outputs.get(output)
            if decl is None:
                raise ConfigError(
                    f"detector {name!r} watches {output!r}, which the diagnosis does not "
                    f"output; it has {', '.join(outputs)}",
                    key=f"detectors[{i}]",
                )
            if decl.dims == ():
                joints.append(0)
                labels.append("all")
            else:
                joints += range(1, nv + 1)
                labels += names if output == "residual" else [f"{j}/{output}" for j in names]
        config = entry.make_config(ctx, spec.detector_options(name), key=f"detectors[{i}]")
        out.append(DetectorSlot(name, entry, config, tuple(joints), tuple(labels)))
    return out


def stack(slot: DetectorSlot, series: Mapping[str, np.ndarray]) -> np.ndarray:
    """The detector's input ``(n, B, channels)`` from output series ``(n, B, nv)`` / ``(n, B)``."""
    parts = [
        series[o][:, :, None] if series[o].ndim == 2 else series[o] for o in slot.entry.watches
    ]
    return np.concatenate(parts, axis=2)


def channel_quanta(
    spec: DiagnosisSpec, slot: DetectorSlot, nv: int, dt: float, sensors: Mapping[str, float]
) -> tuple[float, ...]:
    """Quantisation step of each input channel of ``slot``, in its unit (0: not quantised).

    The consistency residual's position increment over one period is a whole
    number of encoder steps ``h = 2π / encoder_counts_per_rev``, so the residual
    moves on steps of ``h / dt`` rad/s; the observers' outputs filter the counts
    and are not quantised.
    """
    counts = float(sensors.get("encoder_counts_per_rev", 0.0))
    step = 2.0 * math.pi / counts / dt if counts > 0 else 0.0
    outputs = diagnosis_outputs(spec)
    out: list[float] = []
    for output in slot.entry.watches:
        width = 1 if outputs[output].dims == () else nv
        out += [step if output == CONSISTENCY.name else 0.0] * width
    return tuple(out)


def calibrate_series(
    spec: DiagnosisSpec,
    series: Mapping[str, np.ndarray],
    *,
    dt: float,
    robot: str,
    joint_names: tuple[str, ...],
    fingerprint: str,
    source: str = "",
    sensors: Mapping[str, float] | None = None,
) -> CalibrationSet:
    """Fit every detector of ``spec`` on fault-free diagnosis outputs.

    Args:
        spec: The diagnosis settings.
        series: Output name -> its series from fault-free runs (``(n, B, nv)`` per
            joint, ``(n, B)`` per step; see :func:`diagnosis_outputs`), at least
            every output a detector watches.
        dt: Control period, s.
        robot: Robot name.
        joint_names: Name of each joint.
        fingerprint: The scenario family's fingerprint.
        source: Description of the runs, recorded.
        sensors: The runs' sensor model (the ``[sensors]`` table as numbers), recorded
            so that the set is refused on another one.
    """
    k0 = warmup_steps(spec, dt)
    n = next(iter(series.values())).shape[0]
    if n <= k0 + 10:
        raise ShortDataError(
            f"runs of {n} steps are too short to calibrate after the {k0}-step observer warm-up",
            key="duration",
        )
    nv = len(joint_names)
    target = CalibrationTarget(false_alarms_per_hour=spec.calibration_rate, tail=spec.tail)
    warm = {name: s[k0:] for name, s in series.items()}
    detectors = {}
    for slot in detector_slots(spec, nv, joint_names):
        if slot.entry.fit is None:
            detectors[slot.name] = calibrate(
                stack(slot, warm),
                slot.config,
                dt=dt,
                target=target,
                robot=robot,
                joint_names=slot.channel_names,
                source=source,
                quantum=channel_quanta(spec, slot, nv, dt, sensors or {}),
            )
            continue
        detectors[slot.name] = slot.entry.fit(
            stack(slot, warm),
            slot.config,
            dt=dt,
            target=target,
            robot=robot,
            joint_names=slot.channel_names,
            source=source,
            quantum=channel_quanta(spec, slot, nv, dt, sensors or {}),
        )
    return CalibrationSet(
        robot=robot,
        dt=dt,
        nv=nv,
        fingerprint=fingerprint,
        detectors=detectors,
        sensors=dict(sensors or {}),
    )
