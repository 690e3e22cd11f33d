"""Writing bags of our topics from arrays (tests, ``accompany bench eval``).

Messages are serialized once per type with rosbags and then patched in place at the
known CDR offsets (stamp, pose, twist), which makes an hour-long bag take seconds.
"""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

Array = NDArray[np.float64]
T0_NS = 1_700_000_000_000_000_000  # an arbitrary epoch for the first sample


def typestore() -> Typestore:
    return get_typestore(Stores.ROS2_JAZZY)


def _align8(off: int) -> int:
    return (off + 7) // 8 * 8


class Templates:
    """Pre-serialized messages with the byte offsets of the fields to patch."""

    def __init__(self, ts: Typestore) -> None:
        self.ts = ts

    def _header(self, frame: str) -> Any:
        T = self.ts.types
        return T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](0, 0), frame)

    def _pose(self) -> Any:
        T = self.ts.types
        return T["geometry_msgs/msg/Pose"](T["geometry_msgs/msg/Point"](0.0, 0.0, 0.0),
                                           T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0))

    def _twist(self) -> Any:
        T = self.ts.types
        v = T["geometry_msgs/msg/Vector3"]
        return T["geometry_msgs/msg/Twist"](v(0.0, 0.0, 0.0), v(0.0, 0.0, 0.0))

    def pose_stamped(self, frame: str) -> tuple[bytes, int]:
        msg = self.ts.types["geometry_msgs/msg/PoseStamped"](self._header(frame), self._pose())
        return bytes(self.ts.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped")), 4 + _align8(12 + len(frame) + 1)

    def odometry(self, frame: str, child: str) -> tuple[bytes, int]:
        T = self.ts.types
        msg = T["nav_msgs/msg/Odometry"](
            self._header(frame), child, T["geometry_msgs/msg/PoseWithCovariance"](self._pose(), np.zeros(36)),
            T["geometry_msgs/msg/TwistWithCovariance"](self._twist(), np.zeros(36)))
        c = (12 + len(frame) + 1 + 3) // 4 * 4
        return bytes(self.ts.serialize_cdr(msg, "nav_msgs/msg/Odometry")), 4 + _align8(c + 4 + len(child) + 1)

    def twist(self) -> tuple[bytes, int]:
        return bytes(self.ts.serialize_cdr(self._twist(), "geometry_msgs/msg/Twist")), 4

    def twist_stamped(self, frame: str) -> tuple[bytes, int]:
        msg = self.ts.types["geometry_msgs/msg/TwistStamped"](self._header(frame), self._twist())
        return bytes(self.ts.serialize_cdr(msg, "geometry_msgs/msg/TwistStamped")), 4 + _align8(12 + len(frame) + 1)

    def pose_array(self, frame: str, xy: Array, stamp_ns: int) -> bytes:
        T = self.ts.types
        poses = [T["geometry_msgs/msg/Pose"](T["geometry_msgs/msg/Point"](float(x), float(y), 0.0),
                                             T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0)) for x, y in xy]
        hdr = T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](stamp_ns // 10**9, stamp_ns % 10**9), frame)
        return bytes(self.ts.serialize_cdr(T["geometry_msgs/msg/PoseArray"](hdr, poses), "geometry_msgs/msg/PoseArray"))


def formation_messages(ts: Typestore, t_ns: NDArray[np.int64], states: list[str]) -> list[bytes]:
    """The controller's ``~/formation`` messages: Header, stamp and state name."""
    T = ts.types
    return [bytes(ts.serialize_cdr(T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](int(k) // 10**9, int(k) % 10**9),
                                                            state), "std_msgs/msg/Header"))
            for k, state in zip(t_ns.tolist(), states, strict=True)]


def _stamp(buf: bytearray, ns: int) -> None:
    struct.pack_into("<iI", buf, 4, ns // 10**9, ns % 10**9)


def pose_messages(template: tuple[bytes, int], t_ns: NDArray[np.int64], xyth: Array, stamped: bool = True,
                  twist: Array | None = None) -> list[bytes]:
    """One message per row of ``xyth``; ``twist`` (n, 2) fills an Odometry's twist too."""
    raw, off = template
    out = []
    half = xyth[:, 2] / 2.0
    with np.errstate(invalid="ignore"):  # NaN poses are written on purpose by the bad-input tests
        qz, qw = np.sin(half), np.cos(half)
    for i in range(len(t_ns)):
        b = bytearray(raw)
        if stamped:
            _stamp(b, int(t_ns[i]))
        struct.pack_into("<2d", b, off, xyth[i, 0], xyth[i, 1])
        struct.pack_into("<2d", b, off + 40, qz[i], qw[i])
        if twist is not None:
            struct.pack_into("<d", b, off + 344, twist[i, 0])
            struct.pack_into("<d", b, off + 344 + 40, twist[i, 1])
        out.append(bytes(b))
    return out


def twist_messages(template: tuple[bytes, int], t_ns: NDArray[np.int64], vw: Array, stamped: bool) -> list[bytes]:
    raw, off = template
    out = []
    for i in range(len(t_ns)):
        b = bytearray(raw)
        if stamped:
            _stamp(b, int(t_ns[i]))
        struct.pack_into("<d", b, off, vw[i, 0])
        struct.pack_into("<d", b, off + 40, vw[i, 1])
        out.append(bytes(b))
    return out


@dataclasses.dataclass
class Topic:
    """Messages of one topic, ready to write."""

    name: str
    msgtype: str
    log_ns: NDArray[np.int64]
    raws: list[bytes]


def our_topics(t: Array, robot: Array, person: Array, cmd: Array, *, person_frame: str = "odom",
               cmd_stamped: bool = False, obstacles: Array | None = None,
               person_t: Array | None = None, robot_t: Array | None = None, t0_ns: int = T0_NS,
               log_delay_ns: int = 1_000_000, ts: Typestore | None = None,
               forced: NDArray[np.bool_] | None = None, modes: list[str] | None = None) -> list[Topic]:
    """Our nodes' topics from arrays: person PoseStamped, /odom, /cmd_vel, /obstacles,
    with ``forced`` (per sample of ``t``) /controller/formation and with ``modes`` (per
    sample, the behaviour layer's mode) /controller/behaviour, each on every change and
    once a second, as the controller publishes them.

    ``person_frame='base_link'`` writes the person in the robot frame (robot pose at the
    person's stamp, interpolated). The log time is the stamp plus ``log_delay_ns``.
    """
    tpl = Templates(ts or typestore())
    pt = t if person_t is None else person_t
    rt = t if robot_t is None else robot_t
    def ns(x: Array) -> NDArray[np.int64]:  # int64: exact ns
        return t0_ns + np.round(np.asarray(x) * 1e9).astype(np.int64)

    pose = person
    if person_frame not in ("odom", "map", "world"):
        rx, ry = np.interp(pt, rt, robot[:, 0]), np.interp(pt, rt, robot[:, 1])
        rth = np.interp(pt, rt, np.unwrap(robot[:, 2]))
        dx, dy = person[:, 0] - rx, person[:, 1] - ry
        c, s = np.cos(rth), np.sin(rth)
        pose = np.column_stack([c * dx + s * dy, -s * dx + c * dy, person[:, 2] - rth])
    topics = [
        Topic("/human/pose", "geometry_msgs/msg/PoseStamped", ns(pt) + log_delay_ns,
              pose_messages(tpl.pose_stamped(person_frame), ns(pt), pose)),
        Topic("/odom", "nav_msgs/msg/Odometry", ns(rt) + log_delay_ns,
              pose_messages(tpl.odometry("odom", "base_link"), ns(rt), robot)),
    ]
    if cmd_stamped:
        topics.append(Topic("/cmd_vel", "geometry_msgs/msg/TwistStamped", ns(t) + log_delay_ns,
                            twist_messages(tpl.twist_stamped("base_link"), ns(t), cmd, True)))
    else:
        topics.append(Topic("/cmd_vel", "geometry_msgs/msg/Twist", ns(t) + log_delay_ns,
                            twist_messages(tpl.twist(), ns(t), cmd, False)))
    if obstacles is not None and len(obstacles):
        # latched-style: one message a second
        times = np.arange(t[0], t[-1], 1.0)
        topics.append(Topic("/obstacles", "geometry_msgs/msg/PoseArray", ns(times) + log_delay_ns,
                            [tpl.pose_array("odom", obstacles[:, :2], int(k)) for k in ns(times)]))
    states = {"/controller/formation": None if forced is None else
              ["forced" if f else "beside" for f in np.asarray(forced, dtype=bool)],
              "/controller/behaviour": modes}
    for name, series in states.items():
        if series is None:
            continue
        change = np.flatnonzero([i == 0 or series[i] != series[i - 1] for i in range(len(series))])
        beat = np.searchsorted(t, np.arange(t[0], t[-1], 1.0))
        idx = np.union1d(change, beat)
        topics.append(Topic(name, "std_msgs/msg/Header", ns(t[idx]) + log_delay_ns,
                            formation_messages(tpl.ts, ns(t[idx]), [series[i] for i in idx])))
    return topics


def write_bag(path: Path, topics: list[Topic], storage: str = "mcap", compression: str | None = None,
              ts: Typestore | None = None) -> Path:
    """A rosbag2 folder (``storage`` mcap or sqlite3; ``compression`` None, 'file' or 'message')."""
    ts = ts or typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    w = Writer(path, version=9, storage_plugin=plugin)
    if compression:
        w.set_compression(CompressionMode.FILE if compression == "file" else CompressionMode.MESSAGE,
                          CompressionFormat.ZSTD)
    with w:
        conns = [w.add_connection(tp.name, tp.msgtype, typestore=ts) for tp in topics]
        log = np.concatenate([tp.log_ns for tp in topics])
        which = np.concatenate([np.full(len(tp.log_ns), k) for k, tp in enumerate(topics)])
        pos = np.concatenate([np.arange(len(tp.log_ns)) for tp in topics])
        for i in np.argsort(log, kind="stable"):
            k = int(which[i])
            w.write(conns[k], int(log[i]), topics[k].raws[int(pos[i])])
    return path


def long_run(duration: float, person_hz: float = 100.0, robot_hz: float = 50.0, cmd_hz: float = 50.0
             ) -> tuple[Array, Array, Array, Array, Array, Array]:
    """A synthetic accompanying run: the person walks laps of a 20 m x 10 m ellipse at about
    1 m/s, the robot 1 m to the left. Returns (t_cmd, robot, person, cmd, t_person, t_robot)."""
    def person_at(t: Array) -> Array:
        a, b, om = 10.0, 5.0, 1.0 / 7.7  # rad/s: about 1 m/s on the ellipse
        x, y = a * np.cos(om * t), b * np.sin(om * t)
        th = np.arctan2(b * np.cos(om * t), -a * np.sin(om * t))
        return np.column_stack([x, y, th])

    def robot_at(t: Array) -> Array:
        p = person_at(t)
        return np.column_stack([p[:, 0] - np.sin(p[:, 2]), p[:, 1] + np.cos(p[:, 2]), p[:, 2]])

    tp = np.arange(0.0, duration, 1.0 / person_hz)
    tr = np.arange(0.0, duration, 1.0 / robot_hz)
    tc = np.arange(0.0, duration, 1.0 / cmd_hz)
    rc = robot_at(tc)
    v = np.hypot(np.gradient(rc[:, 0], tc), np.gradient(rc[:, 1], tc))
    w = np.gradient(np.unwrap(rc[:, 2]), tc)
    return tc, robot_at(tr), person_at(tp), np.column_stack([v, w]), tp, tr
