"""A Foxglove WebSocket protocol client for the tests (the `websockets` package, subprotocol foxglove.sdk.v1).

It reads the server's frames in a thread of its own, so that the test's own thread can spin an rclpy probe
meanwhile: text frames are the protocol's JSON operations (serverInfo, advertise, unadvertise, status), binary
frames with opcode 0x01 are MessageData: uint32 subscription id, uint64 timestamp (ns), payload (all little
endian); the view's payloads are JSON.
"""

from __future__ import annotations

import json
import struct
import threading
import time
from dataclasses import dataclass
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01
_HEADER = struct.Struct("<BIQ")


@dataclass
class Received:
    topic: str
    subscription: int
    timestamp_ns: int
    doc: dict[str, Any]
    at: float  # time.monotonic() on receipt


def decode_message_data(frame: bytes) -> tuple[int, int, bytes]:
    """(subscription id, timestamp ns, payload) of a MessageData frame; ValueError for another frame."""
    if len(frame) < _HEADER.size or frame[0] != MESSAGE_DATA:
        raise ValueError(f"not a MessageData frame: opcode {frame[:1].hex()}, {len(frame)} bytes")
    _, subscription, timestamp = _HEADER.unpack_from(frame)
    return subscription, timestamp, frame[_HEADER.size:]


class FoxgloveClient:
    """Connects (retrying until `timeout` while the server starts), then collects in a background thread."""

    def __init__(self, url: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.ws = connect(url, subprotocols=[SUBPROTOCOL], proxy=None, compression=None, max_size=None,
                                  open_timeout=5).__enter__()  # closed by close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.subprotocol = self.ws.subprotocol
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}  # channel id -> advertised channel
        self.subscriptions: dict[int, str] = {}  # subscription id -> topic
        self.received: list[Received] = []
        self.other_frames: list[bytes] = []
        self.errors: list[str] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            for frame in self.ws:
                self._handle(frame)
        except ConnectionClosed:
            pass

    def _handle(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            op = json.loads(frame)
            with self._lock:
                if op["op"] == "serverInfo":
                    self.server_info = op
                elif op["op"] == "advertise":
                    self.channels.update({c["id"]: c for c in op["channels"]})
                elif op["op"] == "unadvertise":
                    for cid in op["channelIds"]:
                        self.channels.pop(cid, None)
                elif op["op"] == "status" and op.get("level", 0) >= 2:
                    self.errors.append(op.get("message", ""))
            return
        if frame[:1] != bytes([MESSAGE_DATA]):
            self.other_frames.append(frame)
            return
        sub, stamp, payload = decode_message_data(frame)
        with self._lock:
            topic = self.subscriptions.get(sub, "?")
        self.received.append(Received(topic, sub, stamp, json.loads(payload), time.monotonic()))

    def topics(self) -> dict[str, dict[str, Any]]:
        with self._lock:
            return {c["topic"]: c for c in self.channels.values()}

    def wait_channels(self, at_least: int, timeout: float = 10.0) -> dict[str, dict[str, Any]]:
        deadline = time.monotonic() + timeout
        while len(self.topics()) < at_least:
            if time.monotonic() > deadline:
                raise AssertionError(f"{len(self.topics())} channels advertised after {timeout:g} s: {self.topics()}")
            time.sleep(0.02)
        return self.topics()

    def subscribe(self, topics: list[str]) -> None:
        by_topic = self.topics()
        subs = []
        with self._lock:
            for topic in topics:
                sid = len(self.subscriptions) + 1
                self.subscriptions[sid] = topic
                subs.append({"id": sid, "channelId": by_topic[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def of(self, topic: str) -> list[Received]:
        return [r for r in list(self.received) if r.topic == topic]

    def close(self) -> None:
        self.ws.close()
        self._thread.join(timeout=10)
