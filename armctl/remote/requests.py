"""Requests a served arm accepts, decoded with bounds into typed values, in SI units (m, rad, s).

Every request is a JSON object (``application/json``, UTF-8, at most :data:`MAX_JSON_BYTES`; NaN and infinity
refused), except a trajectory, which may also come as a CDR ``trajectory_msgs/msg/JointTrajectory``. A decode
raises :class:`~armctl.errors.RemoteError` with kind ``bad_request`` naming the first problem — wrong type,
missing or unknown field, wrong count, non-finite number, a value out of range, an unknown joint name,
timestamps out of order — and nothing about the request reaches the arm.

=============  ===================================================================================================
verb           JSON fields
=============  ===================================================================================================
``lease``      ``op`` ("acquire", "release"), ``client`` (a name shown to watchers)
``trajectory`` ``joint_names`` [str], ``t`` [s] (time from start), ``positions`` [[rad]] (one row per time);
               the gripper is one more joint name (the arm's gripper's); or a CDR JointTrajectory
``stream``     ``t`` (s, the sender's clock, increasing), ``q`` [rad] (the arm's joint order), ``gripper`` (rad,
               optional), ``end`` (true: the stream ends; ``q`` may then be omitted)
``jog``        one of ``to`` [x, y, z] m (with ``rpy`` [r, p, y] rad, or orientation free), ``relative``
               {``xyz`` m, ``rpy`` rad, ``frame`` "base"|"tool"}, ``named`` ("home"); ``path`` "line"|"joint",
               ``duration`` s (optional)
``gripper``    ``target``: "open", "close" or a servo angle in rad
``torque``     ``on``: true or false
``stop``       (nothing)
=============  ===================================================================================================
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armctl.errors import RemoteError, TrajectoryError
from armctl.kinematics.ik import default_mask
from armctl.model.arm import Arm
from armctl.motion.trajectory import Trajectory, check_limits
from armctl.motion.trajectory_file import LIMIT_TOLERANCE
from armctl.remote.messages import MAX_JOINTS, MAX_POINTS, MAX_TRAJECTORY_BYTES, check_times, decode_joint_trajectory
from armctl.text import fmt_joint
from armctl.transforms import pose

__all__ = [
    "MAX_JSON_BYTES",
    "GripperRequest",
    "JogRequest",
    "LeaseRequest",
    "StreamTarget",
    "TorqueRequest",
    "parse_gripper",
    "parse_jog",
    "parse_json",
    "parse_lease",
    "parse_stream",
    "parse_torque",
    "parse_trajectory",
]

MAX_JSON_BYTES = 64 * 2**10  # every JSON request but a trajectory
MAX_CLIENT_NAME = 64
MAX_COORDINATE = 10.0  # m: no arm armctl drives reaches farther
MAX_STREAM_TIME = 1e9  # s: a sender's clock beyond this is not a clock


def _bad(message: str) -> RemoteError:
    return RemoteError(message, kind="bad_request")


def _reject_constant(name: str) -> float:
    raise _bad(f"{name} is not a number JSON allows here")


def parse_json(data: bytes, *, limit: int = MAX_JSON_BYTES) -> dict[str, Any]:
    """A JSON object from at most ``limit`` bytes of UTF-8 (NaN/Infinity literals and deep nesting refused)."""
    if len(data) > limit:
        raise _bad(f"request of {len(data)} bytes is over the {limit}-byte limit")
    try:
        value = json.loads(bytes(data).decode("utf-8"), parse_constant=_reject_constant)
    except RemoteError:
        raise
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise _bad(f"not JSON: {str(exc)[:120]}") from None
    if not isinstance(value, dict):
        raise _bad(f"a request is a JSON object, got {type(value).__name__}")
    return value


def _only(obj: dict[str, Any], allowed: Sequence[str], what: str) -> None:
    unknown = sorted(set(obj) - set(allowed))
    if unknown:
        raise _bad(f"{what}: unknown field(s) {', '.join(repr(k[:40]) for k in unknown[:5])}")


def _number(value: Any, what: str, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _bad(f"{what} must be a number, got {type(value).__name__}")
    x = float(value)
    if not math.isfinite(x):
        raise _bad(f"{what} must be finite")
    if not low <= x <= high:
        raise _bad(f"{what} = {x:g} is outside [{low:g}, {high:g}]")
    return x


def _vector(value: Any, length: int, what: str, bound: float = math.inf) -> NDArray[np.float64]:
    if not isinstance(value, list) or len(value) != length:
        got = f"{len(value)} values" if isinstance(value, list) else type(value).__name__
        raise _bad(f"{what} must be a list of {length} numbers, got {got}")
    return np.array([_number(v, f"{what}[{i}]", -bound, bound) for i, v in enumerate(value)])


def _string(value: Any, what: str, limit: int = MAX_CLIENT_NAME) -> str:
    if not isinstance(value, str) or not 0 < len(value) <= limit or not value.isprintable():
        raise _bad(f"{what} must be a printable string of 1 to {limit} characters")
    return value


# ----------------------------------------------------------------------------------------------- lease


@dataclass(frozen=True)
class LeaseRequest:
    op: str  # "acquire" | "release"
    client: str


def parse_lease(data: bytes) -> LeaseRequest:
    obj = parse_json(data)
    _only(obj, ("op", "client"), "lease")
    op = obj.get("op")
    if op not in ("acquire", "release"):
        raise _bad("lease: op must be 'acquire' or 'release'")
    return LeaseRequest(op, _string(obj.get("client", "anonymous"), "lease: client"))


# ------------------------------------------------------------------------------------------ trajectory


def _trajectory_for(
    arm: Arm, names: Sequence[str], t: NDArray[np.float64], positions: NDArray[np.float64]
) -> Trajectory:
    """The arm's Trajectory (its joint order, times from 0) from named columns, checked as a trajectory file is:
    every joint named once, positions within the limits (a hair beyond, up to 2°, 2 mm on a prismatic joint,
    clamped), then speeds and accelerations (TrajectoryError → kind ``trajectory``)."""
    gripper_name = arm.gripper.name if arm.gripper is not None else None
    index = {name: i for i, name in enumerate(names)}
    unknown = [n for n in names if n not in arm.joint_names and n != gripper_name]
    if unknown:
        raise _bad(f"trajectory: {unknown[0]!r} is not a joint of {arm.name} ({', '.join(arm.joint_names)})")
    missing = [n for n in arm.joint_names if n not in index]
    if missing:
        raise _bad(f"trajectory: no positions for {', '.join(missing)}")
    q = positions[:, [index[n] for n in arm.joint_names]]
    slack = LIMIT_TOLERANCE * arm.per_radian  # as a trajectory file's: 2 deg, 2 mm on a prismatic joint
    below, above = q < arm.lower - slack, q > arm.upper + slack
    if np.any(below | above):
        i, j = map(int, np.argwhere(below | above)[0])
        raise _bad(
            f"trajectory point {i}: {arm.joint_names[j]} = {fmt_joint(q[i, j], arm.prismatic[j])} is beyond its "
            f"{'lower' if below[i, j] else 'upper'} limit"
        )
    gripper = None
    if gripper_name is not None and gripper_name in index:
        g = arm.gripper
        assert g is not None
        gripper = positions[:, index[gripper_name]]
        if np.any((gripper < g.lower - LIMIT_TOLERANCE) | (gripper > g.upper + LIMIT_TOLERANCE)):
            raise _bad(f"trajectory: gripper outside [{math.degrees(g.lower):.1f}, {math.degrees(g.upper):.1f}] deg")
        gripper = np.clip(gripper, g.lower, g.upper)
    trajectory = Trajectory(t - t[0], np.clip(q, arm.lower, arm.upper), gripper)
    try:
        check_limits(arm, trajectory, source="trajectory")
    except TrajectoryError as exc:
        raise RemoteError(str(exc), kind="trajectory") from None
    return trajectory


def parse_trajectory(arm: Arm, data: bytes, encoding: str) -> Trajectory:
    """A trajectory request (JSON, or CDR when ``encoding`` says ``application/cdr``) as the arm's Trajectory."""
    if encoding.startswith("application/cdr"):
        message = decode_joint_trajectory(data)
        return _trajectory_for(arm, message.names, message.t, message.positions)
    obj = parse_json(data, limit=MAX_TRAJECTORY_BYTES)
    _only(obj, ("joint_names", "t", "positions"), "trajectory")
    names = obj.get("joint_names")
    if not isinstance(names, list) or not 0 < len(names) <= MAX_JOINTS:
        raise _bad(f"trajectory: joint_names must be a list of 1 to {MAX_JOINTS} names")
    names = [_string(n, "trajectory: joint name") for n in names]
    if len(set(names)) != len(names):
        raise _bad("trajectory: joint names repeat")
    times, rows = obj.get("t"), obj.get("positions")
    if not isinstance(times, list) or not 0 < len(times) <= MAX_POINTS:
        raise _bad(f"trajectory: t must be a list of 1 to {MAX_POINTS} times")
    if not isinstance(rows, list) or len(rows) != len(times):
        raise _bad("trajectory: positions must have one row per time")
    t = np.array([_number(v, f"trajectory: t[{i}]") for i, v in enumerate(times)])
    check_times(t, "trajectory")
    positions = np.array([_vector(row, len(names), f"trajectory: positions[{i}]") for i, row in enumerate(rows)])
    return _trajectory_for(arm, names, t, positions)


# ---------------------------------------------------------------------------------------------- stream


@dataclass(frozen=True)
class StreamTarget:
    """One streamed target: joints ``q`` (n,) rad (None with ``end``), gripper rad or None, at the sender's
    time ``t`` s."""

    t: float
    q: NDArray[np.float64] | None
    gripper: float | None
    end: bool = False


def parse_stream(arm: Arm, data: bytes) -> StreamTarget:
    obj = parse_json(data)
    _only(obj, ("t", "q", "gripper", "end"), "stream")
    end = obj.get("end", False)
    if not isinstance(end, bool):
        raise _bad("stream: end must be true or false")
    t = _number(obj.get("t", 0.0 if end else None), "stream: t", 0.0, MAX_STREAM_TIME)
    if end and "q" not in obj:
        return StreamTarget(t, None, None, True)
    q = _vector(obj.get("q"), arm.n, "stream: q", 4 * math.pi)
    gripper = None
    if obj.get("gripper") is not None:
        if arm.gripper is None:
            raise _bad(f"stream: {arm.name} has no gripper")
        gripper = _number(obj["gripper"], "stream: gripper", arm.gripper.lower - 0.1, arm.gripper.upper + 0.1)
    return StreamTarget(t, q, gripper, end)


# ------------------------------------------------------------------------------------------------- jog


@dataclass(frozen=True)
class JogRequest:
    """A goal for the tool: ``goal`` (4, 4) and ``mask`` (6,), or ``relative`` (translation (3,) m, rotation
    rpy (3,) rad, frame) resolved against the pose when the move starts, or ``named`` joints (n,) rad."""

    path: str = "line"
    duration: float | None = None
    goal: NDArray[np.float64] | None = None
    mask: NDArray[np.float64] | None = None
    relative: tuple[NDArray[np.float64], NDArray[np.float64], str] | None = None
    named: NDArray[np.float64] | None = None


def parse_jog(arm: Arm, data: bytes) -> JogRequest:
    obj = parse_json(data)
    _only(obj, ("to", "rpy", "relative", "named", "path", "duration"), "jog")
    path = obj.get("path", "line")
    if path not in ("line", "joint"):
        raise _bad("jog: path must be 'line' or 'joint'")
    duration = None
    if obj.get("duration") is not None:
        duration = _number(obj["duration"], "jog: duration", 1e-3, 600.0)
    kinds = [k for k in ("to", "relative", "named") if obj.get(k) is not None]
    if len(kinds) != 1:
        raise _bad("jog: give exactly one of 'to', 'relative' or 'named'")
    if obj.get("rpy") is not None and kinds != ["to"]:
        raise _bad("jog: 'rpy' goes with 'to'; a relative turn is relative.rpy")
    if kinds == ["to"]:
        xyz = _vector(obj["to"], 3, "jog: to", MAX_COORDINATE)
        if obj.get("rpy") is None:
            return JogRequest(path, duration, pose(xyz), np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]))
        return JogRequest(path, duration, pose(xyz, _vector(obj["rpy"], 3, "jog: rpy", 4 * math.pi)), np.ones(6))
    if kinds == ["relative"]:
        rel = obj["relative"]
        if not isinstance(rel, dict):
            raise _bad("jog: relative must be an object {xyz, rpy, frame}")
        _only(rel, ("xyz", "rpy", "frame"), "jog.relative")
        xyz = _vector(rel.get("xyz", [0.0, 0.0, 0.0]), 3, "jog: relative.xyz", MAX_COORDINATE)
        rpy = _vector(rel.get("rpy", [0.0, 0.0, 0.0]), 3, "jog: relative.rpy", 2 * math.pi)
        frame = rel.get("frame", "base")
        if frame not in ("base", "tool"):
            raise _bad("jog: relative.frame must be 'base' or 'tool'")
        return JogRequest(path, duration, relative=(xyz, rpy, frame))
    name = obj["named"]
    if name != "home":
        raise _bad(f"jog: unknown named pose {str(name)[:40]!r} (known: home)")
    return JogRequest(path, duration, named=arm.home.copy(), mask=default_mask(arm))


# ------------------------------------------------------------------------------------ gripper, torque


@dataclass(frozen=True)
class GripperRequest:
    target: float  # rad


def parse_gripper(arm: Arm, data: bytes) -> GripperRequest:
    obj = parse_json(data)
    _only(obj, ("target",), "gripper")
    g = arm.gripper
    if g is None:
        raise _bad(f"{arm.name} has no gripper")
    target = obj.get("target")
    if target in ("open", "close", "closed"):
        return GripperRequest(g.open if target == "open" else g.closed)
    angle = _number(target, "gripper: target (rad, or 'open'/'close')")
    if not g.lower - 1e-9 <= angle <= g.upper + 1e-9:
        raise _bad(
            f"gripper: {math.degrees(angle):.1f} deg is outside [{math.degrees(g.lower):.1f}, "
            f"{math.degrees(g.upper):.1f}] deg"
        )
    return GripperRequest(angle)


@dataclass(frozen=True)
class TorqueRequest:
    on: bool


def parse_torque(data: bytes) -> TorqueRequest:
    obj = parse_json(data)
    _only(obj, ("on",), "torque")
    if not isinstance(obj.get("on"), bool):
        raise _bad("torque: on must be true or false")
    return TorqueRequest(obj["on"])
