"""Reading a run's MCAP log without ROS (mcap + mcap_ros2), also when it is damaged.

A log written by the recorder ends with a summary section and a footer. A log whose
recorder was killed has neither and may end inside a record; a log damaged on disk may
have a chunk whose checksum no longer matches. ``read_log`` reads the file in order,
checks every chunk's CRC, and keeps what precedes the first damage: the result says
whether the log is complete, and if not, what was lost and where (``damage``). A log whose
recorder never received some messages of the run (its metadata record ``biped_recorder``
counts them) is not complete either. A file that holds nothing readable raises BipedError
with one line saying why.
"""
from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from .errors import BipedError


@dataclass(slots=True)
class LogMessage:
    topic: str
    schema: str
    log_time: int           # [ns]
    data: bytes
    msg: object             # decoded (mcap_ros2 dynamic message)


@dataclass
class Log:
    path: str
    messages: list[LogMessage]        # those of the topics asked for
    channels: dict[str, dict] = field(default_factory=dict)   # topic -> {schema, metadata...}
    complete: bool = True                                      # False: cut short or damaged
    profile: str = ""
    damage: str = ""        # what was lost, when not complete
    message_counts: dict[str, int] = field(default_factory=dict)   # every topic's, read

    def topic(self, name: str) -> list[LogMessage]:
        return [m for m in self.messages if m.topic == name]

    def counts(self) -> dict[str, int]:
        """Readable messages per topic, kept or not."""
        return dict(self.message_counts)


def _describe(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _summary_damage(f, footer, size: int) -> str:
    """'' if the summary section matches the footer's CRC (or has none), else what is
    wrong: the summary holds the indexes other readers seek with."""
    import struct
    import zlib

    from mcap.opcode import Opcode
    if not footer.summary_crc or not footer.summary_start:
        return ""
    footer_start = size - 8 - (1 + 8 + 20)             # magic, then the footer record
    here = f.tell()
    f.seek(footer.summary_start)
    summary = f.read(footer_start - footer.summary_start)
    f.seek(here)
    crc = zlib.crc32(summary)
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, footer.summary_start,
                                 footer.summary_offset_start), crc)
    return "" if crc == footer.summary_crc else \
        "its summary section (the index other readers seek with) fails its CRC"


# The recorder's metadata record: {"lost": JSON {topic: count}}, the messages of its
# one-publisher topics that never reached it. A log that lacks some is not complete.
LOST_METADATA = "biped_recorder"


def _lost_damage(lost: dict) -> str:
    parts = [f"{int(n)} on {t}" for t, n in sorted(lost.items()) if int(n) > 0]
    return ("the recorder never received " + ", ".join(parts) +
            " (the publishers' history overflowed while it lagged)") if parts else ""


def read_log(path: str | Path, decode: bool = True,
             topics: Collection[str] | None = None,
             slim: Mapping[str, Callable[[object], object]] | None = None) -> Log:
    """All readable messages of a log in log-time order, decoded with their schemas; with
    ``topics``, only those of these topics are kept (every message is still read and its
    chunk's CRC checked, so ``topics=()`` checks a log in constant memory). ``slim`` maps a
    topic to a function of its decoded messages: its result is kept instead, without the
    bytes, or nothing if it is None (the function keeps what it needs: a long run has
    millions of 1 kHz messages, which kept whole would not fit in memory)."""
    from mcap.records import Channel, DataEnd, Footer, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    p = Path(path)
    if p.is_dir():
        raise BipedError(f"{p} is a folder, not an MCAP log file")
    if not p.exists():
        raise BipedError(f"no such log file: {p}")
    try:
        size = p.stat().st_size
        f = open(p, "rb")
    except OSError as exc:
        raise BipedError(f"cannot read the log {p}: {exc.strerror}") from None
    if size == 0:
        f.close()
        raise BipedError(f"{p} is empty: not an MCAP log")
    factory = DecoderFactory()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, object] = {}
    out: list[LogMessage] = []
    counts: Counter = Counter()
    damage = ""
    lost: dict = {}
    undecodable = 0
    profile = ""
    footer = in_summary = False
    with f:
        reader = StreamReader(f, skip_magic=False, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Footer):
                    footer = True
                    damage = _summary_damage(f, rec, size)
                elif isinstance(rec, DataEnd):
                    in_summary = True          # the summary repeats what was read already
                elif in_summary:
                    continue
                elif isinstance(rec, Header):
                    profile = rec.profile
                elif isinstance(rec, Metadata) and rec.name == LOST_METADATA:
                    try:
                        lost = json.loads(rec.metadata.get("lost", "{}"))
                    except ValueError:
                        lost = {"(unreadable count)": 1}
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        raise ValueError(f"a message of unknown channel {rec.channel_id}")
                    counts[ch.topic] += 1
                    if topics is not None and ch.topic not in topics:
                        continue
                    sc = schemas.get(ch.schema_id)
                    msg = None
                    if decode:
                        dec = decoders.get(ch.id)
                        if dec is None:
                            dec = decoders[ch.id] = factory.decoder_for(ch.message_encoding, sc)
                        try:
                            msg = dec(rec.data) if dec else None
                        except Exception:         # noqa: BLE001 - a damaged payload
                            undecodable += 1
                            counts[ch.topic] -= 1
                            continue
                    data = rec.data
                    if slim and msg is not None and ch.topic in slim:
                        msg, data = slim[ch.topic](msg), b""
                        if msg is None:             # the caller keeps what it needs of it
                            continue
                    out.append(LogMessage(ch.topic, sc.name if sc else "", rec.log_time,
                                          data, msg))
        except Exception as exc:                  # noqa: BLE001 - any damage ends the read
            where = f.tell() if not f.closed else size
            damage = f"unreadable from about byte {where} of {size} ({_describe(exc)})"
        if not damage and not footer:
            damage = f"ends after {size} bytes without its summary and footer (cut short)"
    if undecodable:
        damage = (damage + "; " if damage else "") + f"{undecodable} message(s) not decodable"
    if _lost_damage(lost):
        damage = (damage + "; " if damage else "") + _lost_damage(lost)
    if not out and not channels:
        raise BipedError(f"{p} is not a readable MCAP log: {damage or 'no records'}")
    out.sort(key=lambda m: m.log_time)      # stable: keeps arrival order at equal times
    info = {ch.topic: {"schema": schemas[ch.schema_id].name if ch.schema_id in schemas else "",
                       "schema_encoding": schemas[ch.schema_id].encoding
                       if ch.schema_id in schemas else "",
                       "message_encoding": ch.message_encoding, "metadata": dict(ch.metadata)}
            for ch in channels.values()}
    return Log(str(p), out, info, not damage, profile, damage, dict(counts))


def empty_log(path: str | Path) -> bool:
    """The file is a finished MCAP log that holds no channel and no message (its recorder
    stopped before the first one), read from its summary alone: no read through the file."""
    from mcap.reader import make_reader
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:           # noqa: BLE001 - missing, unfinished or damaged: not "empty"
        return False
    stats = summary.statistics if summary is not None else None
    return stats is not None and stats.message_count == 0 and stats.channel_count == 0


REORDER_WINDOW_NS = 10 * 10 ** 9     # [ns] how far a message may follow later ones in a file


def stream_messages(path: str | Path, topics: Collection[str] | None = None):
    """The messages of a log in log-time order, one at a time and without keeping them:
    (topic, schema name, log time [ns], CDR bytes). The recorder writes each topic in
    arrival order; a message may follow messages of a later log time in the file by less than
    ``REORDER_WINDOW_NS`` (a recorder lags by a few seconds at most), which a heap of that
    window puts in order. Reading stops at the first damage (``read_log`` says what)."""
    import heapq

    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    schemas: dict[int, str] = {}
    channels: dict[int, Channel] = {}
    heap: list = []
    n = 0
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None or (topics is not None and ch.topic not in topics):
                        continue
                    n += 1
                    heapq.heappush(heap, (rec.log_time, n, ch.topic, schemas.get(ch.schema_id, ""),
                                          rec.data))
                    while heap and heap[0][0] < rec.log_time - REORDER_WINDOW_NS:
                        t, _, topic, schema, data = heapq.heappop(heap)
                        yield topic, schema, t, data
        except Exception:            # noqa: BLE001 - damage: what precedes it is replayed
            pass
    while heap:
        t, _, topic, schema, data = heapq.heappop(heap)
        yield topic, schema, t, data
