"""Watching a run while it happens: the Foxglove WebSocket server and the pace of a run.

`LiveView` serves the run over the Foxglove WebSocket protocol with the Foxglove
SDK (its server is Rust and runs on its own threads): the recorder hands it every message
it writes to the log, on the same topics with the same schemas, so a viewer sees exactly
what the log will hold.  The view has a ``foxglove.Context`` of its own, so it never
writes into the log.

A viewer that connects late still gets the run's set-up and models: the messages on
`LATCHED_TOPICS` are kept and sent again whenever a
client subscribes to their topic after they were written.  The SDK's Python API cannot
address one client (its ``Client`` has no sink id), so viewers already subscribed to that
topic get that copy again.  A viewer that cannot keep up loses its oldest queued messages
(the SDK's per-client backlog, `DEFAULT_BACKLOG` messages); the run never waits for
a viewer.

`Pacer` slows a run to a chosen multiple of real time so that a person can follow.
"""

from __future__ import annotations

import ipaddress
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener

from crm_cosim.cosim.protocols import Observer
from crm_cosim.errors import UsageError

#: where ``--live`` listens when no address is given (the Foxglove app's default port)
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765

#: messages queued per client before the oldest are dropped (about 10-30 MB for a slow
#: client at the sizes of our messages; the SDK's own default, 1024, drops a burst such
#: as the cluster states written after a fit)
DEFAULT_BACKLOG = 100_000


class LiveViewError(UsageError):
    """The live view cannot start (a bad address, a port in use, a bad pace)."""


@dataclass(frozen=True)
class Address:
    """Where the live view listens."""

    host: str
    port: int

    def __str__(self) -> str:
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"


def parse_address(text: str) -> Address:
    """``HOST:PORT``, ``HOST``, ``:PORT`` or ``PORT`` (``[::1]:PORT`` for IPv6) → an
    `Address`; the missing parts are the defaults.  Port 0 picks a free port."""
    text = text.strip()
    host, port_text = DEFAULT_HOST, str(DEFAULT_PORT)
    if text.startswith("["):
        inner, _, rest = text[1:].partition("]")
        host = inner
        if rest:
            if not rest.startswith(":"):
                raise LiveViewError(f"--live: cannot read address {text!r} (expected "
                                    "HOST:PORT)")
            port_text = rest[1:]
    elif text.isdigit():
        port_text = text
    elif text.count(":") == 1:
        host_part, port_text = text.split(":")
        host = host_part or DEFAULT_HOST
    elif ":" in text:  # a bare IPv6 address
        host = text
    elif text:
        host = text
    try:
        port = int(port_text)
    except ValueError:
        raise LiveViewError(f"--live: port {port_text!r} of {text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise LiveViewError(f"--live: port {port} of {text!r} is out of range (0-65535)")
    if not host:
        raise LiveViewError(f"--live: cannot read address {text!r} (expected HOST:PORT)")
    return Address(host, port)


def is_loopback(host: str) -> bool:
    """Whether every address ``host`` resolves to is on this machine only."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(info[4][0].split("%")[0]).is_loopback
                               for info in infos)


class LiveView(ServerListener):
    """A Foxglove WebSocket server showing one run.

    Made before the recorder and given to it (``MCAPRecorder(..., live=view)``); stopped
    with `stop` when the run is over.

    Example::

        view = LiveView(Address("127.0.0.1", 8765))
        recorder = MCAPRecorder("logs/run.mcap", config=..., live=view)
        ...
        view.stop()
    """

    def __init__(self, address: Address, name: str = "crm-cosim",
                 backlog: int = DEFAULT_BACKLOG) -> None:
        self.address = address
        self._context = foxglove.Context()
        self._latched: dict[int, tuple[Any, list[tuple[bytes, int]]]] = {}
        self._lock = threading.Lock()
        self.subscriptions = 0
        self._stopped = False
        try:
            self._server = foxglove.start_server(
                name=name, host=address.host, port=address.port, context=self._context,
                server_listener=self, message_backlog_size=backlog)
        except (RuntimeError, OverflowError, ValueError) as error:
            reason = str(error).removeprefix("FoxgloveError: ")
            raise LiveViewError(f"--live: cannot listen on {address}: {reason}") from None
        self.port = self._server.port

    @property
    def url(self) -> str:
        """The address a Foxglove client opens (``ws://HOST:PORT``)."""
        host = f"[{self.address.host}]" if ":" in self.address.host else self.address.host
        return f"ws://{host}:{self.port}"

    def channel(self, topic: str, schema: foxglove.Schema, metadata: dict[str, str],
                latched: bool = False) -> Callable[[bytes, int], None]:
        """Advertise ``topic`` to viewers; returns its ``log(data, log_time_ns)``."""
        channel = foxglove.Channel(topic, schema=schema, message_encoding="json",
                                   context=self._context, metadata=metadata)
        log = channel.base.log
        if not latched:
            return log
        kept: list[tuple[bytes, int]] = []
        self._latched[channel.id()] = (log, kept)

        def log_and_keep(data: bytes, log_time: int) -> None:
            with self._lock:
                kept.append((data, log_time))
                log(data, log_time)
        return log_and_keep

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        """A viewer subscribed (called on the server's thread): a latched topic's messages
        so far go out again, so a late viewer has them too."""
        self.subscriptions += 1
        entry = self._latched.get(channel.id)
        if entry is None:
            return
        log, kept = entry
        with self._lock:
            for data, log_time in kept:
                log(data, log_time)

    def stop(self, linger: float = 0.5) -> None:
        """Stop listening and close the connections; idempotent.  When a viewer has
        subscribed, wait ``linger`` seconds first, so that what is queued for it (the
        run's last messages, ``/metrics``) still goes out."""
        if self.subscriptions and linger > 0 and not self._stopped:
            time.sleep(linger)
        self._stopped = True
        self._server.stop()


class Pacer(Observer):
    """Holds each step back until the wall clock has caught up with ``factor`` × the
    simulated time (``factor`` 1 is real time, 0.5 half of it).  The clock restarts at
    every phase start, so the fits between phases do not make the next phase rush.
    ``stopping`` says when the run is asked to stop (a Ctrl-C), which ends a wait at once.
    """

    #: longest single sleep: a stop request is seen within this
    slice_seconds = 0.05

    def __init__(self, factor: float, stopping: Callable[[], bool] = lambda: False) -> None:
        if not factor > 0:
            raise LiveViewError(f"--pace: expected a factor > 0, got {factor!r}")
        self.factor = float(factor)
        self.stopping = stopping
        self._t0 = 0.0
        self._wall0 = 0.0

    def on_phase_start(self, name: str, t: float, duration: float) -> None:
        self._t0, self._wall0 = t, time.perf_counter()

    def on_step(self, t: float, plant: str, inputs: Any, outputs: Any) -> None:
        due = self._wall0 + (t - self._t0) / self.factor
        while True:
            wait = due - time.perf_counter()
            if wait <= 0 or self.stopping():
                return
            time.sleep(min(wait, self.slice_seconds))
