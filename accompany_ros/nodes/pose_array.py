"""Bounded-time decoding of a serialised ``geometry_msgs/PoseArray``.

rclpy deserialises a PoseArray into one Python object per pose (and three per Pose):
100k centres cost the controller's single thread about a second per message, and a flood
of small arrays costs more than the control loop can spare. Subscribed ``raw``, the CDR
bytes are read here with numpy in one pass: the centres as an (N, 2) array, nothing else
built. Layout (XCDR1, ROS 2's default): a 4-byte encapsulation header (byte 1: 0 big
endian, 1 little endian), then, aligned relative to the body, ``int32 sec``, ``uint32
nanosec``, the frame id as ``uint32`` length (NUL included) and its bytes, the pose count
as ``uint32`` and the poses, 7 ``float64`` each, 8-byte aligned.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.errors import AccompanyError

HEADER = 4
POSE_BYTES = 7 * 8


class CdrError(AccompanyError):
    """The bytes are not a PoseArray."""


@dataclasses.dataclass(frozen=True)
class PoseArrayXY:
    stamp: float  # s
    frame_id: str
    xy: NDArray[np.float64]  # (N, 2) positions, a view into the message bytes


def _align(off: int, n: int) -> int:
    return off + (-off % n)


def pose_array_xy(raw: bytes, max_poses: int | None = None) -> PoseArrayXY:
    """Stamp, frame and positions of a serialised PoseArray; CdrError if malformed.

    With ``max_poses`` only that many poses are read (the message's first ones: a
    producer that sends more than the node keeps wastes its own bandwidth, not our time)."""
    if len(raw) < HEADER + 16 or raw[0] != 0 or raw[1] not in (0, 1):
        raise CdrError("not a CDR-encoded message")
    end = "<" if raw[1] == 1 else ">"
    body = memoryview(raw)[HEADER:]
    u4 = np.dtype(end + "u4")
    sec = int(np.frombuffer(body, np.dtype(end + "i4"), 1, 0)[0])
    nsec = int(np.frombuffer(body, u4, 1, 4)[0])
    flen = int(np.frombuffer(body, u4, 1, 8)[0])
    off = 12 + flen
    if flen < 1 or off + 4 > len(body):
        raise CdrError("frame id runs past the message")
    frame = bytes(body[12:off - 1]).decode("utf-8", errors="replace")
    off = _align(off, 4)
    if off + 4 > len(body):
        raise CdrError("truncated before the pose count")
    n = int(np.frombuffer(body, u4, 1, off)[0])
    off = _align(off + 4, 8)
    if n and off + n * POSE_BYTES > len(body):
        raise CdrError(f"{n} poses do not fit in {len(body)} bytes")
    if max_poses is not None:
        n = min(n, max_poses)
    if n == 0:
        return PoseArrayXY(sec + nsec * 1e-9, frame, np.zeros((0, 2)))
    poses = np.frombuffer(body, np.dtype(end + "f8"), n * 7, off).reshape(n, 7)
    return PoseArrayXY(sec + nsec * 1e-9, frame, poses[:, :2])
