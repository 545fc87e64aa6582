"""The ROS 2 messages a served arm publishes and accepts, as CDR bytes, through ``rosbags``' Jazzy typestore.

Published: ``sensor_msgs/msg/JointState`` (the arm's joints, then the gripper if it has one; positions in rad)
and ``geometry_msgs/msg/PoseStamped`` (the tool pose in the world frame, m). Accepted: a
``trajectory_msgs/msg/JointTrajectory`` (the trajectory request may come as CDR). Every decode is bounded — the
byte count first, then the encapsulation header, counts, name lengths, finite numbers, time order — and raises
:class:`~armctl.errors.RemoteError` (kind ``bad_request``) on the first violation; nothing else escapes it.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import MissingDependencyError, RemoteError
from armctl.remote.keys import JOINT_STATE, JOINT_TRAJECTORY, POSE_STAMPED

__all__ = [
    "MAX_JOINTS",
    "MAX_NAME_LENGTH",
    "MAX_POINTS",
    "MAX_TRAJECTORY_BYTES",
    "MAX_TRAJECTORY_DURATION",
    "JointStateMsg",
    "JointStateTemplate",
    "JointTrajectoryMsg",
    "PoseStampedTemplate",
    "decode_joint_state",
    "decode_joint_trajectory",
    "decode_pose_stamped",
    "encode_joint_state",
    "encode_joint_trajectory",
    "encode_pose_stamped",
    "check_times",
    "matrix_from_quaternion",
    "quaternion_from_matrix",
]

MAX_JOINTS = 64  # names in one message
MAX_NAME_LENGTH = 64  # characters in one joint name
MAX_POINTS = 20_000  # samples in one trajectory (200 s at 100 Hz)
MAX_TRAJECTORY_DURATION = 600.0  # s
MAX_TRAJECTORY_BYTES = 4 * 2**20
MAX_STATE_BYTES = 64 * 2**10
_CDR_HEADERS = (b"\x00\x01\x00\x00", b"\x00\x00\x00\x00")  # CDR little-endian, big-endian; no options


def _bad(message: str) -> RemoteError:
    return RemoteError(message, kind="bad_request")


@cache
def _typestore() -> Any:
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - the remote extra brings it
        raise MissingDependencyError(
            "the served-arm messages need rosbags (the 'remote' extra is not installed)"
        ) from None
    return get_typestore(Stores.ROS2_JAZZY)


def _types() -> Any:
    return _typestore().types


def _stamp(ns: int) -> Any:
    sec, nanosec = _stamp_fields(ns)
    return _types()["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _header(stamp_ns: int, frame_id: str) -> Any:
    return _types()["std_msgs/msg/Header"](stamp=_stamp(stamp_ns), frame_id=frame_id)


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _deserialize(data: bytes, typename: str, limit: int) -> Any:
    if len(data) > limit:
        raise _bad(f"{typename} message of {len(data)} bytes is over the {limit}-byte limit")
    if len(data) < 8 or bytes(data[:4]) not in _CDR_HEADERS:
        raise _bad(f"not a CDR-encapsulated {typename} (header {bytes(data[:4]).hex() or 'missing'})")
    try:
        return _typestore().deserialize_cdr(bytes(data), typename)
    except Exception as exc:  # rosbags raises SerdeError, struct.error, UnicodeDecodeError, IndexError...
        raise _bad(f"malformed {typename} CDR: {exc}") from None


def _names(values: Sequence[str], what: str) -> tuple[str, ...]:
    if len(values) > MAX_JOINTS:
        raise _bad(f"{what}: {len(values)} joint names, at most {MAX_JOINTS}")
    names = tuple(values)
    for name in names:
        if not 0 < len(name) <= MAX_NAME_LENGTH or not name.isprintable():
            raise _bad(f"{what}: joint name {name[:MAX_NAME_LENGTH]!r} is empty, too long or not printable")
    if len(set(names)) != len(names):
        raise _bad(f"{what}: joint names repeat")
    return names


def _finite(values: Any, what: str, length: int | None = None) -> NDArray[np.float64]:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1 or (length is not None and array.shape[0] != length):
        raise _bad(f"{what}: expected {length} values, got {array.shape[0] if array.ndim == 1 else array.shape}")
    if not np.all(np.isfinite(array)):
        raise _bad(f"{what}: values must be finite (no NaN or infinity)")
    return array


# ------------------------------------------------------------------------------------------- JointState


@dataclass(frozen=True)
class JointStateMsg:
    """A decoded ``sensor_msgs/msg/JointState``: stamp (ns since the epoch), names, positions (rad) and the
    velocities/efforts when present (else empty)."""

    stamp_ns: int
    names: tuple[str, ...]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    effort: NDArray[np.float64]


def encode_joint_state(
    stamp_ns: int,
    names: Sequence[str],
    position: ArrayLike,
    velocity: ArrayLike = (),
    effort: ArrayLike = (),
    frame_id: str = "",
) -> bytes:
    """CDR (little-endian) of a JointState; ``position`` (len(names),) rad, velocity/effort empty or the same
    length."""
    message = _types()[JOINT_STATE.name](
        header=_header(stamp_ns, frame_id),
        name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=np.asarray(velocity, dtype=np.float64),
        effort=np.asarray(effort, dtype=np.float64),
    )
    return bytes(_typestore().serialize_cdr(message, JOINT_STATE.name))


def decode_joint_state(data: bytes) -> JointStateMsg:
    """A JointState from CDR, bounded (at most :data:`MAX_JOINTS` names, finite positions, one per name)."""
    message = _deserialize(data, JOINT_STATE.name, MAX_STATE_BYTES)
    names = _names(message.name, "joint state")
    position = _finite(message.position, "joint state positions", len(names))
    velocity = np.asarray(message.velocity, dtype=float)
    effort = np.asarray(message.effort, dtype=float)
    for array, what in ((velocity, "velocities"), (effort, "efforts")):
        if array.size not in (0, len(names)):
            raise _bad(f"joint state {what}: {array.size} values for {len(names)} names")
    return JointStateMsg(_stamp_ns(message.header.stamp), names, position, velocity, effort)


class JointStateTemplate:
    """The JointState a publisher sends every tick, with fixed joint names and positions only: rosbags
    serialises it once; each message patches the stamp and the positions into a copy, byte for byte what
    :func:`encode_joint_state` gives (tested), in a few µs instead of tens."""

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        self.names = tuple(names)
        self._template = encode_joint_state(0, self.names, np.zeros(len(self.names)), frame_id=frame_id)
        # the position doubles end just before the (empty) velocity and effort sequences' two uint32 counts
        self._positions_at = len(self._template) - 8 - 8 * len(self.names)
        self._doubles = struct.Struct(f"<{len(self.names)}d")

    def encode(self, stamp_ns: int, position: ArrayLike) -> bytes:
        data = bytearray(self._template)
        _STAMP.pack_into(data, 4, *_stamp_fields(stamp_ns))
        self._doubles.pack_into(data, self._positions_at, *np.asarray(position, dtype=float))
        return bytes(data)


class PoseStampedTemplate:
    """The PoseStamped a publisher sends every tick, in one frame: the stamp and the seven pose doubles
    (position, quaternion) patched into a copy of rosbags' bytes, as :func:`encode_pose_stamped` gives them."""

    def __init__(self, frame_id: str) -> None:
        self._template = encode_pose_stamped(0, frame_id, np.eye(4))

    def encode(self, stamp_ns: int, T: ArrayLike) -> bytes:
        T = np.asarray(T, dtype=float)
        data = bytearray(self._template)
        _STAMP.pack_into(data, 4, *_stamp_fields(stamp_ns))
        _POSE.pack_into(data, len(data) - _POSE.size, *T[:3, 3], *quaternion_from_matrix(T[:3, :3]))
        return bytes(data)


_STAMP = struct.Struct("<iI")
_POSE = struct.Struct("<7d")


def _stamp_fields(ns: int) -> tuple[int, int]:
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    if not -(2**31) <= sec < 2**31:
        raise ValueError(f"time stamp {ns} ns does not fit ROS time (int32 seconds)")
    return sec, nanosec


# ------------------------------------------------------------------------------------------ PoseStamped


def quaternion_from_matrix(R: ArrayLike) -> NDArray[np.float64]:
    """The unit quaternion (x, y, z, w), w ≥ 0, of a rotation matrix (3, 3) (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    quaternion = np.array(q)
    quaternion /= np.linalg.norm(quaternion)
    return -quaternion if quaternion[3] < 0 else quaternion


def matrix_from_quaternion(quaternion: ArrayLike) -> NDArray[np.float64]:
    """The rotation matrix (3, 3) of a quaternion (x, y, z, w) (normalised first)."""
    x, y, z, w = np.asarray(quaternion, dtype=float) / np.linalg.norm(quaternion)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def encode_pose_stamped(stamp_ns: int, frame_id: str, T: ArrayLike) -> bytes:
    """CDR of a PoseStamped for the pose ``T`` (4, 4) (position m, orientation as a quaternion)."""
    types = _types()
    T = np.asarray(T, dtype=float)
    x, y, z, w = quaternion_from_matrix(T[:3, :3])
    pose = types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
        orientation=types["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w)),
    )
    message = types[POSE_STAMPED.name](header=_header(stamp_ns, frame_id), pose=pose)
    return bytes(_typestore().serialize_cdr(message, POSE_STAMPED.name))


def decode_pose_stamped(data: bytes) -> tuple[int, str, NDArray[np.float64]]:
    """(stamp ns, frame id, pose (4, 4)) from a PoseStamped's CDR."""
    message = _deserialize(data, POSE_STAMPED.name, MAX_STATE_BYTES)
    p, o = message.pose.position, message.pose.orientation
    values = _finite([p.x, p.y, p.z, o.x, o.y, o.z, o.w], "pose")
    if not np.linalg.norm(values[3:]) > 0.5:
        raise _bad("pose orientation is not a unit quaternion")
    T = np.eye(4)
    T[:3, :3] = matrix_from_quaternion(values[3:])
    T[:3, 3] = values[:3]
    return _stamp_ns(message.header.stamp), str(message.header.frame_id), T


# ------------------------------------------------------------------------------------- JointTrajectory


@dataclass(frozen=True)
class JointTrajectoryMsg:
    """A decoded ``trajectory_msgs/msg/JointTrajectory``: joint names, each point's ``time_from_start``
    ``t`` (N,) s and positions (N, len(names)) rad. Velocities, accelerations and efforts are not used."""

    names: tuple[str, ...]
    t: NDArray[np.float64]
    positions: NDArray[np.float64]


def encode_joint_trajectory(
    names: Sequence[str], t: ArrayLike, positions: ArrayLike, *, stamp_ns: int = 0, frame_id: str = ""
) -> bytes:
    """CDR of a JointTrajectory: one point per time ``t`` (N,) s with ``positions`` (N, len(names)) rad."""
    types = _types()
    t = np.asarray(t, dtype=float)
    positions = np.asarray(positions, dtype=np.float64).reshape(len(t), len(names))
    empty = np.zeros(0)
    points = []
    for time, q in zip(t, positions):
        sec = math.floor(time)
        duration = types["builtin_interfaces/msg/Duration"](sec=sec, nanosec=round((time - sec) * 1e9))
        points.append(
            types["trajectory_msgs/msg/JointTrajectoryPoint"](
                positions=q.copy(), velocities=empty, accelerations=empty, effort=empty, time_from_start=duration
            )
        )
    message = types[JOINT_TRAJECTORY.name](header=_header(stamp_ns, frame_id), joint_names=list(names), points=points)
    return bytes(_typestore().serialize_cdr(message, JOINT_TRAJECTORY.name))


def decode_joint_trajectory(data: bytes) -> JointTrajectoryMsg:
    """A JointTrajectory from CDR, bounded: at most :data:`MAX_POINTS` points, one finite position per name in
    every point, times finite, non-negative, strictly increasing and at most :data:`MAX_TRAJECTORY_DURATION`."""
    message = _deserialize(data, JOINT_TRAJECTORY.name, MAX_TRAJECTORY_BYTES)
    names = _names(message.joint_names, "trajectory")
    if not names:
        raise _bad("trajectory: no joint names")
    points = message.points
    if not 0 < len(points) <= MAX_POINTS:
        raise _bad(f"trajectory: {len(points)} points; 1 to {MAX_POINTS} are accepted")
    t = np.empty(len(points))
    positions = np.empty((len(points), len(names)))
    for i, point in enumerate(points):
        duration = point.time_from_start
        if not 0 <= duration.nanosec < 1_000_000_000:
            raise _bad(f"trajectory point {i}: nanosec {duration.nanosec} out of range")
        t[i] = duration.sec + duration.nanosec * 1e-9
        positions[i] = _finite(point.positions, f"trajectory point {i} positions", len(names))
    check_times(t, "trajectory")
    return JointTrajectoryMsg(names, t, positions)


def check_times(t: NDArray[np.float64], what: str) -> None:
    """Bad-request unless times ``t`` (N,) s are finite, non-negative, strictly increasing and span at most
    :data:`MAX_TRAJECTORY_DURATION`."""
    if not np.all(np.isfinite(t)) or t[0] < 0:
        raise _bad(f"{what}: times must be finite and non-negative")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise _bad(f"{what}: time {t[i]:g} s of point {i} does not come after {t[i - 1]:g} s")
    if t[-1] - t[0] > MAX_TRAJECTORY_DURATION:
        raise _bad(f"{what}: lasts {t[-1] - t[0]:.1f} s, longer than {MAX_TRAJECTORY_DURATION:g} s")
