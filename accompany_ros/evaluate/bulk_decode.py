"""Bulk decoding of the few fields the metrics use, straight from CDR bytes.

rosbags' generic deserializer builds a Python object per message (about 135k msgs/s);
the metrics need a stamp, a frame and three or four doubles. A batch of raw messages
of one type is grouped by byte length (and by the length of its strings), turned into
one (n, length) uint8 matrix and the fields are read as numpy views at fixed offsets.

CDR layout (ROS 2, XCDR1 little endian): a 4-byte encapsulation header (00 01 00 00),
then the data, every primitive aligned to its size relative to the start of the data
(byte 4 of the buffer). A std_msgs/Header is sec int32, nanosec uint32, frame_id as
uint32 length (with the NUL) and the characters; the next double starts at the next
multiple of 8. A batch the fast path cannot read (big endian, inconsistent lengths)
returns None and the caller deserializes it generically.

Sanity: every message of a known type has an exact size given its strings (TAIL: the
bytes after the pose or twist block; up to END_PAD bytes of end padding allowed), and a
pose's quaternion is either unset (zero) or of unit norm. A message that fails either is
flagged in ``Batch.bad``: an /odom labelled Odometry that carries PoseStamped bytes reads
as plausible numbers (the padding after the frame id looks like an empty child frame), so
only its size gives it away.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

ENCAPSULATION = 4  # bytes of CDR header before the data
CDR_LE = 1  # second header byte of little-endian plain CDR

# Message types the fast path knows, by role.
POSE_TYPES = {
    "geometry_msgs/msg/PoseStamped": "pose_stamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "pose_stamped",  # the pose comes first
    "nav_msgs/msg/Odometry": "odometry",
}
TWIST_TYPES = {
    "geometry_msgs/msg/Twist": "twist",
    "geometry_msgs/msg/TwistStamped": "twist_stamped",
}
OBSTACLE_TYPES = {"geometry_msgs/msg/PoseArray": "pose_array"}
COVARIANCE = 36 * 8  # bytes of a 6x6 float64 covariance
#: bytes after the pose (poses) or the twist (twists) up to the end of the message
TAIL = {
    "geometry_msgs/msg/PoseStamped": 0,
    "geometry_msgs/msg/PoseWithCovarianceStamped": COVARIANCE,
    "nav_msgs/msg/Odometry": COVARIANCE + 48 + COVARIANCE,  # pose covariance, twist, twist covariance
    "geometry_msgs/msg/Twist": 0,
    "geometry_msgs/msg/TwistStamped": 0,
}
END_PAD = 3  # a serializer may pad the data to a multiple of 4 bytes
QUAT_TOL = 0.01  # |norm - 1| beyond this (and not an unset zero quaternion) is not an orientation

Array = NDArray[np.float64]


@dataclasses.dataclass
class Batch:
    """Decoded fields of n messages, in input order."""

    stamp_ns: NDArray[np.int64] | None  # header stamp, None for unstamped types
    frame: list[str]  # frame_id per distinct value ...
    frame_idx: NDArray[np.int32]  # ... and the index into ``frame`` per message
    values: Array  # (n, 3) x, y, yaw for poses; (n, 2) v, w for twists
    child: str | None = None  # Odometry child_frame_id (of the first message)
    bad: NDArray[np.bool_] | None = None  # messages that do not fit their type (see module docstring)


def _align(off: int, n: int) -> int:
    return (off + n - 1) // n * n


def _f8(mat: NDArray[np.uint8], off: int, count: int) -> Array:
    """``count`` little-endian doubles per row starting at data offset ``off``."""
    a = ENCAPSULATION + off
    return np.ascontiguousarray(mat[:, a: a + 8 * count]).view("<f8").astype(np.float64)


def _u4(mat: NDArray[np.uint8], off: int) -> NDArray[np.uint32]:
    a = ENCAPSULATION + off
    return np.ascontiguousarray(mat[:, a: a + 4]).view("<u4")[:, 0]


def yaw_of(q: Array) -> Array:
    """Yaw of (n, 4) quaternions (x, y, z, w)."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _text(raw: NDArray[np.uint8]) -> str:
    return bytes(raw).rstrip(b"\0").decode("utf-8", "replace")


def _pose_values(mat: NDArray[np.uint8], off: int) -> tuple[Array, NDArray[np.bool_]]:
    """(x, y, yaw) rows and which rows have an impossible quaternion."""
    p = _f8(mat, off, 7)
    with np.errstate(all="ignore"):
        norm = np.sqrt(np.sum(p[:, 3:7] ** 2, axis=1))
        bad = ~np.isfinite(norm) | ((norm != 0.0) & (np.abs(norm - 1.0) > QUAT_TOL))
    return np.column_stack([p[:, 0], p[:, 1], yaw_of(p[:, 3:7])]), bad


def _misfit(length: int, need: int | None) -> bool:
    """True if a message of ``length`` bytes cannot hold exactly ``need`` data bytes."""
    return need is not None and not (need <= length - ENCAPSULATION <= need + END_PAD)


Decoded = tuple[NDArray[np.int64] | None, list[tuple[str, NDArray[np.intp]]], Array, str | None, NDArray[np.bool_]]


def _decode_matrix(kind: str, mat: NDArray[np.uint8], tail: int | None = None) -> Decoded | None:
    """Decode rows of equal length; returns (stamps, [(frame, rows)], values, child, bad) or None.

    ``tail``: the bytes after the pose/twist block for the declared type (None: unchecked).
    """
    n, length = mat.shape
    bad = np.zeros(n, bool)
    if kind == "twist":
        if length < ENCAPSULATION + 48:
            return None
        tw = _f8(mat, 0, 6)
        bad[:] = _misfit(length, None if tail is None else 48 + tail)
        return None, [("", np.arange(n))], np.column_stack([tw[:, 0], tw[:, 5]]), None, bad
    if length < ENCAPSULATION + 12:
        return None
    stamps = np.ascontiguousarray(mat[:, 4:8]).view("<i4")[:, 0].astype(np.int64) * 1_000_000_000 + _u4(mat, 4)
    flen = _u4(mat, 8)
    values = np.empty((n, 3 if kind != "twist_stamped" else 2))
    frames: list[tuple[str, NDArray[np.intp]]] = []
    child: str | None = None
    for fl in np.unique(flen):
        rows = np.flatnonzero(flen == fl)
        sub = mat[rows]
        end = 12 + int(fl)
        if end > length - ENCAPSULATION:
            return None
        # frame ids of equal length may still differ: split on the bytes themselves (the
        # common case, one frame id, is checked first because row-wise unique sorts)
        fb = sub[:, ENCAPSULATION + 12: ENCAPSULATION + end]
        if np.array_equal(fb, np.broadcast_to(fb[0], fb.shape)):
            frames.append((_text(fb[0]), rows))
        else:
            names, inv = np.unique(fb, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
            for k, raw in enumerate(names):
                frames.append((_text(raw), rows[inv == k]))
        if kind == "pose_stamped":
            off = _align(end, 8)
            if off + 56 > length - ENCAPSULATION:
                return None
            values[rows], qbad = _pose_values(sub, off)
            bad[rows] = qbad | _misfit(length, None if tail is None else off + 56 + tail)
        elif kind == "twist_stamped":
            off = _align(end, 8)
            if off + 48 > length - ENCAPSULATION:
                return None
            tw = _f8(sub, off, 6)
            values[rows] = np.column_stack([tw[:, 0], tw[:, 5]])
            bad[rows] = _misfit(length, None if tail is None else off + 48 + tail)
        elif kind == "odometry":
            c = _align(end, 4)
            clen = _u4(sub, c)
            for cl in np.unique(clen):
                crow = np.flatnonzero(clen == cl)
                off = _align(c + 4 + int(cl), 8)
                if child is None:
                    a = ENCAPSULATION + c + 4
                    child = _text(sub[crow[0], a: a + int(cl)])
                if off + 56 > length - ENCAPSULATION:
                    bad[rows[crow]] = True  # a child frame longer than the message: not Odometry
                    values[rows[crow]] = np.nan
                    continue
                values[rows[crow]], qbad = _pose_values(sub[crow], off)
                bad[rows[crow]] = qbad | _misfit(length, None if tail is None else off + 56 + tail)
        else:
            return None
    return stamps, frames, values, child, bad


def _with_invalid(kind: str, raws: list[bytes], msgtype: str | None, invalid: NDArray[np.bool_]) -> Batch | None:
    """The batch with the ``invalid`` rows flagged bad and the others decoded."""
    n = len(raws)
    keep = np.flatnonzero(~invalid)
    sub = decode(kind, [raws[i] for i in keep], msgtype) if len(keep) else None
    if len(keep) and sub is None:
        return None  # the valid rows need the generic path; it finds the invalid ones itself
    width = 2 if kind.startswith("twist") else 3
    values = np.full((n, width), np.nan)
    stamp_ns = None if kind == "twist" else np.zeros(n, np.int64)
    frame_idx = np.zeros(n, np.int32)
    bad = invalid.copy()
    if sub is None:
        return Batch(stamp_ns, [""], frame_idx, values, None, bad)
    values[keep] = sub.values
    frame_idx[keep] = sub.frame_idx
    if stamp_ns is not None and sub.stamp_ns is not None:
        stamp_ns[keep] = sub.stamp_ns
    if sub.bad is not None:
        bad[keep] |= sub.bad
    return Batch(stamp_ns, sub.frame, frame_idx, values, sub.child, bad)


def decode(kind: str, raws: list[bytes], msgtype: str | None = None) -> Batch | None:
    """Decode a batch of raw CDR messages of one kind, or None if the fast path cannot.

    With ``msgtype`` each message's size is checked against the type (``Batch.bad``)."""
    n = len(raws)
    if n == 0:
        return None
    lens = np.fromiter(map(len, raws), dtype=np.int64, count=n)
    # no CDR encapsulation starts with a non-zero byte: such a payload (or one shorter than
    # the header) is a bad message, the rest of the batch still takes the fast path
    first = np.fromiter((r[0] if r else 0xFF for r in raws), dtype=np.uint8, count=n)
    invalid = (lens < ENCAPSULATION) | (first != 0)
    if np.any(invalid):
        return _with_invalid(kind, raws, msgtype, invalid)
    groups: list[tuple[NDArray[np.intp], NDArray[np.uint8]]] = []
    if np.all(lens == lens[0]):  # the usual case: one frame id, fixed-size message
        groups.append((np.arange(n), np.frombuffer(b"".join(raws), np.uint8).reshape(n, -1)))
    else:
        for L in np.unique(lens):
            idx = np.flatnonzero(lens == L)
            groups.append((idx, np.frombuffer(b"".join([raws[i] for i in idx]), np.uint8).reshape(len(idx), -1)))
    stamped = kind != "twist"
    stamp_ns = np.zeros(n, np.int64) if stamped else None
    values = np.empty((n, 2 if kind.startswith("twist") else 3))
    frame_idx = np.zeros(n, np.int32)
    frame_names: dict[str, int] = {}
    child: str | None = None
    bad = np.zeros(n, bool)
    tail = TAIL.get(msgtype) if msgtype else None
    for idx, mat in groups:
        if np.any(mat[:, 1] != CDR_LE) or np.any(mat[:, 0] != 0):
            return None
        out = _decode_matrix(kind, mat, tail)
        if out is None:
            return None
        st, frames, vals, ch, b = out
        bad[idx] = b
        child = child or ch
        if stamp_ns is not None and st is not None:
            stamp_ns[idx] = st
        values[idx] = vals
        for name, rows in frames:
            frame_idx[idx[rows]] = frame_names.setdefault(name, len(frame_names))
    return Batch(stamp_ns, list(frame_names), frame_idx, values, child, bad)
