"""Cost of reading a rosbag2 recording with fdi.ros2; prints JSON, asserts nothing about time.

Run: ``.venv/bin/python benchmarks/ros2_read.py [--minutes 10] [--rate 500] [--joints 7]``.

Writes a bag folder (MCAP storage, ``metadata.yaml``) with rosbags' writer:
``sensor_msgs/msg/JointState`` of a 7-joint arm plus a gripper at 500 Hz with
±150 µs stamp jitter for 10 minutes (300,000 messages), then reports
:func:`fdi.ros2.read_recording` (wall and CPU seconds, messages and joint
samples per second, best of ``--repeat``) and its two stages (the bulk MCAP
scan and the vectorised CDR decode), against the per-message paths of the
libraries: rosbags' ``Reader.messages`` iteration over the whole file, rosbags'
``deserialize_cdr`` and mcap-ros2-support's decoder on a sample, extrapolated
to every message.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from fdi.ros2 import read_recording
from fdi.ros2._cdr import _layout_joint_state, decode_payloads
from fdi.ros2._mcap_scan import scan_payloads

JS = "sensor_msgs/msg/JointState"
T = TypeVar("T")
STAMP0 = 1_760_000_000_000_000_000


def write_joint_states(
    folder: Path,
    names: list[str],
    stamps: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    rng: np.random.Generator,
) -> None:
    """A bag of ``/joint_states``: one JointState per header stamp (ns), ``(n, len(names))``.

    The CDR rows are built with numpy from one template message; the recorder's
    receive times lag the stamps by 0.25 to 0.65 ms (drawn from ``rng``).
    """
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    k, n = len(names), len(stamps)
    tmpl = types[JS](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""
        ),
        name=names,
        position=np.zeros(k),
        velocity=np.zeros(k),
        effort=np.zeros(k),
    )
    raw = np.frombuffer(bytes(store.serialize_cdr(tmpl, JS)), dtype=np.uint8)
    rows = np.tile(raw, (n, 1))
    rows[:, 4:8] = (stamps // 10**9).astype("<i4").view(np.uint8).reshape(n, 4)
    rows[:, 8:12] = (stamps % 10**9).astype("<u4").view(np.uint8).reshape(n, 4)
    lay = _layout_joint_state(raw.tobytes(), [])  # byte offset of every float
    for f, x in zip(("position", "velocity", "effort"), (q, v, tau), strict=True):
        off = int(lay.offsets[f][0])
        rows[:, off : off + 8 * k] = np.ascontiguousarray(x).view(np.uint8).reshape(n, 8 * k)
    log = stamps + 250_000 + rng.integers(0, 400_000, n)  # recorder's receive time
    with Writer(folder, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/joint_states", JS, typestore=store)
        for i in range(n):
            w.write(conn, int(log[i]), rows[i].tobytes())
    check = store.deserialize_cdr(rows[n // 2].tobytes(), JS)
    if not np.array_equal(check.position, q[n // 2]) or not np.array_equal(
        check.effort, tau[n // 2]
    ):
        raise RuntimeError("benchmark bag layout is wrong")


def write_bag(folder: Path, n: int, nv: int, rate: float, seed: int = 0) -> list[str]:
    """A bag of ``n`` JointState messages of smooth motion with jittered stamps."""
    names = [f"arm_joint_{i}" for i in range(1, nv + 1)] + ["gripper_joint"]
    k = len(names)
    rng = np.random.default_rng(seed)
    period = 1e9 / rate
    stamps = (STAMP0 + np.round(np.arange(n) * period + rng.uniform(-150e3, 150e3, n))).astype(
        np.int64
    )
    t = np.arange(n) / rate
    w = rng.uniform(0.2, 1.0, k)
    q = np.sin(w * t[:, None])  # smooth joint motion
    v = w * np.cos(w * t[:, None])
    tau = 10 * np.sin(2 * w * t[:, None])
    write_joint_states(folder, names, stamps, q, v, tau, rng)
    return names[:nv]


def timed(fn: Callable[[], T]) -> tuple[T, float, float]:
    """``fn()``, its wall and its CPU seconds."""
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--joints", type=int, default=7)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sample", type=int, default=20_000)
    a = ap.parse_args()
    n = int(a.minutes * 60 * a.rate)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "rosbag2_bench"
        joints, write_s, _ = timed(lambda: write_bag(folder, n, a.joints, a.rate))
        mcap = next(folder.glob("*.mcap"))
        bag_mb = round(mcap.stat().st_size / 1e6, 1)
        best = None
        for _ in range(a.repeat):
            rec, wall, cpu = timed(lambda: read_recording(folder, joints=joints))
            best = (wall, cpu) if best is None or wall < best[0] else best
        assert best is not None
        payloads, scan_wall, scan_cpu = timed(lambda: scan_payloads(mcap, ["/joint_states"]))
        store = get_typestore(Stores.ROS2_HUMBLE)
        groups, dec_wall, dec_cpu = timed(
            lambda: decode_payloads(payloads["/joint_states"], store, JS)
        )

        def iterate() -> list[bytes]:
            with Reader(folder) as r:
                return [raw for _, _, raw in r.messages()]

        raws, it_wall, it_cpu = timed(iterate)
        sample = raws[: a.sample]
        _, des_wall, des_cpu = timed(lambda: [store.deserialize_cdr(x, JS) for x in sample])
        mcap_ros2 = None
        try:
            from mcap.reader import make_reader
            from mcap_ros2.decoder import DecoderFactory

            def decode_mcap_ros2() -> int:
                m = 0
                with mcap.open("rb") as f:
                    reader = make_reader(f, decoder_factories=[DecoderFactory()])
                    for _ in reader.iter_decoded_messages():
                        m += 1
                        if m == a.sample // 4:
                            break
                return m

            m, mr_wall, mr_cpu = timed(decode_mcap_ros2)
            mcap_ros2 = {
                "messages_timed": m,
                "us_per_message_wall": round(mr_wall / m * 1e6, 2),
                "us_per_message_cpu": round(mr_cpu / m * 1e6, 2),
                "extrapolated_s_wall": round(mr_wall / m * n, 2),
                "extrapolated_s_cpu": round(mr_cpu / m * n, 2),
            }
        except ImportError:
            pass
    nv = a.joints
    out = {
        "messages": n,
        "joints": nv,
        "rate_hz": a.rate,
        "minutes": a.minutes,
        "bag_mb": bag_mb,
        "write_s": round(write_s, 2),
        "read_recording": {
            "wall_s": round(best[0], 3),
            "cpu_s": round(best[1], 3),
            "messages_per_s": round(n / best[0]),
            "joint_samples_per_s": round(n * nv / best[0]),
            "grid_points": rec.n,
            "counts": rec.counts.as_dict(),
            "bulk_groups": [g.bulk for g in groups],
        },
        "stages": {
            "mcap_scan": {"wall_s": round(scan_wall, 3), "cpu_s": round(scan_cpu, 3)},
            "cdr_bulk_decode": {"wall_s": round(dec_wall, 3), "cpu_s": round(dec_cpu, 3)},
        },
        "per_message_paths": {
            "rosbags_reader_messages_iteration": {
                "wall_s": round(it_wall, 3),
                "cpu_s": round(it_cpu, 3),
            },
            "rosbags_deserialize_cdr": {
                "messages_timed": len(sample),
                "us_per_message_wall": round(des_wall / len(sample) * 1e6, 2),
                "us_per_message_cpu": round(des_cpu / len(sample) * 1e6, 2),
                "extrapolated_s_wall": round(des_wall / len(sample) * n, 2),
                "extrapolated_s_cpu": round(des_cpu / len(sample) * n, 2),
            },
            "mcap_ros2_decoder": mcap_ros2,
        },
    }
    out["load_average_1min"] = round(os.getloadavg()[0], 2)  # wall times inflate with it
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
