"""The live view without a ROS install: a Foxglove WebSocket server (the foxglove-sdk
package) that the recorder feeds with every message it records, as the CDR bytes that
crossed the wire, with the same ros2msg schemas as the log. Foxglove's app connects to it
with *Open connection → Foxglove WebSocket → ws://HOST:PORT*.

Messages reach the server when the recorder drains its readers (20 times a second), so
the view lags the simulation by at most 50 ms; the 1 kHz loop is not touched.
"""
from __future__ import annotations

import errno
import socket

from biped_core.errors import BipedError, InputError

HOST = "127.0.0.1"


def check_port(port: int, host: str = HOST) -> None:
    """InputError unless ``port`` is one a server can listen on here now."""
    if not 1 <= port <= 65535:
        raise InputError(f"--foxglove {port}: a port is 1..65535")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            why = "is in use" if exc.errno == errno.EADDRINUSE else f"cannot be used " \
                f"({exc.strerror})"
            raise InputError(f"--foxglove {port}: port {port} on {host} {why}") from None


class LiveView:
    """One Foxglove WebSocket server with a channel per topic, all of them made before it
    serves: ``topics`` maps each topic to its (type name, ros2msg schema). A client finds
    every channel advertised when it connects (a channel made at its topic's first message,
    as before, could be advertised to a client that then subscribed in vain: the SDK said
    "unknown channel" once in a loaded test run)."""

    def __init__(self, port: int, topics: dict[str, tuple[str, str]], host: str = HOST):
        # Only a run that asks for the live view loads the SDK.
        try:
            import foxglove
        except ImportError as exc:
            raise BipedError(f"the live view needs the foxglove-sdk package ({exc}); "
                             f"make setup installs it") from None

        self.channels = {
            name: foxglove.Channel(name, message_encoding="cdr",
                                   schema=foxglove.Schema(name=type_name, encoding="ros2msg",
                                                          data=schema.encode()))
            for name, (type_name, schema) in topics.items()}
        try:
            self.server = foxglove.start_server(name="biped", host=host, port=port)
        except Exception as exc:             # the SDK's own error types: say it in one line
            raise BipedError(f"cannot serve the live view on {host}:{port}: {exc}") from None

    @property
    def port(self) -> int:
        return self.server.port

    def log(self, topic: str, data: bytes, t_ns: int) -> None:
        self.channels[topic].log(data, log_time=t_ns)

    def stop(self) -> None:
        self.server.stop()
