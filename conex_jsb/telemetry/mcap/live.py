"""The log's channels served live: foxglove-sdk's WebSocket server (the foxglove.websocket.v1 protocol the
Foxglove app speaks). McapSink hands it every message it writes, the same JSON bytes on the same topic and
schema, stamped with the simulation time (ns)."""
from __future__ import annotations

from .foxglove import TOPICS, schema_bytes

def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (port 0: any free one) for ``--foxglove``; a bad one is a ValueError naming it."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ValueError(f"--foxglove {text!r}: expected HOST:PORT with a port 0..65535")
    return host, int(port)


class LiveServer:
    """A foxglove-sdk WebSocket server in its own context (so nothing else logged in the process shows)."""

    def __init__(self, address: str):
        import foxglove

        host, port = parse_address(address)
        self._fg = foxglove
        self.context = foxglove.Context()
        # a viewer that falls behind keeps up to 10 s of a 100 Hz run's messages queued before it is dropped
        self.server = foxglove.start_server(name="conex-jsb", host=host, port=port, context=self.context,
                                            message_backlog_size=10_000)
        self.address = f"{host}:{self.server.port}"
        self._channels: dict = {}

    def log(self, topic: str, log_ns: int, data: bytes) -> None:
        ch = self._channels.get(topic)
        if ch is None:
            name = TOPICS[topic]
            schema = self._fg.Schema(name=name, encoding="jsonschema", data=schema_bytes(name))
            ch = self._channels[topic] = self._fg.Channel(topic, message_encoding="json", schema=schema,
                                                          context=self.context)
        ch.log(data, log_time=int(log_ns))

    def close(self) -> None:
        self.server.stop()
