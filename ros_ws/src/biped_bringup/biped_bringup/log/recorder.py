"""biped_recorder: every biped topic and /joint_states to a rosbag2-compatible MCAP file.

Profile ``ros2``, schemas ``ros2msg`` (the .msg text with its dependencies), messages in
``cdr`` exactly as they crossed the wire (raw subscriptions: no re-serialization), channel
metadata ``offered_qos_profiles`` from the publishers, log time = simulation time (the
header stamp). Chunks are small and flushed to disk as they close, so a file cut short by
a kill is readable up to its last chunk; Ctrl-C and SIGTERM finish the file properly.
"""
from __future__ import annotations

import json
import os
import struct
import sys
from pathlib import Path

from biped_core.processes import not_sourced

try:
    import rclpy
    from mcap.writer import CompressionType, Writer
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

    from biped_bringup import topics as T
    from biped_bringup.log.live import HOST as LIVE_HOST
    from biped_bringup.log.live import LiveView
    from biped_bringup.log.logformat import header_stamp_ns, message_definition, qos_yaml
    from biped_bringup.nodeutil import run_node
    from biped_core.errors import BipedError
    from biped_core.mcaplog import LOST_METADATA
except ImportError as exc:                           # pragma: no cover - a user's set-up error
    not_sourced("biped_recorder", exc)

DRAIN_HZ = 20
READER_DEPTH = 5000      # messages a reader holds between drains (2.5 s of 2 kHz traffic)


class RecorderNode(Node):
    def __init__(self):
        super().__init__(T.RECORDER_NODE)
        out = self.declare_parameter("output", "", ParameterDescriptor(
            description="MCAP file to write (required)")).value
        chunk_kb = self.declare_parameter("chunk_kb", 64, ParameterDescriptor(
            description="chunk size [KiB]: at most this much is lost if the process is killed"
        )).value
        port = self.declare_parameter("foxglove_port", 0, ParameterDescriptor(
            description="also serve every recorded message live to Foxglove's app on this "
                        "port of 127.0.0.1 (0: no live view)")).value
        if not out:
            raise BipedError("parameter 'output' (the MCAP file) is required")
        self.path = Path(out)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.stream = open(self.path, "wb")
        except OSError as exc:
            raise BipedError(f"cannot write the log {self.path}: {exc.strerror}") from None
        # Every chunk and the whole data section carry CRCs, so that a reader can tell a
        # damaged file from a good one.
        self.writer = Writer(self.stream, chunk_size=chunk_kb * 1024,
                             compression=CompressionType.ZSTD, enable_crcs=True,
                             enable_data_crcs=True)
        self.writer.start(profile="ros2", library="biped_bringup recorder")
        self.channels: dict[str, int] = {}
        # topic -> its ros2msg schema, for the log and the live view
        self.schemas = {t.name: message_definition(t.type_name) for t in T.ALL_TOPICS}
        self.sequence: dict[str, int] = {}
        self.count = 0
        self.dropped: dict[str, int] = {}
        self.lost: dict[str, int] = {}          # sequenced topics: messages never received
        self._last_seq: dict[str, int] = {}
        self.closed = False
        # The readers live on a second node that no executor spins: a timer drains them
        # DRAIN_HZ times a second. At 1 kHz lockstep, waking the executor for every message
        # would cost the recorder half a core, taken from the simulator and the controller.
        self.readers = rclpy.create_node(f"{T.RECORDER_NODE}_readers",
                                         context=self.context)
        self.subs = []
        for topic in T.ALL_TOPICS:
            qos = QoSProfile(history=topic.qos.history, depth=READER_DEPTH,
                             reliability=topic.qos.reliability, durability=topic.qos.durability)
            self.subs.append((topic, self.readers.create_subscription(
                topic.msg_class, topic.name, lambda _m: None, qos, raw=True)))
        self.live = LiveView(port, {t.name: (t.type_name, self.schemas[t.name])
                                    for t in T.ALL_TOPICS}) if port else None
        if self.live is not None:
            self.get_logger().info(f"live view: ws://{LIVE_HOST}:{self.live.port}")
        self.create_timer(1.0 / DRAIN_HZ, self._drain)
        self.create_timer(0.2, self.flush)
        self.get_logger().info(f"recording {len(T.ALL_TOPICS)} topics to {self.path}")

    def _channel(self, topic: T.Topic) -> int:
        cid = self.channels.get(topic.name)
        if cid is None:
            schema = self.writer.register_schema(name=topic.type_name, encoding="ros2msg",
                                                 data=self.schemas[topic.name].encode())
            offered = [i.qos_profile for i in
                       self.readers.get_publishers_info_by_topic(topic.name)]
            cid = self.writer.register_channel(
                topic=topic.name, message_encoding="cdr", schema_id=schema,
                metadata={"offered_qos_profiles": qos_yaml(offered or [topic.qos])})
            self.channels[topic.name] = cid
            self.sequence[topic.name] = 0
        return cid

    def _write(self, topic: T.Topic, data: bytes) -> None:
        """Log one message at its stamp; a message whose stamp cannot be a log time (a
        negative or truncated stamp) is counted, reported and left out."""
        try:
            t = header_stamp_ns(data, topic.stamp_in_sequence)
            if not 0 <= t < 2 ** 63:
                raise ValueError(f"stamp {t} ns is not a valid log time")
        except (struct.error, ValueError, IndexError) as exc:
            n = self.dropped.get(topic.name, 0)
            self.dropped[topic.name] = n + 1
            if n == 0:
                self.get_logger().warning(f"left a message on {topic.name} out of the log "
                                          f"({exc}); further ones are counted")
            return
        cid = self._channel(topic)
        self.sequence[topic.name] += 1
        self.writer.add_message(channel_id=cid, log_time=t, publish_time=t, data=data,
                                sequence=self.sequence[topic.name])
        self.count += 1
        if self.live is not None:
            self.live.log(topic.name, data, t)

    def _drain(self) -> None:
        """Take every message waiting on any reader, in arrival order per topic."""
        if self.closed:
            return
        for topic, sub in self.subs:
            while True:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, True)
                if got is None:
                    break
                if topic.sequenced:
                    self._count_lost(topic, got[1])
                self._write(topic, got[0])

    def _count_lost(self, topic: T.Topic, info) -> None:
        """Messages of a one-publisher topic that never arrived: the gaps in the publisher's
        sequence numbers after the first message received, counted and said once. (What a
        volatile topic sent before the recorder matched is not delivered by design.)"""
        seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
        if not seq or seq < 0 or seq >= 2 ** 63:      # an rmw without sequence numbers
            return
        last = self._last_seq.get(topic.name)
        if last is None:
            last = seq - 1
        if seq > last + 1:
            n = self.lost.get(topic.name, 0)
            self.lost[topic.name] = n + seq - last - 1
            if n == 0:
                self.get_logger().error(
                    f"lost {seq - last - 1} message(s) on {topic.name} (the publisher's "
                    f"history overflowed while the recorder lagged); the log will say so")
        self._last_seq[topic.name] = max(last, seq)

    def flush(self) -> None:
        if not self.closed:
            self.stream.flush()

    def close(self) -> None:
        """Finish the file (summary, indexes) and close it."""
        if self.closed:
            return
        try:
            self._drain()
        except Exception as exc:        # keep what was written; say what was not
            print(f"biped_recorder: could not drain the last messages: {exc}", file=sys.stderr)
        self.closed = True
        self.readers.destroy_node()
        if self.live is not None:
            self.live.stop()
        # What the file lacks although the run sent it: a reader marks such a log damaged.
        self.writer.add_metadata(LOST_METADATA, {"lost": json.dumps(self.lost)})
        self.writer.finish()
        self.stream.flush()
        os.fsync(self.stream.fileno())
        self.stream.close()
        # The ROS context may already be shut down (SIGTERM): report on stderr.
        left_out = "".join(f"; left out {n} on {t} (invalid stamps)"
                           for t, n in self.dropped.items())
        left_out += "".join(f"; LOST {n} on {t} (never received)" for t, n in self.lost.items())
        print(f"biped_recorder: wrote {self.count} messages to {self.path}{left_out}",
              file=sys.stderr)


def main(args=None) -> None:
    run_node(RecorderNode, "biped_recorder", args)


if __name__ == "__main__":
    main()
