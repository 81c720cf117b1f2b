"""The outputs of a recording's diagnosis: a run log like a simulated run's, and events.csv.

``diagnosis.mcap`` is a run log (:func:`fdi.io.write_run`) that
:func:`fdi.io.load_run`, :mod:`fdi.analysis` and Foxglove read like a simulated
run's: the recorded joint states (``q_meas``, ``v_meas``; see
:func:`fdi.ros2.nominal.recording_run`), the torque input, every observer output, each
detector's statistic and threshold (``/detector/<name>`` and
``.../threshold``), the detection and isolation events, the detectors'
calibration in ``metadata["diagnosis"]`` (so :mod:`fdi.analysis.replay`
replays them; ``nominal_until_s``: the end of the part of this recording declared
fault-free and calibrated on, ``None`` with a nominal recording), and the 3D
scene (``/tf``, ``/robot_description``). Its times
are seconds from the recording's first header stamp. ``events.csv`` has one
row per event: time, kind, detector, joint, value, message. The log has no
``scenario`` and no fault labels (a recording's ground truth is unknown), so
:func:`fdi.analysis.dataset_report.write_report` counts its alarms and does not score them.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any

import numpy as np

from fdi._output import check_folder, replacing
from fdi.detect.registry import DETECTORS
from fdi.io import write_run
from fdi.monitor.wiring import diagnosis_outputs, warmup_steps
from fdi.records import NO_JOINT, Run, declare_channel, detector_channels
from fdi.ros2.diagnose import RecordingDiagnosis
from fdi.ros2.nominal import recording_run
from fdi.sim.scene import scene_batches

__all__ = ["LOG_NAME", "EVENTS_NAME", "diagnosis_run", "write_outputs"]

#: File names in the output folder.
LOG_NAME, EVENTS_NAME = "diagnosis.mcap", "events.csv"


def _settings(res: RecordingDiagnosis) -> dict[str, Any]:
    """The detectors as calibrated, as :func:`fdi.sim.assemble.make_run` records them."""
    spec, cal = res.settings.diagnosis, res.calibration
    detectors = cal.run_settings(spec.detector_names)
    return {
        "primary": spec.primary,
        "momentum_gain": spec.momentum_gain,
        "chi2_window": spec.chi2_window,
        "min_separation": spec.min_separation,
        "warmup_steps": res.watch_from,
        "observer_warmup_steps": warmup_steps(spec, res.dt),
        "calibration": cal.fingerprint,
        "nominal": res.nominal_source,
        # [0, nominal_until_s) of this recording was declared fault-free and calibrated on
        "nominal_until_s": res.nominal_steps * res.dt if res.nominal_steps else None,
        "noise": {
            "position_std": list(np.atleast_1d(res.noise.position_std).astype(float)),
            "velocity_std": list(np.atleast_1d(res.noise.velocity_std).astype(float)),
        },
        "identified": None
        if res.model is None  # a given fit on the nominal model
        else {
            "viscous": list(res.model.viscous),
            "coulomb": list(res.model.coulomb),
            "rms_before": list(res.model.report.rms_before),
            "rms_after": list(res.model.report.rms_after),
        },
        "detectors": detectors,
    }


def _detector_series(res: RecordingDiagnosis) -> dict[str, np.ndarray]:
    """Each detector's statistic and threshold split by watched output, declared for the log."""
    spec, nv, n = res.settings.diagnosis, res.robot.nv, res.recording.n
    decls = diagnosis_outputs(spec)
    out: dict[str, np.ndarray] = {}
    for name in spec.detector_names:
        entry = DETECTORS.get(name)
        watched = tuple(decls[o] for o in entry.watches)
        channel, limit = detector_channels(name, watched, entry.statistic, entry.unit)
        declare_channel(channel, replace=True)
        declare_channel(limit, replace=True)
        stat, h = res.detections.statistics[name], res.detections.thresholds[name]
        col = 0
        for w, s_decl, h_decl in zip(watched, channel.series, limit.series, strict=True):
            width = 1 if w.dims == () else nv
            cols = slice(col, col + width)
            s, lim = stat[:, cols], np.broadcast_to(h[cols], (n, width))
            out[s_decl.name] = s[:, 0] if w.dims == () else s
            out[h_decl.name] = np.array(lim[:, 0] if w.dims == () else lim)
            col += width
    return out


def diagnosis_run(res: RecordingDiagnosis, name: str = "diagnosis") -> Run:
    """The diagnosis as a :class:`~fdi.records.Run` (see the module docstring)."""
    rec, robot = res.recording, res.robot
    run = recording_run(rec, robot, res.tau, name=name)
    for key, s in res.series.items():
        if key in ("residual", "d_hat", "d_std", "nis", "consistency"):
            setattr(run, key, s)
        else:
            run.observed[key] = s
    run.observed.update(_detector_series(res))
    run.labels = None
    names = res.robot.joint_names
    events = [d.to_event(names) for d in res.detections.events]
    events += [i.to_event(names) for i in res.isolations]
    run.events = sorted(events, key=lambda e: e.time)
    run.metadata["diagnosis"] = _settings(res)
    run.metrics = {
        "status": "ok",
        "dt_s": rec.dt,
        "duration_s": rec.n * rec.dt,
        "detections": len(res.detections.events),
        "isolations": len(res.isolations),
        "lost_points": rec.counts.lost_points,
        "seconds": dict(res.seconds),
    }
    return run


def _write_events_csv(run: Run, primary: str, path: Path) -> Path:
    """``events.csv``: the run's detections and isolations (by ``primary``), in time order."""
    with replacing(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(("time_s", "kind", "detector", "joint", "value", "message"))
        for e in run.events:
            detector = e.detector if e.kind == "detection" else primary
            joint = e.joint or NO_JOINT
            w.writerow((f"{e.time:.6f}", e.kind, detector, joint, f"{e.value:.6g}", e.message))
    return path


def write_outputs(res: RecordingDiagnosis, out: str | os.PathLike[str]) -> dict[str, Path]:
    """Write ``diagnosis.mcap`` and ``events.csv`` into the folder ``out`` (created).

    Returns:
        ``{"log": ..., "events": ...}``, the files written.
    """
    folder = check_folder(out)
    run = diagnosis_run(res)
    log = write_run(run, folder / LOG_NAME, extra=scene_batches(run, res.robot))
    primary = res.settings.diagnosis.primary
    return {"log": log, "events": _write_events_csv(run, primary, folder / EVENTS_NAME)}
