"""Cost of writing and reading MCAP run logs; prints JSON, asserts nothing about time.

Run: ``.venv/bin/python benchmarks/logs.py [--steps 8000] [--repeat 7]``.

For a synthetic run (smooth references, tracking with sensor noise, gains that
step once) of ``--steps`` control steps with 2 and 6 joints it reports:
``write_us_per_step`` (encode + write a whole run with :func:`fdi.io.write_run`,
median and best of the repeats), file size and bytes per step; the same
messages through ``mcap.writer.Writer.add_message`` one by one; read-back speed
(:func:`fdi.io.load_run` and :meth:`fdi.io.McapLog.read`, in run-steps per second
messages and float64 values per second; the mcap library's ``iter_messages`` for
comparison); and, for 2 joints, the write cost and size per zstd level, and the
write cost for incompressible (random) data.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402

import fdi  # noqa: E402
from fdi.io import (  # noqa: E402
    CHANNELS,
    DEFAULT_CHUNK_BYTES,
    DEFAULT_ZSTD_LEVEL,
    EVENTS_TOPIC,
    ChannelData,
    McapLog,
    encode_payloads,
    load_run,
    log_times,
    write_run,
)
from fdi.io.schema import EVENT  # noqa: E402
from fdi.records import Event, Run  # noqa: E402


def synthetic_run(n: int, nv: int, *, noise_only: bool = False, seed: int = 0) -> Run:
    """A run whose arrays look like a closed loop's: smooth, with sensor noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    if noise_only:
        r = lambda *s: rng.standard_normal(s)  # noqa: E731
        q, v, q_ref, v_ref, a_ref = (r(n, nv) for _ in range(5))
        q_meas, v_meas, tau_cmd, tau_applied = (r(n, nv) for _ in range(4))
        gains, ee_pos, ee_ref = r(n, nv, 3), r(n, 3), r(n, 3)
    else:
        w = 2 * np.pi * rng.uniform(0.2, 1.0, nv)
        phase = rng.uniform(0, np.pi, nv)
        q_ref = 0.5 * np.sin(w * t[:, None] + phase)  # q_ref = A sin(w t + phi)
        v_ref = 0.5 * w * np.cos(w * t[:, None] + phase)
        a_ref = -(w**2) * q_ref
        q = q_ref + 1e-3 * np.sin(7.0 * t[:, None])  # a small tracking error
        v = v_ref + 7e-3 * np.cos(7.0 * t[:, None])
        q_meas = q + 1e-4 * rng.standard_normal((n, nv))
        v_meas = v + 1e-3 * rng.standard_normal((n, nv))
        tau_cmd = 20.0 * (q_ref - q_meas) + 2.0 * (v_ref - v_meas) + 3.0 * np.cos(q)
        tau_applied = np.clip(tau_cmd, -5.0, 5.0)
        gains = np.broadcast_to([120.0, 15.0, 8.0], (n, nv, 3)).copy()
        gains[n // 2 :, :, 0] = 150.0
        reach = np.cumsum(q, axis=1)
        ee_pos = np.stack([np.cos(reach[:, -1]), np.zeros(n), np.sin(reach[:, -1])], axis=1)
        reach_ref = np.cumsum(q_ref, axis=1)
        ee_ref = np.stack([np.cos(reach_ref[:, -1]), np.zeros(n), np.sin(reach_ref[:, -1])], 1)
    return Run(
        name=f"bench-{nv}dof",
        t=t,
        q=q,
        v=v,
        q_meas=q_meas,
        v_meas=v_meas,
        q_ref=q_ref,
        v_ref=v_ref,
        a_ref=a_ref,
        tau_cmd=tau_cmd,
        tau_applied=tau_applied,
        gains=gains,
        ee_pos=ee_pos,
        ee_ref=ee_ref,
        events=[Event(t[n // 3], "disturbance_onset", "joint1", 2.0, "torque step")],
        metadata={"seed": seed, "nv": nv},
        metrics={"rmse_q": 1e-3},
    )


def _timed(fn, repeat: int) -> list[float]:
    times = []
    for i in range(repeat):
        t0 = time.perf_counter()
        fn(i)
        times.append(time.perf_counter() - t0)
    return times


def _per_step(times: list[float], n: int) -> dict[str, float]:
    return {
        "median": round(statistics.median(times) / n * 1e6, 3),
        "best": round(min(times) / n * 1e6, 3),
    }


def bench_write(run: Run, folder: Path, repeat: int, **kw: object) -> tuple[dict, Path]:
    n = run.n_steps
    paths = [folder / f"w{i}.mcap" for i in range(repeat)]

    def once(i: int) -> None:
        write_run(run, paths[i], git_rev="bench", **kw)  # type: ignore[arg-type]

    times = _timed(once, repeat)
    size = paths[0].stat().st_size
    for p in paths[1:]:
        p.unlink()
    return {
        "write_us_per_step": _per_step(times, n),
        "file_bytes": size,
        "bytes_per_step": round(size / n, 1),
    }, paths[0]


def bench_add_message(run: Run, folder: Path, repeat: int) -> dict:
    """The same messages through mcap's Writer, one add_message call per message."""
    n = run.n_steps
    lt = [int(x) for x in log_times(run.t)]
    channels = []
    for c in CHANNELS:
        data = ChannelData(c.topic, c.message, {s.field: s.value(run) for s in c.sources})
        rows = encode_payloads(data).view(np.uint8).reshape(n, -1)
        channels.append((c, [rows[k].tobytes() for k in range(n)]))
    event = EVENT.message_class()
    events = [event(time=e.time, kind=e.kind).SerializeToString() for e in run.events]

    def once(i: int) -> None:
        with open(folder / f"m{i}.mcap", "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD)
            w.start()
            ids = []
            for c, _ in channels:
                sid = w.register_schema(c.message.full_name, "protobuf", c.message.descriptor_set())
                ids.append(w.register_channel(c.topic, "protobuf", sid))
            eid = w.register_channel(
                EVENTS_TOPIC, "protobuf", w.register_schema("fdi.Event", "protobuf", b"")
            )
            for k in range(n):
                for cid, (_, payloads) in zip(ids, channels, strict=True):
                    w.add_message(cid, lt[k], payloads[k], lt[k], k)
            for j, e in enumerate(events):
                w.add_message(eid, lt[n // 3], e, lt[n // 3], j)
            w.finish()

    times = _timed(once, max(1, repeat // 3))
    size = (folder / "m0.mcap").stat().st_size
    for p in folder.glob("m*.mcap"):
        p.unlink()
    messages = n * len(channels) + len(events)
    return {
        "write_us_per_step": _per_step(times, n),
        "us_per_message": round(min(times) / messages * 1e6, 3),
        "file_bytes": size,
    }


def bench_read(path: Path, n: int, repeat: int) -> dict:
    log = McapLog(path)
    values = sum(
        n * sum(max(w, 1) for w in c.widths or ()) for c in log.channels.values() if c.fixed
    )
    load = _timed(lambda i: load_run(path), repeat)
    read_all = _timed(lambda i: McapLog(path).read(), repeat)
    read_one = _timed(lambda i: McapLog(path).read(["/joint_state/measured"]), repeat)

    def iterate(i: int) -> None:
        with open(path, "rb") as f:
            for _ in make_reader(f).iter_messages():
                pass

    mcap_iter = _timed(iterate, 1)
    return {
        "load_run_steps_per_s": round(n / statistics.median(load)),
        "read_all_channels_steps_per_s": round(n / statistics.median(read_all)),
        "read_all_channels_messages_per_s": round(
            n * sum(c.fixed for c in log.channels.values()) / statistics.median(read_all)
        ),
        "read_all_channels_values_per_s": round(values / statistics.median(read_all)),
        "read_one_channel_steps_per_s": round(n / statistics.median(read_one)),
        "mcap_iter_messages_steps_per_s": round(n / mcap_iter[0]),
    }


def main() -> None:
    """Run the benchmark and print its JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8000)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    n, repeat = args.steps, args.repeat
    out: dict = {
        "fdi_version": fdi.__version__,
        "numpy": np.__version__,
        "steps": n,
        "zstd_level": DEFAULT_ZSTD_LEVEL,
        "chunk_bytes": DEFAULT_CHUNK_BYTES,
        "runs": {},
    }
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        for nv in (2, 6):
            run = synthetic_run(n, nv)
            result, path = bench_write(run, folder, repeat)
            result["add_message_per_message"] = bench_add_message(run, folder, repeat)
            result["read"] = bench_read(path, n, repeat)
            out["runs"][f"nv{nv}"] = result
            path.unlink()
        run = synthetic_run(n, 2)
        levels = {}
        for level in (-7, -3, -1, 1, 3):
            result, path = bench_write(run, folder, repeat, zstd_level=level)
            path.unlink()
            levels[str(level)] = {
                "write_us_per_step": result["write_us_per_step"],
                "bytes_per_step": result["bytes_per_step"],
            }
        out["nv2_zstd_levels"] = levels
        result, path = bench_write(synthetic_run(n, 2, noise_only=True), folder, repeat)
        path.unlink()
        out["nv2_random_data"] = result
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
