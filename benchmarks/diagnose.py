"""Cost of ``fdi diagnose`` on a long recording; prints JSON, asserts nothing about time.

Run: ``.venv/bin/python benchmarks/diagnose.py [--minutes 10] [--rate 500] [--robot panda]``.

Writes a bag folder with rosbags' writer: ``sensor_msgs/msg/JointState`` of the
Panda (7 joints, plus its two finger joints, which the diagnosis ignores) at
500 Hz, header stamps with ±150 µs jitter and 1 % of the messages dropped, for
10 minutes (300,000 time steps, 2.1 M joint samples). The motion is a sum of
sines per joint; the effort is the arm's inverse dynamics plus viscous and
Coulomb friction (of the identification's model class, ``tanh(v / v_s)``), less
an external step of 2 N·m on joint 4 from 400 s to 401 s; positions and
velocities carry white noise (2e-5 rad, 1e-3 rad/s).
Then times :func:`fdi.ros2.diagnose.diagnose` end to end from the bag's path
(``--nominal-until`` 120 s: identification, calibration on the first two minutes,
observers, detectors and isolation over all of it) and the writing of its
outputs, and reports the stages.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from ros2_read import STAMP0, write_joint_states

from fdi.analysis.dataset_report import write_report
from fdi.identify import DEFAULT_V_S
from fdi.robot import Robot
from fdi.ros2.diagnose import diagnose
from fdi.ros2.diagnosis_log import write_outputs

FAULT = (400.0, 401.0, 3, 2.0)  # t0 s, t1 s, joint index, N·m


def motion(robot: Robot, t: np.ndarray, seed: int) -> tuple[np.ndarray, ...]:
    """``q, v, effort (n, nv)``: sines about the neutral pose, inverse dynamics + friction."""
    rng = np.random.default_rng(seed)
    nv = robot.nv
    lo, hi = np.asarray(robot.q_min, float), np.asarray(robot.q_max, float)
    mid = 0.5 * (lo + hi)
    amp = 0.25 * np.minimum(hi - lo, 2.0)
    w = rng.uniform(0.3, 1.2, (2, nv))
    phase = rng.uniform(0, 2 * np.pi, (2, nv))
    arg = [w[i] * t[:, None] + phase[i] for i in range(2)]
    q = mid + amp * (0.6 * np.sin(arg[0]) + 0.4 * np.sin(arg[1]))
    v = amp * (0.6 * w[0] * np.cos(arg[0]) + 0.4 * w[1] * np.cos(arg[1]))
    a = -amp * (0.6 * w[0] ** 2 * np.sin(arg[0]) + 0.4 * w[1] ** 2 * np.sin(arg[1]))
    tau = np.empty_like(q)
    step = 20_000
    for s in range(0, len(t), step):
        tau[s : s + step] = robot.inverse_dynamics(
            q[s : s + step], v[s : s + step], a[s : s + step]
        )
    effort_max = np.asarray(robot.effort_max, float)
    tau += 0.02 * effort_max * v + 0.03 * effort_max * np.tanh(v / DEFAULT_V_S)
    t0, t1, j, size = FAULT
    on = (t >= t0) & (t < t1)
    tau[on, j] -= size  # tau_motor = ID(q, v, a) + friction - tau_ext
    q_meas = q + rng.normal(0, 2e-5, q.shape)
    v_meas = v + rng.normal(0, 1e-3, v.shape)
    return q_meas, v_meas, tau


def write_bag(folder: Path, robot: Robot, minutes: float, rate: float, seed: int = 0) -> int:
    """The bag (:func:`ros2_read.write_joint_states`). Returns messages written."""
    names = [*robot.joint_names, "panda_finger_joint1", "panda_finger_joint2"]
    k, nv = len(names), robot.nv
    rng = np.random.default_rng(seed)
    n_all = int(minutes * 60 * rate)
    keep = rng.random(n_all) >= 0.01  # 1 % dropped
    t_nom = np.arange(n_all)[keep] / rate
    jitter = rng.uniform(-150e-6, 150e-6, len(t_nom))
    t = t_nom + jitter
    q, v, tau = motion(robot, t, seed)
    n = len(t)
    pad = np.zeros((n, k - nv))
    stamps = STAMP0 + np.round(t * 1e9).astype(np.int64)
    write_joint_states(
        folder, names, stamps, *(np.concatenate([x, pad], axis=1) for x in (q, v, tau)), rng
    )
    return n


def main() -> None:
    """Write the bag, diagnose it, print JSON."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--nominal-until", type=float, default=120.0)
    a = ap.parse_args()
    robot = Robot.load(a.robot)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "rosbag2_diagnose"
        w0 = time.perf_counter()
        messages = write_bag(folder, robot, a.minutes, a.rate)
        write_s = time.perf_counter() - w0
        w0, c0 = time.perf_counter(), time.process_time()
        res = diagnose(folder, robot, nominal_until=a.nominal_until)
        diag_s, diag_cpu = time.perf_counter() - w0, time.process_time() - c0
        w0 = time.perf_counter()
        files = write_outputs(res, Path(tmp) / "out")
        out_s = time.perf_counter() - w0
        w0 = time.perf_counter()
        write_report([files["log"]], Path(tmp) / "out" / "report")  # what the CLI writes too
        report_s = time.perf_counter() - w0
    rec = res.recording
    t0, t1, j, _ = FAULT
    found = [e for e in res.detections.events if e.detector == "cusum" and t0 <= e.time < t1 + 0.2]
    print(
        json.dumps(
            {
                "robot": robot.name,
                "joints": robot.nv,
                "minutes": a.minutes,
                "rate_hz": rec.rate_hz,
                "messages": messages,
                "time_steps": rec.n,
                "joint_samples": rec.n * robot.nv,
                "lost_points": rec.counts.lost_points,
                "bag_write_s": round(write_s, 2),
                "diagnose_s": round(diag_s, 2),
                "diagnose_cpu_s": round(diag_cpu, 2),
                "stages_s": {k: round(v, 2) for k, v in res.seconds.items()},
                "write_outputs_s": round(out_s, 2),
                "report_s": round(report_s, 2),
                "events": len(res.detections.events),
                "events_outside_fault": sorted(
                    f"{e.time:.2f} s {e.detector} joint {e.joint}"
                    for e in res.detections.events
                    if not (t0 <= e.time < t1 + 0.5)
                ),
                "fault_detected_on": sorted({robot.joint_names[e.joint - 1] for e in found}),
                "fault_delay_s": round(min(e.time for e in found) - t0, 4) if found else None,
                "fault_joint": robot.joint_names[j],
                "load_average": [round(x, 2) for x in os.getloadavg()],
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
