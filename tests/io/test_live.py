"""``fdi.io.live``: a run log streamed over the Foxglove WebSocket protocol, decoded by a client."""

from __future__ import annotations

import asyncio
import base64
import json
import socket
import struct
import threading
import time

import numpy as np
import pytest

import fdi
from fdi.cli import main
from fdi.errors import FdiError

foxglove = pytest.importorskip("foxglove")
from fdi.io.live import LiveError, stream_log  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"


@pytest.fixture(scope="module")
def logged(tmp_path_factory) -> fdi.Run:
    out = tmp_path_factory.mktemp("live")
    scenario = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=0.3)
    return fdi.simulate(scenario, log_dir=out)


def _decoder(channel: dict):
    """The protobuf class of an advertised channel, from its schema (a FileDescriptorSet)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


async def _receive(url: str) -> tuple[dict[int, dict], list[tuple[int, int, bytes]]]:
    """Subscribe to every advertised channel; ``(channels, [(channel id, time ns, payload)])``."""
    from tornado.websocket import websocket_connect

    ws = await websocket_connect(url, subprotocols=[SUBPROTOCOL])
    assert ws.selected_subprotocol == SUBPROTOCOL
    channels: dict[int, dict] = {}
    subscription: dict[int, int] = {}
    got = []
    while (m := await asyncio.wait_for(ws.read_message(), 30)) is not None:
        if isinstance(m, str):
            j = json.loads(m)
            if j["op"] == "advertise":
                for c in j["channels"]:
                    channels[c["id"]] = c
                    subscription[len(subscription) + 1] = c["id"]
                subs = [{"id": s, "channelId": c} for s, c in subscription.items()]
                await ws.write_message(json.dumps({"op": "subscribe", "subscriptions": subs}))
        else:
            op, sub, stamp = struct.unpack_from("<BIQ", m)
            assert op == 1  # message data
            got.append((subscription[sub], stamp, bytes(m[13:])))
    return channels, got


def _serve(path, **kw):
    urls: list[str] = []
    done: dict = {}

    def serve() -> None:
        done["streamed"] = stream_log(path, port=0, wait_s=20, on_listen=urls.append, **kw)

    thread = threading.Thread(target=serve)
    thread.start()
    while not urls and thread.is_alive():
        time.sleep(0.01)
    return urls, thread, done


def test_client_receives_and_decodes_every_joint_state_of_the_run(logged):
    from mcap.reader import make_reader

    urls, thread, done = _serve(logged.path, speed=float("inf"))
    assert urls[0].startswith("ws://127.0.0.1:")
    channels, got = asyncio.run(_receive(urls[0]))
    thread.join()
    with logged.path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert {c["topic"] for c in channels.values()} == {c.topic for c in summary.channels.values()}
    assert (
        done["streamed"].messages
        == len(got)
        == sum(summary.statistics.channel_message_counts.values())
    )
    measured = next(c for c in channels.values() if c["topic"] == "/joint_state/measured")
    cls = _decoder(measured)
    rows = [(stamp, cls.FromString(p)) for cid, stamp, p in got if cid == measured["id"]]
    np.testing.assert_array_equal(np.array([list(m.position) for _, m in rows]), logged.q_meas)
    np.testing.assert_array_equal(np.array([list(m.velocity) for _, m in rows]), logged.v_meas)
    # message times are the log's: the epoch plus t
    stamps = np.array([s for s, _ in rows], dtype=np.int64)
    np.testing.assert_array_equal(
        np.diff(stamps), np.round(np.diff(logged.t) * 1e9).astype(np.int64)
    )


def test_stream_is_paced_at_the_playback_rate(logged):
    # 0.3 s of log at twice real time cannot take less than 0.15 s once streaming starts
    urls, thread, done = _serve(logged.path, speed=2.0)
    asyncio.run(_receive(urls[0]))
    thread.join()
    assert done["streamed"].seconds >= 0.3 / 2.0 - 1e-3


def test_refusals_name_the_value_and_the_address(logged, tmp_path):
    with pytest.raises(FdiError, match="live speed must be > 0, got 0"):
        stream_log(logged.path, speed=0.0)
    with pytest.raises(FdiError, match="nope.mcap: no such run log"):
        stream_log(tmp_path / "nope.mcap")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(LiveError, match=f"cannot listen on 127.0.0.1:{port}"):
            stream_log(logged.path, port=port, wait_s=0)


@pytest.mark.slow
def test_fdi_run_live_says_where_it_listens_and_what_it_sent(tmp_path, capsys):
    args = ["run", "arm2dof-nominal", "--duration", "0.2", "--no-compare", "--no-figures"]
    out = ["--out", str(tmp_path / "o")]
    assert main([*args, *out, "--live", "0", "--live-wait", "0", "--live-speed", "1e9"]) == 0
    text = capsys.readouterr().out
    assert "live: arm2dof-nominal-fuzzy_pid.mcap on ws://127.0.0.1:" in text
    assert "live: sent " in text and " messages on 22 channels" in text
    assert main([*args, *out, "--live", "host:http"]) == 2
    assert "--live 'host:http': give [HOST:]PORT with a port in 0..65535" in capsys.readouterr().err
