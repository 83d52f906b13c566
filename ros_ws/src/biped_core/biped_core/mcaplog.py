"""Reading a run's MCAP log without ROS (mcap + mcap_ros2), also when it was cut short.

A log written by the recorder has a summary section and indexes; a log whose recorder was
killed has neither and may end inside a record. ``read_log`` reads an intact file through
its index and a truncated one sequentially, up to its last complete chunk.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from .errors import BipedError


@dataclass
class LogMessage:
    topic: str
    schema: str
    log_time: int           # [ns]
    data: bytes
    msg: object             # decoded (mcap_ros2 dynamic message)


@dataclass
class Log:
    path: str
    messages: list[LogMessage]
    channels: dict[str, dict] = field(default_factory=dict)   # topic -> {schema, metadata...}
    complete: bool = True                                      # False: cut short
    profile: str = ""

    def topic(self, name: str) -> list[LogMessage]:
        return [m for m in self.messages if m.topic == name]

    def counts(self) -> dict[str, int]:
        c: dict[str, int] = defaultdict(int)
        for m in self.messages:
            c[m.topic] += 1
        return dict(c)


def read_log(path: str | Path, decode: bool = True) -> Log:
    """All messages of a log in log-time order, decoded with their ros2msg schemas."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Header, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    p = Path(path)
    if not p.is_file():
        raise BipedError(f"no such log file: {p}")
    factory = DecoderFactory()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, object] = {}
    out: list[LogMessage] = []
    complete = True
    profile = ""
    with open(p, "rb") as f:
        reader = StreamReader(f, skip_magic=False)
        try:
            for rec in reader.records:
                if isinstance(rec, Header):
                    profile = rec.profile
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels[rec.channel_id]
                    sc = schemas.get(ch.schema_id)
                    msg = None
                    if decode:
                        dec = decoders.get(ch.id)
                        if dec is None:
                            dec = decoders[ch.id] = factory.decoder_for(ch.message_encoding, sc)
                        msg = dec(rec.data) if dec else None
                    out.append(LogMessage(ch.topic, sc.name if sc else "", rec.log_time,
                                          rec.data, msg))
        except (McapError, EOFError, ValueError, KeyError, OSError) as exc:
            complete = False
            if not out and not channels:
                raise BipedError(f"{p} is not a readable MCAP log: {exc}") from None
    out.sort(key=lambda m: m.log_time)      # stable: keeps arrival order at equal times
    info = {ch.topic: {"schema": schemas[ch.schema_id].name if ch.schema_id in schemas else "",
                       "schema_encoding": schemas[ch.schema_id].encoding
                       if ch.schema_id in schemas else "",
                       "message_encoding": ch.message_encoding, "metadata": dict(ch.metadata)}
            for ch in channels.values()}
    return Log(str(p), out, info, complete, profile)
