"""Streaming read of the topics the metrics need into plain numpy arrays.

Raw messages are buffered per topic and decoded CHUNK at a time (``bulk_decode.decode``), so
memory holds at most CHUNK raw messages per topic plus the decoded columns (a stamp, a
frame index and two or three doubles per message), never a list of message objects.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from accompany_ros.evaluate import bulk_decode
from accompany_ros.evaluate.errors import EvalError
from accompany_ros.evaluate.source import READ_ERRORS, Source, _why

CHUNK = 8192  # raw messages per topic decoded at once

Array = NDArray[np.float64]

KINDS: dict[str, dict[str, str]] = {
    "person": bulk_decode.POSE_TYPES,
    "robot": bulk_decode.POSE_TYPES,
    "cmd": bulk_decode.TWIST_TYPES,
    "obstacles": bulk_decode.OBSTACLE_TYPES,
}
#: roles read message by message, not into a Stream: obstacle sets, the formation state and
#: the behaviour layer's mode (both std_msgs/Header, the state in frame_id)
SIDE_ROLES = ("obstacles", "formation", "behaviour")
#: the formation state's message type (the controller's ``~/formation``)
FORMATION_TYPE = "std_msgs/msg/Header"
ROLE_TYPES_TEXT = {
    "person": "PoseStamped, PoseWithCovarianceStamped or Odometry",
    "robot": "Odometry, PoseStamped or PoseWithCovarianceStamped",
    "cmd": "Twist or TwistStamped",
    "obstacles": "PoseArray",
}


@dataclasses.dataclass
class Stream:
    """One topic's decoded samples, in bag order."""

    topic: str
    msgtype: str
    log_ns: NDArray[np.int64]
    stamp_ns: NDArray[np.int64] | None  # None: the type has no header
    frames: list[str]
    frame_idx: NDArray[np.int32]
    values: Array  # (n, 3) x, y, yaw or (n, 2) v, w
    child: str | None = None
    generic: int = 0  # messages that needed generic deserialization
    bad: int = 0  # messages dropped because they do not decode as ``msgtype``

    def __len__(self) -> int:
        return len(self.log_ns)


@dataclasses.dataclass
class ObstacleStream:
    """PoseArray messages: per message its stamp, frame and (k, 2) centres."""

    topic: str
    stamp_ns: list[int]
    log_ns: list[int]
    frames: list[str]
    centres: list[Array]
    bad: int = 0  # messages that did not decode as PoseArray


@dataclasses.dataclass
class FormationStream:
    """The controller's formation state (std_msgs/Header: stamp, frame_id = state name)."""

    topic: str
    stamp_ns: list[int]
    log_ns: list[int]
    states: list[str]
    bad: int = 0  # messages that did not decode as Header


class _Buffer:
    __slots__ = ("topic", "msgtype", "kind", "raws", "times", "batches", "generic", "bad", "deser", "cdr")

    def __init__(self, topic: str, msgtype: str, kind: str, deser: Callable[[bytes, str], Any], use_cdr: bool) -> None:
        self.topic, self.msgtype, self.kind = topic, msgtype, kind
        self.raws: list[bytes] = []
        self.times: list[int] = []
        self.batches: list[tuple[NDArray[np.int64], bulk_decode.Batch]] = []
        self.generic = 0
        self.bad = 0
        self.deser = deser
        self.cdr = use_cdr

    def flush(self) -> None:
        if not self.raws:
            return
        batch = bulk_decode.decode(self.kind, self.raws, self.msgtype) if self.cdr else None
        if batch is None:
            batch = self._generic()
            self.generic += len(self.raws)
        times = np.asarray(self.times, np.int64)
        if batch.bad is not None and np.any(batch.bad):
            keep = ~batch.bad
            self.bad += int(np.sum(batch.bad))
            times = times[keep]
            batch = bulk_decode.Batch(None if batch.stamp_ns is None else batch.stamp_ns[keep], batch.frame,
                              batch.frame_idx[keep], batch.values[keep], batch.child)
        self.batches.append((times, batch))
        self.raws, self.times = [], []

    def _generic(self) -> bulk_decode.Batch:
        n = len(self.raws)
        twist = self.kind.startswith("twist")
        values = np.empty((n, 2 if twist else 3))
        stamps = np.zeros(n, np.int64)
        names: dict[str, int] = {}
        idx = np.zeros(n, np.int32)
        child: str | None = None
        bad = np.zeros(n, bool)
        for i, raw in enumerate(self.raws):
            try:
                msg = self.deser(raw, self.msgtype)
            except READ_ERRORS:  # a payload that is not CDR of its type: one bad message
                bad[i] = True
                continue
            header = getattr(msg, "header", None)
            if header is not None:
                stamps[i] = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
                idx[i] = names.setdefault(str(header.frame_id), len(names))
            if twist:
                tw = getattr(msg, "twist", msg)
                values[i] = (tw.linear.x, tw.angular.z)
            else:
                pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
                q = pose.orientation
                yaw = bulk_decode.yaw_of(np.array([[q.x, q.y, q.z, q.w]]))[0]
                values[i] = (pose.position.x, pose.position.y, yaw)
                child = child or getattr(msg, "child_frame_id", None)
        stamped = self.kind not in ("twist",)
        return bulk_decode.Batch(stamps if stamped else None, list(names) or [""], idx, values, child, bad)

    def stream(self) -> Stream:
        self.flush()
        log = [t for t, _ in self.batches]
        bs = [b for _, b in self.batches]
        frames: list[str] = []
        idx_parts = []
        for b in bs:  # re-index the per-batch frame tables into one
            remap = np.array([_index(frames, f) for f in b.frame], np.int32)
            idx_parts.append(remap[b.frame_idx])
        stamped = bool(bs) and bs[0].stamp_ns is not None
        width = 2 if self.kind.startswith("twist") else 3
        return Stream(
            topic=self.topic,
            msgtype=self.msgtype,
            log_ns=np.concatenate(log) if log else np.zeros(0, np.int64),
            stamp_ns=np.concatenate([b.stamp_ns for b in bs if b.stamp_ns is not None]) if stamped else None,
            frames=frames,
            frame_idx=np.concatenate(idx_parts) if idx_parts else np.zeros(0, np.int32),
            values=np.concatenate([b.values for b in bs]) if bs else np.zeros((0, width)),
            child=next((b.child for b in bs if b.child), None),
            generic=self.generic,
            bad=self.bad,
        )


def _index(names: list[str], name: str) -> int:
    if name not in names:
        names.append(name)
    return names.index(name)


@dataclasses.dataclass
class BagStreams:
    streams: dict[str, Stream]  # by role
    obstacles: ObstacleStream | None
    messages: int  # messages read on the selected topics
    damage: str | None  # truncated/corrupt: what was readable
    formation: FormationStream | None = None
    behaviour: FormationStream | None = None  # the controller's ~/behaviour: "mode rule,rule"
    person_note: str = ""  # said beside the person topic used (another person source in the bag)


def check_role(src: Source, role: str, topic: str) -> str:
    """The fast-path kind of ``topic`` for ``role``; EvalError if its type does not fit."""
    msgtype = src.topics[topic][0]
    kind = KINDS[role].get(msgtype)
    if kind is None:
        raise EvalError(f"topic {topic} has message type {msgtype}, which the {role} input cannot use "
                        f"(expected {ROLE_TYPES_TEXT[role]})")
    return kind


def read_streams(src: Source, roles: dict[str, str]) -> BagStreams:
    """Read the topics ``roles`` maps to (role -> topic; kinds already checked)."""
    deser = src.deserializer()
    by_topic: dict[str, _Buffer] = {}
    obstacle_topic = roles.get("obstacles")
    # the state streams (formation, behaviour) by topic
    states = {topic: FormationStream(topic, [], [], []) for role, topic in roles.items()
              if role in ("formation", "behaviour")}
    for role, topic in roles.items():
        if role in SIDE_ROLES or topic in by_topic:
            continue
        msgtype = src.topics[topic][0]
        by_topic[topic] = _Buffer(topic, msgtype, KINDS[role][msgtype], deser, src.cdr)
    obs = ObstacleStream(obstacle_topic, [], [], [], []) if obstacle_topic else None
    bufs: dict[int, _Buffer] = {}
    n = 0
    damage: str | None = None
    try:
        for conn, t, raw in src.messages(set(roles.values())):
            b = bufs.get(conn.id)
            if b is None:  # first message of this connection
                if conn.topic == obstacle_topic:
                    assert obs is not None
                    try:
                        _add_obstacles(obs, deser(raw, conn.msgtype), t)
                    except READ_ERRORS:
                        obs.bad += 1
                    continue
                form = states.get(conn.topic)
                if form is not None:
                    try:
                        msg = deser(raw, conn.msgtype)
                        form.stamp_ns.append(int(msg.stamp.sec) * 1_000_000_000 + int(msg.stamp.nanosec))
                        form.states.append(str(msg.frame_id))
                        form.log_ns.append(t)
                    except READ_ERRORS:
                        form.bad += 1
                    continue
                b = bufs[conn.id] = by_topic[conn.topic]
            b.raws.append(raw)
            b.times.append(t)
            if len(b.raws) >= CHUNK:
                b.flush()
            n += 1
        for b in by_topic.values():
            b.flush()
    except READ_ERRORS as err:
        damage = f"reading stopped after {n} messages: {_why(err)}"
    if src.damage:
        damage = src.damage
    streams = {}
    for role, topic in roles.items():
        if role not in SIDE_ROLES:
            streams[role] = by_topic[topic].stream()
    form = states.get(roles["formation"]) if "formation" in roles else None
    mode = states.get(roles["behaviour"]) if "behaviour" in roles else None
    return BagStreams(streams, obs, n, damage, form, mode)


def _add_obstacles(obs: ObstacleStream, msg: Any, log_ns: int) -> None:
    obs.stamp_ns.append(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec))
    obs.log_ns.append(log_ns)
    obs.frames.append(str(msg.header.frame_id))
    obs.centres.append(np.array([[p.position.x, p.position.y] for p in msg.poses], dtype=float).reshape(-1, 2))
