"""Request bodies: decoded with bounds, or refused with a reason (kind ``bad_request``) before anything moves."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from armctl.errors import RemoteError
from armctl.remote.messages import encode_joint_trajectory
from armctl.remote.requests import (
    MAX_JSON_BYTES,
    parse_gripper,
    parse_jog,
    parse_json,
    parse_lease,
    parse_stream,
    parse_torque,
    parse_trajectory,
)
from tests.helpers import load

ARM = load("wx250s")


def _refused(call, kind: str = "bad_request") -> str:
    with pytest.raises(RemoteError) as caught:
        call()
    assert caught.value.kind == kind, str(caught.value)
    return str(caught.value)


def _json(obj: object) -> bytes:
    return json.dumps(obj).encode()


def test_json_bounds() -> None:
    assert parse_json(b'{"a": 1}') == {"a": 1}
    assert "limit" in _refused(lambda: parse_json(b" " * (MAX_JSON_BYTES + 1)))
    assert "not JSON" in _refused(lambda: parse_json(b"{"))
    assert "not JSON" in _refused(lambda: parse_json(b"\xff\xfe"))
    assert "object" in _refused(lambda: parse_json(b"[1, 2]"))
    assert "not a number" in _refused(lambda: parse_json(b'{"a": NaN}'))
    assert "not a number" in _refused(lambda: parse_json(b'{"a": -Infinity}'))
    assert "not JSON" in _refused(lambda: parse_json(b"[" * 30_000 + b"]" * 30_000))  # nesting


def test_lease_requests() -> None:
    assert parse_lease(_json({"op": "acquire", "client": "teleop"})).client == "teleop"
    assert parse_lease(_json({"op": "release"})).op == "release"
    _refused(lambda: parse_lease(_json({"op": "steal"})))
    _refused(lambda: parse_lease(_json({"op": "acquire", "client": "x" * 65})))
    _refused(lambda: parse_lease(_json({"op": "acquire", "client": "a\nb"})))
    _refused(lambda: parse_lease(_json({"op": "acquire", "extra": 1})))


def test_stream_targets() -> None:
    target = parse_stream(ARM, _json({"t": 1.5, "q": [0.1] * 6, "gripper": 0.5}))
    assert target.t == 1.5 and target.q.tolist() == [0.1] * 6 and target.gripper == 0.5 and not target.end
    assert parse_stream(ARM, _json({"end": True})).end
    assert "6 numbers" in _refused(lambda: parse_stream(ARM, _json({"t": 0.0, "q": [0.0] * 5})))
    assert "number" in _refused(lambda: parse_stream(ARM, _json({"t": 0.0, "q": [0.0] * 5 + [True]})))
    assert "number" in _refused(lambda: parse_stream(ARM, _json({"t": 0.0, "q": [0.0] * 5 + ["1"]})))
    assert "outside" in _refused(lambda: parse_stream(ARM, _json({"t": 0.0, "q": [0.0] * 5 + [1e9]})))
    assert "outside" in _refused(lambda: parse_stream(ARM, _json({"t": -1.0, "q": [0.0] * 6})))
    assert "outside" in _refused(lambda: parse_stream(ARM, _json({"t": 0.0, "q": [0.0] * 6, "gripper": 9.0})))
    assert "number" in _refused(lambda: parse_stream(ARM, _json({"q": [0.0] * 6})))  # t is required
    assert "unknown" in _refused(lambda: parse_stream(ARM, _json({"t": 0.0, "q": [0.0] * 6, "v": 1})))
    assert "end" in _refused(lambda: parse_stream(ARM, _json({"end": "yes"})))


def test_jog_requests() -> None:
    absolute = parse_jog(ARM, _json({"to": [0.3, 0.1, 0.25], "rpy": [0.0, 0.5, 0.0]}))
    assert np.allclose(absolute.goal[:3, 3], [0.3, 0.1, 0.25]) and absolute.mask.tolist() == [1.0] * 6
    free = parse_jog(ARM, _json({"to": [0.3, 0.1, 0.25], "path": "joint", "duration": 2.0}))
    assert free.mask.tolist() == [1, 1, 1, 0, 0, 0] and free.path == "joint" and free.duration == 2.0
    relative = parse_jog(ARM, _json({"relative": {"xyz": [0.01, 0.0, 0.0], "frame": "tool"}}))
    assert relative.relative[0].tolist() == [0.01, 0.0, 0.0] and relative.relative[2] == "tool"
    named = parse_jog(ARM, _json({"named": "home"}))
    assert np.array_equal(named.named, ARM.home)
    assert "exactly one" in _refused(lambda: parse_jog(ARM, _json({})))
    assert "exactly one" in _refused(lambda: parse_jog(ARM, _json({"to": [0, 0, 0.3], "named": "home"})))
    assert "rpy" in _refused(lambda: parse_jog(ARM, _json({"named": "home", "rpy": [0, 0, 0]})))
    assert "outside" in _refused(lambda: parse_jog(ARM, _json({"to": [0, 0, 1e6]})))
    assert "path" in _refused(lambda: parse_jog(ARM, _json({"to": [0, 0, 0.3], "path": "teleport"})))
    assert "duration" in _refused(lambda: parse_jog(ARM, _json({"to": [0, 0, 0.3], "duration": 0})))
    assert "frame" in _refused(lambda: parse_jog(ARM, _json({"relative": {"frame": "world"}})))
    assert "named" in _refused(lambda: parse_jog(ARM, _json({"named": "sleep"})))


def test_gripper_and_torque_requests() -> None:
    g = ARM.gripper
    assert parse_gripper(ARM, _json({"target": "open"})).target == g.open
    assert parse_gripper(ARM, _json({"target": "close"})).target == g.closed
    middle = 0.5 * (g.lower + g.upper)
    assert parse_gripper(ARM, _json({"target": middle})).target == middle
    assert "outside" in _refused(lambda: parse_gripper(ARM, _json({"target": g.upper + 0.1})))
    assert "no gripper" in _refused(lambda: parse_gripper(load("planar_2link"), _json({"target": "open"})))
    assert parse_torque(_json({"on": False})).on is False
    _refused(lambda: parse_torque(_json({"on": 1})))


def _trajectory_json(names, t, positions) -> bytes:
    return _json({"joint_names": names, "t": t, "positions": positions})


def test_trajectory_in_any_joint_order_json_or_cdr() -> None:
    names = list(ARM.joint_names)[::-1] + ["gripper"]
    t = [0.5, 1.0, 1.5]  # a JointTrajectory's time_from_start; the plan starts at 0
    positions = [[0.0] * 6 + [0.5], [0.0] * 5 + [0.1, 0.5], [0.0] * 5 + [0.2, 0.6]]
    for data, encoding in (
        (_trajectory_json(names, t, positions), "application/json"),
        (encode_joint_trajectory(names, t, positions), "application/cdr"),
    ):
        trajectory = parse_trajectory(ARM, data, encoding)
        assert trajectory.t.tolist() == [0.0, 0.5, 1.0]
        assert trajectory.q[:, 0].tolist() == [0.0, 0.1, 0.2]  # 'waist' was the last column
        assert trajectory.gripper.tolist() == [0.5, 0.5, 0.6]


def test_trajectory_refusals() -> None:
    names = list(ARM.joint_names)
    ok = [[0.0] * 6, [0.01] * 6]

    def refused(data: bytes, kind: str = "bad_request") -> str:
        return _refused(lambda: parse_trajectory(ARM, data, "application/json"), kind)

    assert "not a joint" in refused(_trajectory_json(names[:-1] + ["elbow2"], [0, 1], ok))
    assert "no positions" in refused(_trajectory_json(names[:-1], [0, 1], [r[:-1] for r in ok]))
    assert "repeat" in refused(_trajectory_json(names[:-1] + ["waist"], [0, 1], ok))
    assert "after" in refused(_trajectory_json(names, [1, 1], ok))
    assert "one row per time" in refused(_trajectory_json(names, [0, 1, 2], ok))
    assert "limit" in refused(_trajectory_json(names, [0, 1], [[0.0] * 6, [100.0] + [0.0] * 5]))
    assert "too fast" in refused(_trajectory_json(names, [0, 0.01], [[0.0] * 6, [1.0] * 6]), kind="trajectory")
    assert "unknown" in refused(_json({"joint_names": names, "t": [0], "positions": [[0] * 6], "v": []}))
    assert "malformed" in _refused(lambda: parse_trajectory(ARM, b"\x00\x01\x00\x00" + bytes(8), "application/cdr"))
    assert "number" in refused(_trajectory_json(names, [0, math.pi], [[0.0] * 6, [None] * 6]))


def test_trajectory_limits_of_a_prismatic_joint_are_in_mm() -> None:
    """The rail's carriage (limits 0–1000 mm): a point up to 2 mm beyond a limit is clamped to it, as a
    trajectory file's is (2 deg, 2 mm on a prismatic joint); 30 mm beyond is refused in mm (unscaled, the 2 deg
    tolerance let a slide through 34.9 mm beyond)."""
    rail = load("linear_rail")

    def rail_trajectory(end: float) -> bytes:
        return _trajectory_json(["carriage"], [0.0, 30.0], [[0.5], [end]])

    assert parse_trajectory(rail, rail_trajectory(1.0015), "application/json").q[-1, 0] == 1.0
    message = _refused(lambda: parse_trajectory(rail, rail_trajectory(1.03), "application/json"))
    assert message.endswith("trajectory point 1: carriage = 1030.00 mm is beyond its upper limit"), message
    # a revolute joint's still in degrees: 3 deg beyond the waist's limit
    waist = ARM.upper[0] + math.radians(3.0)
    q = [[0.0] * 6, [waist] + [0.0] * 5]
    message = _refused(
        lambda: parse_trajectory(ARM, _trajectory_json(list(ARM.joint_names), [0, 30], q), "application/json")
    )
    assert message.endswith(f"trajectory point 1: waist = {math.degrees(waist):.2f} deg is beyond its upper limit")
