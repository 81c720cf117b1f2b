"""Stream a run log to the Foxglove app, live, over the Foxglove WebSocket protocol.

The log's channels are advertised as they are in the file (topic, message
encoding, schema), and its messages are sent in log-time order, paced at
``speed`` times real time, through the ``foxglove-sdk`` WebSocket server (the
optional extra ``live``: ``pip install 'pin-fdi[live]'``). In the Foxglove app:
*Open connection* → *Foxglove WebSocket* → the URL printed. The server listens
on 127.0.0.1 unless another host is given: it has no authentication, so it is
not exposed to the network by default.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fdi.errors import FdiError

__all__ = ["LIVE_HOST", "LIVE_PORT", "LiveError", "Streamed", "stream_log"]

#: Where the server listens unless told: this machine only.
LIVE_HOST = "127.0.0.1"

#: The Foxglove app's default WebSocket port.
LIVE_PORT = 8765


#: Quiet time after a client's last subscription before the first message, s: a
#: client subscribes to its channels in a burst, and a message sent before its
#: channel's subscription arrives is not delivered.
_SETTLE_S = 0.2


#: Time the server stays up after the last message, s: a client reading behind the
#: stream still receives what is queued for it.
_DRAIN_S = 1.0

#: Messages queued per client at least, and at most (a whole log up to this).
_BACKLOG, _MAX_BACKLOG = 1024, 2_000_000


class LiveError(FdiError):
    """The live stream cannot start: the extra is missing or the address is taken."""


@dataclass(frozen=True)
class Streamed:
    """What one stream sent.

    Attributes:
        url: The WebSocket URL the server listened on.
        messages: Messages sent.
        channels: Channels advertised.
        seconds: Wall time of the stream, s (from the first subscription).
    """

    url: str
    messages: int
    channels: int
    seconds: float


def stream_log(
    path: str | Path,
    *,
    host: str = LIVE_HOST,
    port: int = LIVE_PORT,
    speed: float = 1.0,
    wait_s: float = 60.0,
    on_listen: Callable[[str], None] | None = None,
) -> Streamed:
    """Serve a run log's channels and send its messages at ``speed`` × real time.

    Streaming starts once a client has subscribed and then made no new
    subscription for 0.2 s (or after ``wait_s`` seconds without one, when the
    messages go to no one); the server stops 1 s after the last message.

    Args:
        path: A run log (``.mcap``).
        host: Address to listen on; ``"0.0.0.0"`` for every interface.
        port: TCP port; 0 for any free one.
        speed: Playback rate, > 0 (2.0: twice real time; ``inf``: as fast as possible).
        wait_s: Longest wait for a first subscription, s (≥ 0).
        on_listen: Called with the URL once the server listens (default: nothing).

    Returns:
        What was sent.

    Raises:
        LiveError: ``foxglove-sdk`` is not installed, or the server cannot listen.
        FdiError: ``speed`` or ``wait_s`` is out of range, or the log cannot be read.
    """
    if not speed > 0:
        raise FdiError(f"live speed must be > 0, got {speed}")
    if not wait_s >= 0:
        raise FdiError(f"live wait must be >= 0 s, got {wait_s}")
    source = Path(path)
    if not source.is_file():
        raise FdiError(f"{source}: no such run log")
    try:
        from foxglove.websocket import ServerListener

        import foxglove
    except ImportError as e:
        raise LiveError(
            "the live view needs the optional extra 'live' (foxglove-sdk): "
            "pip install 'pin-fdi[live]'"
        ) from e
    from mcap.reader import make_reader

    subscribed = threading.Event()
    last: list[float] = [0.0]  # monotonic time of the latest subscription

    class _Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            last[0] = time.monotonic()
            subscribed.set()

    with source.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            raise FdiError(f"{source}: has no summary section; is it a complete run log?")
        count = sum(summary.statistics.channel_message_counts.values()) if summary.statistics else 0
        context = foxglove.Context()
        try:
            server = foxglove.start_server(
                name="pin-fdi",
                host=host,
                port=port,
                context=context,
                server_listener=_Listener(),
                # every message may be queued for a client when sent faster than it reads
                message_backlog_size=max(_BACKLOG, min(count, _MAX_BACKLOG)),
            )
        except Exception as e:  # the SDK raises its own error types for a taken address
            raise LiveError(f"cannot listen on {host}:{port}: {e}") from e
        url = f"ws://{host}:{server.port}"
        try:
            if on_listen is not None:
                on_listen(url)
            channels = {
                cid: foxglove.Channel(
                    ch.topic,
                    message_encoding=ch.message_encoding,
                    schema=_schema(foxglove, summary.schemas.get(ch.schema_id)),
                    context=context,
                    metadata=dict(ch.metadata),
                )
                for cid, ch in summary.channels.items()
            }
            if subscribed.wait(wait_s):
                # the rest of the client's burst of subscriptions takes effect
                while (quiet := time.monotonic() - last[0]) < _SETTLE_S:
                    time.sleep(_SETTLE_S - quiet)
            start = time.monotonic()
            first: int | None = None
            sent = 0
            for _schema_rec, channel, message in reader.iter_messages(log_time_order=True):
                if first is None:
                    first = message.log_time
                due = (message.log_time - first) * 1e-9 / speed
                ahead = due - (time.monotonic() - start)
                if ahead > 0:
                    time.sleep(ahead)
                channels[channel.id].log(message.data, log_time=message.log_time)
                sent += 1
            seconds = time.monotonic() - start
            if subscribed.is_set():
                time.sleep(_DRAIN_S)
            return Streamed(url, sent, len(channels), seconds)
        finally:
            server.stop()


def _schema(foxglove: Any, schema: Any) -> Any:
    if schema is None:
        return None
    return foxglove.Schema(name=schema.name, encoding=schema.encoding, data=bytes(schema.data))
