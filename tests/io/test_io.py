"""MCAP run logs: round trips, the mcap library's reader, protobuf decoding, errors."""

from __future__ import annotations

import dataclasses
import io
import struct
import tempfile
import zlib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import zstandard
from factories import make_run
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, DataEnd, Footer, MessageIndex, SummaryOffset
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

import fdi
from fdi.errors import LogFormatError
from fdi.io import (
    CHANNELS,
    EPOCH_NS,
    EVENTS_TOPIC,
    ChannelData,
    McapLog,
    McapWriter,
    encode_payloads,
    git_revision,
    load_run,
    log_times,
    spec_from_schema,
    write_run,
)
from fdi.io.runlog import CONTROLLER_CHANNELS
from fdi.io.schema import EVENT, GAINS, JOINT_STATE, REFERENCE
from fdi.records import SERIES, Event, Run

TOPICS = [c.topic for c in CHANNELS]
(ESTIMATE_TOPIC,) = (c.topic for c in CONTROLLER_CHANNELS)


def synthetic_run(n: int = 300, nv: int = 2, seed: int = 0) -> Run:
    """Random arrays with the awkward float64 values a log must keep bit for bit."""
    rng = np.random.default_rng(seed)
    arrays = {}
    for name, dims in SERIES.items():
        shape = (n, *(nv if d == "nv" else d for d in dims))
        arrays[name] = rng.standard_normal(shape) * 10.0 ** rng.integers(-12, 12, shape)
    if n >= 4:
        arrays["q"].reshape(-1)[:4] = [np.nan, -0.0, np.inf, 5e-324]
    return make_run(
        np.arange(n) * 1e-3,
        nv,
        name=f"synthetic-{nv}dof",
        **arrays,
        events=[
            Event(
                0.0, "limit_violation", f"joint{nv}", 1.5, "q above its limit", channel="position"
            ),
            Event(
                0.1,
                "detection",
                "joint1",
                -3.25,
                "— ±",
                detector="cusum",
                channel="residual:joint1",
            ),
            Event(0.2, "disturbance_end"),
        ],
        metadata={"seed": 7, "controller": {"kind": "fuzzy_pid", "gains": [1.0, 0.1]}, "x": None},
        metrics={"rmse_q": [0.0123, 1e-300], "diverged": False, "peak": np.float64(2.5)},
        status="ok",
    )


def write(run: Run, path: Path, **kw: object) -> Path:
    kw.setdefault("git_rev", "0123abcd")
    return write_run(run, path, **kw)


def assert_same_run(a: Run, b: Run) -> None:
    for name in ("t", *SERIES):
        x, y = getattr(a, name), getattr(b, name)
        assert y.dtype == np.float64 and y.shape == x.shape, name
        assert x.tobytes() == y.tobytes(), name
    assert (b.name, b.status, b.events) == (a.name, a.status, a.events)
    assert b.metadata == a.metadata
    assert b.metrics == a.metrics


@pytest.fixture(scope="module")
def run() -> Run:
    return synthetic_run()


@pytest.fixture(scope="module")
def log_file(run: Run, tmp_path_factory: pytest.TempPathFactory) -> Path:
    # A small chunk size so that the file has several chunks.
    return write(run, tmp_path_factory.mktemp("log") / "run.mcap", chunk_bytes=40_000)


# -- round trip ---------------------------------------------------------------------------
def test_round_trip_is_bit_identical(run: Run, log_file: Path) -> None:
    back = load_run(log_file)
    assert_same_run(run, back)
    assert back.path == log_file
    assert back.metrics["peak"] == 2.5 and type(back.metrics["peak"]) is float


def test_write_into_folder_uses_run_name(run: Run, tmp_path: Path) -> None:
    path = write(run, tmp_path)
    assert path == tmp_path / "synthetic-2dof.mcap" and path.is_file()


@pytest.mark.parametrize("nv", [1, 6, 17])  # 17 joints: the packed length 136 is a 2-byte varint
def test_round_trip_other_widths(nv: int, tmp_path: Path) -> None:
    run = synthetic_run(n=50, nv=nv, seed=nv)
    assert_same_run(run, load_run(write(run, tmp_path / "r.mcap", chunk_bytes=1)))


def test_empty_run_round_trips(tmp_path: Path) -> None:
    run = synthetic_run(n=0, nv=3)
    run.events = []
    back = load_run(write(run, tmp_path / "e.mcap"))
    assert_same_run(run, back)
    assert back.q.shape == (0, 3) and back.gains.shape == (0, 3, 3)


@settings(max_examples=15, deadline=None)
@given(
    n=st.integers(1, 40),
    nv=st.integers(1, 7),
    chunk=st.sampled_from([1, 700, 5000, 1 << 20]),
    seed=st.integers(0, 2**16),
)
def test_round_trip_property(n: int, nv: int, chunk: int, seed: int) -> None:
    run = synthetic_run(n=n, nv=nv, seed=seed)
    with tempfile.TemporaryDirectory() as d:
        path = write(run, Path(d) / "p.mcap", chunk_bytes=chunk)
        assert_same_run(run, load_run(path))
        with open(path, "rb") as f:
            stats = make_reader(f, validate_crcs=True).get_summary().statistics
        assert stats.message_count == 7 * n + len(run.events)


def test_the_controllers_velocity_estimate_round_trips_when_the_run_carries_it(
    run: Run, tmp_path: Path
) -> None:
    rng = np.random.default_rng(11)
    v_hat = rng.standard_normal((run.n_steps, run.nv)) * 10.0 ** rng.integers(-12, 12)
    v_hat[:3, 0] = [np.nan, -0.0, 5e-324]
    estimated = dataclasses.replace(run, v_hat=v_hat)
    path = write(estimated, tmp_path / "estimated.mcap", chunk_bytes=40_000)
    back = load_run(path)
    assert_same_run(estimated, back)
    assert back.v_hat is not None and back.v_hat.tobytes() == v_hat.tobytes()
    log = McapLog(path)
    channel = log.channels[ESTIMATE_TOPIC]
    assert channel.schema_name == "fdi.ControllerEstimate"
    assert channel.message_count == run.n_steps
    # without it, no such channel, and nothing read back; the other channels as before
    plain = write(run, tmp_path / "plain.mcap", chunk_bytes=40_000)
    assert ESTIMATE_TOPIC not in McapLog(plain).channels
    assert load_run(plain).v_hat is None
    assert sorted(McapLog(path).channels) == sorted([*McapLog(plain).channels, ESTIMATE_TOPIC])
    bad = dataclasses.replace(run, v_hat=v_hat[:, :1])
    with pytest.raises(LogFormatError, match=r"Run.v_hat has shape \(300, 1\), expected"):
        write(bad, tmp_path / "bad.mcap")


def test_same_run_gives_same_bytes(run: Run, tmp_path: Path) -> None:
    a = write(run, tmp_path / "a.mcap", scenario_text="[x]\ny = 1\n", seed=3)
    b = write(synthetic_run(), tmp_path / "b.mcap", scenario_text="[x]\ny = 1\n", seed=3)
    assert a.read_bytes() == b.read_bytes()
    c = write(synthetic_run(seed=1), tmp_path / "c.mcap", scenario_text="[x]\ny = 1\n", seed=3)
    assert c.read_bytes() != a.read_bytes()


# -- the mcap library's reader ------------------------------------------------------------
def test_mcap_reader_validates_crcs_and_counts(run: Run, log_file: Path) -> None:
    n = run.n_steps
    with open(log_file, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        messages = list(reader.iter_messages())
    topics = Counter(ch.topic for _, ch, _ in messages)
    assert topics == {**{t: n for t in TOPICS}, EVENTS_TOPIC: 3}
    stats = summary.statistics
    assert stats.message_count == 7 * n + 3
    assert stats.chunk_count == len(summary.chunk_indexes) > 2
    assert stats.schema_count == 7 and stats.channel_count == 8 and stats.metadata_count == 4
    by_id = {c.id: c.topic for c in summary.channels.values()}
    assert {by_id[i]: k for i, k in stats.channel_message_counts.items()} == dict(topics)
    assert stats.message_start_time == EPOCH_NS
    assert stats.message_end_time == EPOCH_NS + round(run.t[-1] * 1e9)
    assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    assert {m.name for m in summary.metadata_indexes} == {
        "pin-fdi",
        "scenario",
        "run.metadata",
        "run.metrics",
    }
    for schema in summary.schemas.values():
        assert schema.encoding == "protobuf"
    for ch in summary.channels.values():
        assert ch.message_encoding == "protobuf"


def test_log_times_nonzero_ordered_and_exact(run: Run, log_file: Path) -> None:
    with open(log_file, "rb") as f:
        msgs = list(make_reader(f, validate_crcs=True).iter_messages(log_time_order=False))
    fixed = [m for _, ch, m in msgs if ch.topic != EVENTS_TOPIC]
    times = np.array([m.log_time for m in fixed], dtype=np.uint64)
    assert times.min() > 0
    assert np.all(np.diff(times.astype(np.int64)) >= 0)  # file order is log-time order
    want = EPOCH_NS + np.rint(run.t * 1e9).astype(np.int64)
    for _, ch, m in msgs:
        if ch.topic == "/torque":
            assert m.log_time == want[m.sequence] and m.publish_time == m.log_time
    ev = [m.log_time for _, ch, m in msgs if ch.topic == EVENTS_TOPIC]
    assert ev == [EPOCH_NS, EPOCH_NS + 100_000_000, EPOCH_NS + 200_000_000]


def test_data_and_summary_crcs(log_file: Path) -> None:
    data = log_file.read_bytes()
    records = list(StreamReader(io.BytesIO(data), validate_crcs=True, emit_chunks=True).records)
    kinds = Counter(type(r).__name__ for r in records)
    assert kinds["Chunk"] == kinds["ChunkIndex"] > 2
    assert kinds["MessageIndex"] == 7 * (kinds["Chunk"] - 1) + 1  # one chunk holds the events
    assert kinds["SummaryOffset"] == 5 and kinds["MetadataIndex"] == 4
    data_end = next(r for r in records if isinstance(r, DataEnd))
    footer = next(r for r in records if isinstance(r, Footer))
    # Independent recomputation of both CRCs from the spec.
    data_end_at = data.rindex(b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00", 0, footer.summary_start)
    assert data_end.data_section_crc == zlib.crc32(data[:data_end_at]) != 0
    footer_at = len(data) - 8 - 29
    assert footer.summary_crc == zlib.crc32(data[footer.summary_start : footer_at + 25])
    offsets = [r for r in records if isinstance(r, SummaryOffset)]
    assert footer.summary_offset_start == min(o.group_start for o in offsets) + sum(
        o.group_length for o in offsets
    )
    # The non-seeking reader checks the data-section CRC while it reads every message.
    with open(log_file, "rb") as f:
        assert sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages()) > 0


def test_message_indexes_point_at_their_messages(log_file: Path) -> None:
    data = log_file.read_bytes()
    stream = StreamReader(io.BytesIO(data), emit_chunks=True)
    chunk = None
    for r in stream.records:
        if isinstance(r, Chunk):
            chunk = zstandard.decompress(r.data, r.uncompressed_size)
        elif isinstance(r, MessageIndex):
            assert chunk is not None
            for t, off in r.records:
                op, _, cid, _, log_time = struct.unpack_from("<BQHIQ", chunk, off)
                assert (op, cid, log_time) == (0x05, r.channel_id, t)


# -- protobuf decoding --------------------------------------------------------------------
def expected_fields(run: Run) -> dict[str, dict[str, np.ndarray]]:
    return {c.topic: {s.field: np.asarray(s.value(run)) for s in c.sources} for c in CHANNELS}


def check_decoded(run: Run, topic: str, seq: int, msg: object) -> None:
    want = expected_fields(run)[topic]
    for name, values in want.items():
        got = np.asarray(getattr(msg, name), dtype=np.float64)
        assert got.tobytes() == np.asarray(values[seq], dtype=np.float64).tobytes(), (topic, name)


def test_mcap_protobuf_decoder_equals_arrays(run: Run, log_file: Path) -> None:
    decoder = pytest.importorskip("mcap_protobuf.decoder")
    with open(log_file, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[decoder.DecoderFactory()])
        seen = Counter()
        for _, channel, message, decoded in reader.iter_decoded_messages():
            seen[channel.topic] += 1
            if channel.topic == EVENTS_TOPIC:
                e = run.events[message.sequence]
                assert (decoded.time, decoded.kind, decoded.joint_name) == (
                    e.time,
                    e.kind,
                    e.joint or "",
                )
                assert decoded.joint == run.joint_number(e.joint)
                assert (decoded.value, decoded.message) == (e.value, e.message)
                assert (decoded.detector, decoded.channel) == (e.detector or "", e.channel or "")
            else:
                check_decoded(run, channel.topic, message.sequence, decoded)
    assert seen[EVENTS_TOPIC] == 3 and seen["/gains"] == run.n_steps


def test_schemas_alone_decode_every_message(run: Run, log_file: Path) -> None:
    """The schema data in the file (not pin-fdi's classes) suffices to decode the messages."""
    classes: dict[int, object] = {}
    with open(log_file, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
            pool = descriptor_pool.DescriptorPool()
            for fd in fds.file:
                pool.Add(fd)
            classes[ch.id] = message_factory.GetMessageClass(
                pool.FindMessageTypeByName(schema.name)
            )
        for _, channel, message in reader.iter_messages():
            decoded = classes[channel.id].FromString(message.data)
            if channel.topic != EVENTS_TOPIC:
                check_decoded(run, channel.topic, message.sequence, decoded)


def test_bulk_encoding_equals_protobuf_serialization() -> None:
    rng = np.random.default_rng(3)
    n = 5
    arrays = {
        "t": rng.uniform(1, 2, n),
        "position": rng.standard_normal((n, 2)),
        "velocity": rng.standard_normal((n, 2)),
        "acceleration": rng.standard_normal((n, 2)),
        "ee_position": rng.standard_normal((n, 3)),
    }
    payloads = encode_payloads(ChannelData("/reference", REFERENCE, arrays))
    cls = REFERENCE.message_class()
    for i in range(n):
        want = cls(**{k: (v[i] if v.ndim == 1 else list(v[i])) for k, v in arrays.items()})
        assert payloads[i].tobytes() == want.SerializeToString()


def test_schema_declares_packed_doubles_and_round_trips() -> None:
    fds = descriptor_pb2.FileDescriptorSet.FromString(GAINS.descriptor_set())
    (fd,) = fds.file
    assert (fd.package, fd.syntax, fd.name) == ("fdi", "proto3", "fdi/Gains.proto")
    fields = [(f.name, f.number, f.type, f.label) for f in fd.message_type[0].field]
    rep, dbl = descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED, 1
    assert fields == [("kp", 1, dbl, rep), ("ki", 2, dbl, rep), ("kd", 3, dbl, rep)]
    for spec in (GAINS, REFERENCE, JOINT_STATE, EVENT):
        assert spec_from_schema(spec.full_name, spec.descriptor_set()) == spec


# -- metadata -----------------------------------------------------------------------------
def test_metadata_records(run: Run, tmp_path: Path) -> None:
    text = 'name = "paper"\nseed = 3\n'
    path = write(run, tmp_path / "m.mcap", scenario_text=text, scenario={"name": "paper"})
    log = McapLog(path)
    info = log.metadata("pin-fdi")
    assert info["fdi_version"] == fdi.__version__
    assert info["git_revision"] == "0123abcd"
    assert info["seed"] == "7"  # from run.metadata
    assert (info["name"], info["status"], info["n_steps"], info["nv"]) == (
        run.name,
        "ok",
        "300",
        "2",
    )
    assert info["epoch_ns"] == str(EPOCH_NS) == "946684800000000000"
    assert log.metadata("scenario") == {"format": "toml", "text": text, "json": '{"name": "paper"}'}
    assert log.metadata("run.metrics")["diverged"] == "false"


def _faulty_scenario() -> fdi.Scenario:
    import dataclasses

    sc = fdi.Scenario.load("paper-feasible").ideal().replace(duration=0.3, disturbances=())
    # a number: a "calibrated" intensity is recorded as fitted (the scenario that ran)
    kalman = dataclasses.replace(sc.diagnosis.kalman, disturbance_intensity=2e-3)
    diagnosis = dataclasses.replace(
        sc.diagnosis,
        detectors=("cusum", "chi2"),
        primary="chi2",
        grace=0.15,
        chi2_window=10,
        kalman=kalman,
    )
    faults = (
        fdi.parse_fault("actuator_bias:joint=2,t=0.1,size=5"),
        fdi.parse_fault("sensor_freeze:joint=1,t=0.2,duration=0.05"),
    )
    return sc.replace(faults=faults, diagnosis=diagnosis, description='a "quoted" \\ line\n')


def test_a_simulated_log_records_its_scenario_as_toml_and_json(tmp_path: Path) -> None:
    import json

    sc = _faulty_scenario()
    run = fdi.simulate(sc, log_dir=tmp_path)
    record = McapLog(run.path).metadata("scenario")
    assert record["format"] == "toml" and record["text"] and record["json"]
    assert fdi.Scenario.from_toml(record["text"]) == sc
    assert fdi.Scenario.from_dict(json.loads(record["json"])) == sc
    toml_file = tmp_path / "back.toml"
    toml_file.write_text(record["text"])
    assert fdi.Scenario.load(toml_file) == sc  # the text is a scenario file as well
    assert len(sc.faults) == 2 and sc.diagnosis.detectors == ("cusum", "chi2")


def test_the_scenario_record_defaults_to_the_runs_scenario(run: Run, tmp_path: Path) -> None:
    import dataclasses

    sc = _faulty_scenario()
    with_scenario = dataclasses.replace(run, metadata={**run.metadata, "scenario": sc.to_dict()})
    log = McapLog(write(with_scenario, tmp_path / "d.mcap"))
    assert fdi.Scenario.from_toml(log.metadata("scenario")["text"]) == sc
    info = log.metadata("pin-fdi")
    assert (info["dt_s"], info["duration_s"]) == ("0.001", "0.3")
    # a hand-made scenario table: None is an absent key in TOML, a set is no TOML at all
    odd = dataclasses.replace(run, metadata={"scenario": {"name": "x", "seed": None}})
    assert McapLog(write(odd, tmp_path / "o.mcap")).metadata("scenario")["text"] == 'name = "x"\n'
    bad = dataclasses.replace(run, metadata={"scenario": {"name": {1, 2}}})
    with pytest.raises(LogFormatError, match="scenario cannot be stored"):
        write(bad, tmp_path / "b.mcap")
    assert not list(tmp_path.glob("b.mcap*"))


def test_git_revision_is_cached_and_well_formed() -> None:
    rev = git_revision()
    assert rev == "unknown" or len(rev.removesuffix("-dirty")) == 40
    hits = git_revision.cache_info().hits
    assert git_revision() is rev and git_revision.cache_info().hits == hits + 1


# -- atomic writing and failures ----------------------------------------------------------
def test_unencodable_metadata_leaves_no_file(run: Run, tmp_path: Path) -> None:
    bad = synthetic_run()
    bad.metadata = {"ok": 1, "callback": object()}
    target = tmp_path / "bad.mcap"
    with pytest.raises(LogFormatError, match=r"metadata\['callback'\] cannot be stored as JSON"):
        write(bad, target)
    assert list(tmp_path.iterdir()) == []


def test_partial_file_until_closed(tmp_path: Path) -> None:
    target = tmp_path / "w.mcap"
    data = ChannelData(
        "/j", JOINT_STATE, {"position": np.ones((3, 2)), "velocity": np.ones((3, 2))}
    )
    with McapWriter(target) as w:
        w.write_steps(log_times(np.arange(3) * 1e-3), [data])
        assert not target.exists() and (tmp_path / "w.mcap.partial").is_file()
    assert target.is_file() and not (tmp_path / "w.mcap.partial").exists()
    with pytest.raises(RuntimeError, match="boom"), McapWriter(tmp_path / "x.mcap") as w:
        w.write_steps(log_times(np.arange(3) * 1e-3), [data])
        raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.mcap"]


def test_bad_shapes_and_times_are_refused(run: Run, tmp_path: Path) -> None:
    bad = synthetic_run(n=10)
    bad.tau_cmd = bad.tau_cmd[:, :1]
    with pytest.raises(
        LogFormatError, match=r"Run.tau_cmd has shape \(10, 1\), expected \(10, 2\)"
    ):
        write(bad, tmp_path / "a.mcap")
    bad = synthetic_run(n=10)
    bad.t = bad.t[::-1].copy()
    with pytest.raises(LogFormatError, match="non-decreasing"):
        write(bad, tmp_path / "b.mcap")
    assert list(tmp_path.iterdir()) == []


# -- reading errors -----------------------------------------------------------------------
def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.mcap"
    with pytest.raises(LogFormatError, match=rf"{path}: no such run log"):
        load_run(path)


def test_not_an_mcap_file(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    path.write_text("name = 'not a log'\n")
    with pytest.raises(LogFormatError, match=rf"{path}: not an MCAP file"):
        load_run(path)


@pytest.mark.parametrize("keep", [0.5, 0.99, -1])
def test_truncated_file(log_file: Path, tmp_path: Path, keep: float) -> None:
    data = log_file.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * keep)] if keep > 0 else data[:-1])
    with pytest.raises(LogFormatError, match=rf"{cut}: truncated MCAP file"):
        load_run(cut)


def test_corrupt_chunk_fails_its_crc(log_file: Path, tmp_path: Path) -> None:
    data = bytearray(log_file.read_bytes())
    ci = McapLog(log_file).chunk_indexes[0]
    data[ci.chunk_start_offset + 60] ^= 0xFF  # inside the compressed bytes
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(LogFormatError, match=rf"{bad}: chunk at offset \d+"):
        load_run(bad)


def test_mcap_without_pin_fdi_metadata(tmp_path: Path) -> None:
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("fdi.JointState", "protobuf", JOINT_STATE.descriptor_set())
        cid = w.register_channel("/joint_state/true", "protobuf", sid)
        w.add_message(cid, log_time=EPOCH_NS, data=b"", publish_time=EPOCH_NS)
        w.add_metadata("other", {"a": "b"})
        w.finish()
    with pytest.raises(LogFormatError, match=rf"{path}: not a pin-fdi run log"):
        load_run(path)


# -- files rewritten by other tools -------------------------------------------------------
def test_reads_messages_written_one_by_one_by_the_mcap_writer(run: Run, tmp_path: Path) -> None:
    """Chunks not laid out as pin-fdi's steps decode too (by gathering each channel)."""
    ours = McapLog(write(run, tmp_path / "ours.mcap"))
    path = tmp_path / "theirs.mcap"
    lt = log_times(run.t)
    fields = expected_fields(run)
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=30_000, compression=CompressionType.ZSTD)
        w.start()
        ids, payloads = {}, {}
        for i, c in enumerate(CHANNELS):
            sid = w.register_schema(c.message.full_name, "protobuf", c.message.descriptor_set())
            widths = ours.channels[c.topic].widths
            meta = {"fdi.layout": "fixed", "fdi.widths": ",".join(map(str, widths or ()))}
            ids[c.topic] = w.register_channel(c.topic, "protobuf", sid, meta)
            data = ChannelData(c.topic, c.message, fields[c.topic])
            payloads[c.topic] = encode_payloads(data).view(np.uint8).reshape(run.n_steps, -1)
            assert i + 1 == ids[c.topic]
        for k in range(run.n_steps):
            for topic in reversed(TOPICS):  # another order of channels within a step
                w.add_message(ids[topic], int(lt[k]), payloads[topic][k].tobytes(), int(lt[k]), k)
        w.finish()
    theirs = McapLog(path).read()
    for topic, arrays in ours.read().items():
        assert theirs[topic].log_time.tobytes() == arrays.log_time.tobytes()
        for name, a in arrays.fields.items():
            assert theirs[topic].fields[name].tobytes() == a.tobytes(), (topic, name)


def test_steps_written_in_blocks_continue_sequences(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    q, v = rng.standard_normal((20, 2)), rng.standard_normal((20, 2))
    lt = log_times(np.arange(20) * 1e-3)
    with McapWriter(tmp_path / "b.mcap", chunk_bytes=500) as w:
        for s in (slice(0, 7), slice(7, 20)):
            w.write_steps(
                lt[s], [ChannelData("/j", JOINT_STATE, {"position": q[s], "velocity": v[s]})]
            )
    with open(tmp_path / "b.mcap", "rb") as f:
        seqs = [m.sequence for _, _, m in make_reader(f, validate_crcs=True).iter_messages()]
    assert seqs == list(range(20))
    back = McapLog(tmp_path / "b.mcap").read(["/j"])["/j"]
    assert back.fields["position"].tobytes() == q.tobytes()
    assert back.log_time.tobytes() == lt.tobytes()
