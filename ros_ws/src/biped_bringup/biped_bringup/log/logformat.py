"""The format of a run's log, both halves: what the recorder writes and what the replay (and
every reader) reads back.

MCAP with profile ``ros2``: schemas in ``ros2msg`` (the .msg text with its dependencies,
each after a line of 80 '=' and ``MSG: pkg/Type``), messages in ``cdr`` as they crossed the
wire, channel metadata ``offered_qos_profiles`` in rosbag2's YAML (version 9: policy names
as strings), log time = the message's header stamp (simulation time).
"""
from __future__ import annotations

import struct
from pathlib import Path

import yaml
from ament_index_python.packages import get_package_share_directory
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from biped_core.errors import BipedError
from biped_core.paths import parse_yaml

SEPARATOR = "=" * 80
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}
INFINITE = {"sec": 9223372036, "nsec": 854775807}      # RMW_DURATION_INFINITE


def _msg_text(pkg: str, typ: str) -> str:
    path = Path(get_package_share_directory(pkg)) / "msg" / f"{typ}.msg"
    try:
        return path.read_text()
    except OSError as exc:
        raise BipedError(f"no message definition for {pkg}/{typ} at {path}: {exc.strerror}") \
            from None


def _field_types(text: str, pkg: str) -> list[tuple[str, str]]:
    """The (package, type) of every complex field of a .msg text, in order."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        base = line.split()[0].split("[")[0].split("<=")[0]
        if base in PRIMITIVES:          # constants are always of a primitive type
            continue
        dep_pkg, _, dep = base.rpartition("/")
        out.append((dep_pkg or pkg, dep))
    return out


def message_definition(type_name: str) -> str:
    """The ros2msg schema of ``pkg/msg/Type``: its .msg text, then each dependency once,
    depth first, after a line of 80 '=' and ``MSG: pkg/Type``."""
    pkg, _, typ = type_name.split("/")
    parts, seen = [_msg_text(pkg, typ)], {(pkg, typ)}
    stack = list(reversed(_field_types(parts[0], pkg)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_text(*dep)
        parts.append(f"{SEPARATOR}\nMSG: {dep[0]}/{dep[1]}\n{text}")
        stack.extend(reversed(_field_types(text, dep[0])))
    return "\n".join(p.rstrip("\n") for p in parts) + "\n"


def _duration(d) -> dict:
    ns = d.nanoseconds
    if ns <= 0 or ns >= INFINITE["sec"] * 10 ** 9:
        return dict(INFINITE) if ns != 0 else {"sec": 0, "nsec": 0}
    return {"sec": ns // 10 ** 9, "nsec": ns % 10 ** 9}


def qos_yaml(profiles) -> str:
    """``offered_qos_profiles`` in rosbag2's format (version 9: policy names as strings)."""
    def name(policy_enum, value) -> str:
        try:
            return policy_enum(int(value)).name.lower()
        except ValueError:
            return "unknown"
    out = []
    for q in profiles:
        out.append({"history": name(HistoryPolicy, q.history), "depth": int(q.depth),
                    "reliability": name(ReliabilityPolicy, q.reliability),
                    "durability": name(DurabilityPolicy, q.durability),
                    "deadline": _duration(q.deadline), "lifespan": _duration(q.lifespan),
                    "liveliness": name(LivelinessPolicy, q.liveliness),
                    "liveliness_lease_duration": _duration(q.liveliness_lease_duration),
                    "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions)})
    return yaml.safe_dump(out, sort_keys=False)


def header_stamp_ns(data: bytes, in_sequence: bool = False) -> int:
    """The stamp that opens a recorded message (std_msgs/Header or Clock), from its CDR;
    with ``in_sequence`` (a MarkerArray), the stamp of the first element of the sequence
    that opens it. ValueError for an empty sequence."""
    little = data[1] == 1               # encapsulation CDR_LE = 0x0001
    fmt = "<" if little else ">"
    offset = 4
    if in_sequence:
        (n,) = struct.unpack_from(fmt + "I", data, offset)
        if n == 0:
            raise ValueError("an empty array carries no stamp")
        offset += 4
    sec, nsec = struct.unpack_from(fmt + "iI", data, offset)
    return sec * 1_000_000_000 + nsec


def qos_from_metadata(text: str, fallback: QoSProfile) -> QoSProfile:
    try:
        profiles = parse_yaml(text) or []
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
