"""Replay a run's MCAP log onto its topics, in log-time order, at a chosen rate.

Each channel gets a publisher with the type of its schema and the QoS its publishers
offered (``offered_qos_profiles``); messages go out as the recorded CDR bytes. The log is
read twice and never held: once to check it and learn its channels (``read_log`` keeping
nothing), once to stream its messages (``mcaplog.stream_messages``), so that an hour-long
log costs no more memory than a minute's.
"""
from __future__ import annotations

import time

import rclpy
from rclpy.node import Node

from biped_bringup import topics as T
from biped_bringup.log.logformat import qos_from_metadata
from biped_bringup.nodeutil import check_stop
from biped_core.errors import BipedError
from biped_core.mcaplog import read_log, stream_messages


class Replayer(Node):
    def __init__(self, path: str, topics: list[str] | None = None):
        super().__init__("biped_replay")
        self.path, self.topics = path, topics
        self.log = read_log(path, decode=False, topics=())      # checked, nothing kept
        self.complete, self.damage = self.log.complete, self.log.damage
        self.publishers_ = {}
        for topic, info in self.log.channels.items():
            if topics and topic not in topics:
                continue
            known = T.BY_NAME.get(topic)
            type_name = info["schema"]
            pkg, _, typ = type_name.partition("/msg/")
            try:
                msg_class = getattr(__import__(f"{pkg}.msg", fromlist=[typ]), typ)
            except (ImportError, AttributeError):
                raise BipedError(f"cannot replay {topic}: message type {type_name} is not "
                                 f"available") from None
            qos = qos_from_metadata(info["metadata"].get("offered_qos_profiles", ""),
                                    known.qos if known else T.QOS_RELIABLE)
            self.publishers_[topic] = self.create_publisher(msg_class, topic, qos)

    def wait_for_subscribers(self, topics: list[str], timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(self.count_subscribers(t) > 0 for t in topics):
                return
            check_stop()
            rclpy.spin_once(self, timeout_sec=0.05)

    def run(self, rate: float = 1.0) -> int:
        """Publish every message; ``rate`` = sim seconds per wall second (0: no pacing)."""
        if rate < 0:
            raise BipedError("--rate must be >= 0")
        n, t_log0, t_wall0 = 0, None, time.monotonic()
        for topic, _schema, log_time, data in stream_messages(self.path, self.topics):
            check_stop()
            t_log0 = log_time if t_log0 is None else t_log0
            if rate > 0:
                delay = t_wall0 + (log_time - t_log0) * 1e-9 / rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            self.publishers_[topic].publish(data)
            n += 1
        return n

