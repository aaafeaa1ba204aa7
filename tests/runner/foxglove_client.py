"""A Foxglove WebSocket client for the tests: the real protocol over a real socket.

It offers the SDK's subprotocol (``foxglove.sdk.v1``) and the spec's
(``foxglove.websocket.v1``), reads ``serverInfo`` and every ``advertise``, subscribes to
each channel as it is advertised, and collects the binary message frames (opcode 1:
subscription id u32, log time u64, payload; little endian) in the order they arrive,
until the server closes the connection or :meth:`close`.

It subscribes again when the server answers "Unknown channel ID": foxglove-sdk (0.30.3,
``websocket/connected_client.rs``, ``advertise_channels``) sends a new channel's
advertisement before it enters the client's channel map, so a subscription that arrives
in between is refused.  The Foxglove app does not retry (docs/manual/live.md, Limits).
"""

from __future__ import annotations

import json
import socket
import struct
import threading
import time
from dataclasses import dataclass, field

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

#: the SDK's name for the protocol, and the name older servers (and the spec) give it
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
MESSAGE_DATA = 0x01
#: subscriptions sent again after a refusal, at most (then the topic stays unsubscribed)
MAX_RETRIES = 50


@dataclass
class Received:
    """What a client got: the server's info, the channels advertised (by id) and each
    message as ``(topic, log_time, payload)``."""

    server_info: dict = field(default_factory=dict)
    channels: dict[int, dict] = field(default_factory=dict)
    messages: list[tuple[str, int, bytes]] = field(default_factory=list)

    def by_topic(self) -> dict[str, list[tuple[int, bytes]]]:
        out: dict[str, list[tuple[int, bytes]]] = {}
        for topic, log_time, payload in self.messages:
            out.setdefault(topic, []).append((log_time, payload))
        return out


class FoxgloveClient:
    """Connects at once and receives on a thread of its own."""

    def __init__(self, url: str, stop_after: int | None = None) -> None:
        self.url = url
        self.stop_after = stop_after  # disconnect after this many messages
        self.received = Received()
        self.refused = 0  # subscriptions the server refused (and that were sent again)
        self._left = False
        self._subscriptions: dict[int, int] = {}  # subscription id -> channel id
        self.first_message = threading.Event()
        self._connected = threading.Event()
        self._failure: BaseException | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        self._connected.wait(15)
        if self._failure is not None:
            raise self._failure
        assert self._socket.subprotocol in SUBPROTOCOLS

    def _run(self) -> None:
        try:
            with connect(self.url, subprotocols=list(SUBPROTOCOLS), max_size=None,
                         open_timeout=10) as self._socket:
                self._connected.set()
                self._receive()
        except BaseException as error:  # noqa: BLE001 - handed to the constructor
            self._failure = error
            self._connected.set()

    def _receive(self) -> None:
        try:
            for frame in self._socket:
                if self._left:
                    continue
                if isinstance(frame, str):
                    self._control(json.loads(frame))
                    continue
                assert frame[0] == MESSAGE_DATA, frame[:1]
                subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                channel = self.received.channels[self._subscriptions[subscription]]
                self.received.messages.append((channel["topic"], log_time, bytes(frame[13:])))
                self.first_message.set()
                if self.stop_after is not None and \
                        len(self.received.messages) >= self.stop_after:
                    # leave as a closed laptop does: the connection just ends (a
                    # closing handshake would wait behind the server's queued messages);
                    # what was already buffered is drained, unrecorded, until the end
                    self._socket.socket.shutdown(socket.SHUT_RDWR)
                    self.stop_after = None
                    self._left = True
        except ConnectionClosed:
            pass

    def _control(self, message: dict) -> None:
        op = message["op"]
        if op == "serverInfo":
            self.received.server_info = message
        elif op == "advertise":
            for channel in message["channels"]:
                self.received.channels[channel["id"]] = channel
            self._subscribe([channel["id"] for channel in message["channels"]])
        elif op == "status" and message["message"].startswith("Unknown channel ID: "):
            self.refused += 1
            channel_id = int(message["message"].rsplit(" ", 1)[1])
            if channel_id in self.received.channels and self.refused <= MAX_RETRIES:
                time.sleep(0.01)
                self._subscribe([channel_id])

    def _subscribe(self, channel_ids: list[int]) -> None:
        new = []
        for channel_id in channel_ids:
            subscription = len(self._subscriptions) + 1
            self._subscriptions[subscription] = channel_id
            new.append({"id": subscription, "channelId": channel_id})
        self._socket.send(json.dumps({"op": "subscribe", "subscriptions": new}))

    def wait(self, timeout: float = 120) -> Received:
        """Wait until the server closes the connection (the run ended)."""
        self._thread.join(timeout)
        assert not self._thread.is_alive(), "the live view did not close the connection"
        return self.received

    def close(self) -> None:
        self._socket.close()
        self._thread.join(10)
