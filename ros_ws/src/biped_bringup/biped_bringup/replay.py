"""Replay a run's MCAP log onto its topics, in log-time order, at a chosen rate.

Each channel gets a publisher with the type of its schema and the QoS its publishers
offered (``offered_qos_profiles``); messages go out as the recorded CDR bytes.
"""
from __future__ import annotations

import time

import rclpy
import yaml
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from biped_bringup import topics as T
from biped_bringup.nodeutil import check_stop
from biped_core.errors import BipedError
from biped_core.mcaplog import read_log


def qos_from_metadata(text: str, fallback: QoSProfile) -> QoSProfile:
    try:
        profiles = yaml.safe_load(text) or []
        p = profiles[0]
    except (yaml.YAMLError, IndexError, TypeError, KeyError):
        return fallback
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if p.get("history") == "keep_all"
        else HistoryPolicy.KEEP_LAST,
        depth=max(1, int(p.get("depth") or 1)),
        reliability=ReliabilityPolicy.BEST_EFFORT if p.get("reliability") == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if p.get("durability") == "transient_local"
        else DurabilityPolicy.VOLATILE)


class Replayer(Node):
    def __init__(self, path: str, topics: list[str] | None = None):
        super().__init__("biped_replay")
        self.log = read_log(path, decode=False, topics=topics or None)
        self.messages = self.log.messages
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
        if not self.messages:
            return 0
        t_log0 = self.messages[0].log_time
        t_wall0 = time.monotonic()
        for m in self.messages:
            check_stop()
            if rate > 0:
                due = t_wall0 + (m.log_time - t_log0) * 1e-9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            self.publishers_[m.topic].publish(m.data)
        return len(self.messages)


def main(args=None) -> int:
    """``biped_replay LOG [--rate R] [--wait S]``: the same as ``biped-ros replay``."""
    import sys

    from biped_bringup.cli import main as cli_main
    return cli_main(["replay", *(sys.argv[1:] if args is None else args)])
