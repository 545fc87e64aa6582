"""The wire format, byte for byte: rmw_zenoh key expressions, liveliness tokens and attachments, ROS 2 CDR payloads.

References not written here: the RIHS01 hashes as ``ros2 topic info --verbose`` prints them on ROS 2 Jazzy
(``sensor_msgs/msg/JointState`` → ``RIHS01_a13ee3…260e``, ``trajectory_msgs/msg/JointTrajectory`` →
``RIHS01_179b33…796e``) and as rosbags computes them from the message definitions; the attachment as zenoh-ext's
own serializer (the one rmw_zenoh_cpp calls) lays it out; the CDR bytes as rosbags serialises them, and as the
OMG CDR rules (little-endian, each primitive aligned to its size from the end of the 4-byte encapsulation header)
give them, packed by hand below.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from zenoh.ext import Int64, UInt8, z_serialize

from armctl.errors import RemoteError
from armctl.remote import keys
from armctl.remote.attachment import ATTACHMENT_SIZE, Attachment, gid_for
from armctl.remote.messages import (
    MAX_JOINTS,
    MAX_POINTS,
    JointStateTemplate,
    PoseStampedTemplate,
    decode_joint_state,
    decode_joint_trajectory,
    decode_pose_stamped,
    encode_joint_state,
    encode_joint_trajectory,
    encode_pose_stamped,
    matrix_from_quaternion,
    quaternion_from_matrix,
)
from armctl.transforms import pose, rpy_to_matrix

JAZZY = get_typestore(Stores.ROS2_JAZZY)

# ------------------------------------------------------------------------------------ type hashes, keys


@pytest.mark.parametrize("ros_type", [keys.JOINT_STATE, keys.JOINT_TRAJECTORY, keys.POSE_STAMPED], ids=lambda t: t.name)
def test_type_hashes_are_jazzys(ros_type: keys.RosType) -> None:
    assert ros_type.type_hash == JAZZY.hash_rihs01(ros_type.name)


def test_type_hashes_match_ros2_topic_info_on_jazzy() -> None:
    # as printed by `ros2 topic info --verbose` for /joint_states and a JTC's joint_trajectory on Jazzy
    assert keys.JOINT_STATE.type_hash == "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
    assert keys.JOINT_TRAJECTORY.type_hash == "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e"


def test_joint_states_key_expression() -> None:
    assert keys.topic_key(0, "/joint_states", keys.JOINT_STATE) == (
        "0/joint_states/sensor_msgs::msg::dds_::JointState_/"
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
    )


def test_joint_trajectory_key_expression_keeps_inner_slashes() -> None:
    assert keys.topic_key(7, "/arm_controller/joint_trajectory/", keys.JOINT_TRAJECTORY) == (
        "7/arm_controller/joint_trajectory/trajectory_msgs::msg::dds_::JointTrajectory_/"
        "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e"
    )


def test_namespace_and_topic_names() -> None:
    assert keys.topic_name("joint_states", "/left_arm/") == "/left_arm/joint_states"
    assert keys.topic_name("joint_states") == "/joint_states"
    for bad in ("joint states", "/a//b", "/1abc", "/a*", "/$x", ""):
        with pytest.raises(ValueError):
            keys.topic_name(bad)
    with pytest.raises(ValueError):
        keys.topic_key(233, "/joint_states", keys.JOINT_STATE)


def test_liveliness_tokens_as_rmw_zenoh_writes_them() -> None:
    zid = "a1b2c3d4e5f60718293a4b5c6d7e8f90"
    assert keys.node_token(0, zid, 0, "armctl_wx250s") == f"@ros2_lv/0/{zid}/0/0/NN/%/%/armctl_wx250s"
    assert keys.publisher_token(0, zid, 0, 1, "armctl_wx250s", "/joint_states", keys.JOINT_STATE) == (
        f"@ros2_lv/0/{zid}/0/1/MP/%/%/armctl_wx250s/%joint_states/sensor_msgs::msg::dds_::JointState_/"
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e/::,10:,:,:,,"
    )
    token = keys.publisher_token(
        3, zid, 2, 5, "armctl_x", "/left/joint_states", keys.JOINT_STATE, namespace="/left"
    ).split("/")
    assert token[7] == "%left" and token[9] == "%left%joint_states" and len(token) == 13


def test_arm_names_and_node_names() -> None:
    assert keys.ArmKeys("wx250s").command("jog") == "armctl/wx250s/jog"
    assert keys.ArmKeys("wx250s").alive == "armctl/served/wx250s"
    assert keys.ros_node_name("left-arm.2") == "armctl_left_arm_2"
    for bad in ("a/b", "a*", "", "x" * 64, "$y", "a?b", "a#b"):
        with pytest.raises(ValueError):
            keys.ArmKeys(bad)


# ------------------------------------------------------------------------------------------ attachment


def test_attachment_golden_bytes() -> None:
    gid = bytes(range(16))
    encoded = Attachment(5, 1_700_000_000_123_456_789, gid).encode()
    assert len(encoded) == ATTACHMENT_SIZE == 33
    assert encoded.hex() == ("050000000000000015cd853dfe9c971710000102030405060708090a0b0c0d0e0f")


@pytest.mark.parametrize("sequence, stamp", [(1, 0), (2**63 - 1, -1), (-7, 1_790_000_000_000_000_000)])
def test_attachment_is_what_zenoh_ext_serializes(sequence: int, stamp: int) -> None:
    gid = gid_for("@ros2_lv/0/zid/0/1/MP/%/%/n/%t/T/H/::,10:,:,:,,")
    reference = z_serialize((Int64(sequence), Int64(stamp), [UInt8(b) for b in gid])).to_bytes()
    assert Attachment(sequence, stamp, gid).encode() == reference
    assert Attachment.decode(reference) == Attachment(sequence, stamp, gid)


def test_attachment_refuses_other_layouts() -> None:
    good = Attachment(1, 2, bytes(16)).encode()
    for bad in (good[:-1], good + b"\x00", good[:16] + b"\x18" + bytes(16), b""):
        with pytest.raises(ValueError):
            Attachment.decode(bad)
    with pytest.raises(ValueError):
        Attachment(1, 2, bytes(24))
    with pytest.raises(ValueError):
        Attachment(2**63, 0, bytes(16))


def test_gids_differ_per_entity() -> None:
    assert gid_for("a") != gid_for("b") and len(gid_for("a")) == 16


# ------------------------------------------------------------------------------- CDR by the OMG rules


class _Cdr:
    """A hand packer of little-endian CDR (XCDR1) with its 4-byte encapsulation header."""

    def __init__(self) -> None:
        self.body = bytearray()

    def _align(self, size: int) -> None:
        self.body += bytes(-len(self.body) % size)

    def u32(self, v: int) -> None:
        self._align(4)
        self.body += struct.pack("<I", v)

    def i32(self, v: int) -> None:
        self._align(4)
        self.body += struct.pack("<i", v)

    def f64(self, v: float) -> None:
        self._align(8)
        self.body += struct.pack("<d", v)

    def string(self, s: str) -> None:
        self.u32(len(s) + 1)
        self.body += s.encode() + b"\x00"

    def doubles(self, values: list[float]) -> None:
        self.u32(len(values))
        for v in values:
            self.f64(v)

    def header(self, sec: int, nanosec: int, frame: str) -> None:
        self.i32(sec)
        self.u32(nanosec)
        self.string(frame)

    def bytes(self) -> bytes:
        return b"\x00\x01\x00\x00" + bytes(self.body)


JOINT_STATE_GOLDEN = (
    "00010000010000000065cd1d0100000000000000020000000600000077616973740000000900000073686f756c646572"
    "000000000200000000000000000000000000e03f000000000000d0bf0000000000000000"
)


def test_joint_state_golden_bytes() -> None:
    payload = encode_joint_state(1_500_000_000, ["waist", "shoulder"], [0.5, -0.25])
    assert payload.hex() == JOINT_STATE_GOLDEN
    cdr = _Cdr()
    cdr.header(1, 500_000_000, "")
    cdr.u32(2)
    cdr.string("waist")
    cdr.string("shoulder")
    cdr.doubles([0.5, -0.25])
    cdr.doubles([])
    cdr.doubles([])
    assert payload == cdr.bytes()
    message = decode_joint_state(payload)
    assert message.stamp_ns == 1_500_000_000 and message.names == ("waist", "shoulder")
    assert message.position.tolist() == [0.5, -0.25] and message.velocity.size == 0


def test_joint_trajectory_golden_bytes() -> None:
    payload = encode_joint_trajectory(["waist", "shoulder"], [0.0, 0.25], [[0.0, 0.0], [0.5, -0.25]])
    assert payload.hex() == (
        "0001000000000000000000000100000000000000020000000600000077616973740000000900000073686f75"
        "6c64657200000000020000000200000000000000000000000000000000000000000000000000000000000000"
        "000000000000000002000000000000000000e03f000000000000d0bf00000000000000000000000000000000"
        "80b2e60e"
    )
    cdr = _Cdr()
    cdr.header(0, 0, "")
    cdr.u32(2)
    cdr.string("waist")
    cdr.string("shoulder")
    cdr.u32(2)
    for q, (sec, nanosec) in (([0.0, 0.0], (0, 0)), ([0.5, -0.25], (0, 250_000_000))):
        cdr.doubles(q)
        cdr.doubles([])  # velocities, accelerations, effort
        cdr.doubles([])
        cdr.doubles([])
        cdr.i32(sec)
        cdr.u32(nanosec)
    assert payload == cdr.bytes()
    message = decode_joint_trajectory(payload)
    assert message.names == ("waist", "shoulder")
    assert message.t.tolist() == [0.0, 0.25] and message.positions.tolist() == [[0.0, 0.0], [0.5, -0.25]]


def test_pose_stamped_golden_bytes() -> None:
    T = pose([0.1, 0.2, 0.3], [0.0, 0.0, math.pi / 2])
    payload = encode_pose_stamped(2_000_000_001, "world", T)
    assert payload.hex() == (
        "00010000020000000100000006000000776f726c64000000000000009a9999999999b93f9a9999999999c93f"
        "333333333333d33f00000000000000000000000000000000cc3b7f669ea0e63fcd3b7f669ea0e63f"
    )
    cdr = _Cdr()
    cdr.header(2, 1, "world")
    for v in (0.1, 0.2, 0.3, 0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)):
        cdr.f64(v)
    assert np.allclose(np.frombuffer(payload[-56:], "<f8"), np.frombuffer(cdr.bytes()[-56:], "<f8"), atol=1e-16)
    assert payload[:-56] == cdr.bytes()[:-56]
    stamp, frame, decoded = decode_pose_stamped(payload)
    assert stamp == 2_000_000_001 and frame == "world" and np.allclose(decoded, T, atol=1e-12)


def test_rosbags_reads_what_is_published() -> None:
    payload = encode_joint_state(12_345, ["a", "b", "c"], [1.0, 2.0, 3.0], [0.1, 0.2, 0.3])
    message = JAZZY.deserialize_cdr(payload, "sensor_msgs/msg/JointState")
    assert message.name == ["a", "b", "c"] and message.velocity.tolist() == [0.1, 0.2, 0.3]
    assert message.header.stamp.sec == 0 and message.header.stamp.nanosec == 12_345


@pytest.mark.parametrize("names", [["waist"], ["waist", "shoulder", "elbow"], [f"joint_{i}" for i in range(7)]])
def test_the_publishers_templates_give_rosbags_bytes(names: list[str]) -> None:
    rng = np.random.default_rng(len(names))
    state, pose_template = JointStateTemplate(names), PoseStampedTemplate("world")
    for _ in range(50):
        stamp = int(rng.integers(0, 2**31 * 10**9))
        q = rng.normal(size=len(names))
        assert state.encode(stamp, q) == encode_joint_state(stamp, names, q)
        T = pose(rng.normal(size=3), rng.uniform(-math.pi, math.pi, size=3))
        assert pose_template.encode(stamp, T) == encode_pose_stamped(stamp, "world", T)


@pytest.mark.parametrize("seed", range(5))
def test_quaternion_round_trip(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for rpy in rng.uniform(-math.pi, math.pi, size=(50, 3)):
        R = rpy_to_matrix(rpy)
        q = quaternion_from_matrix(R)
        assert abs(np.linalg.norm(q) - 1) < 1e-12 and q[3] >= 0
        assert np.allclose(matrix_from_quaternion(q), R, atol=1e-12)
    for angle, axis in ((math.pi, 0), (math.pi, 1), (math.pi, 2)):  # the w = 0 branches
        R = rpy_to_matrix(np.eye(3)[axis] * angle)
        assert np.allclose(matrix_from_quaternion(quaternion_from_matrix(R)), R, atol=1e-12)


# ----------------------------------------------------------------------------------- bounded decoding


def _refused(payload: bytes, decode=decode_joint_state) -> str:
    with pytest.raises(RemoteError) as caught:
        decode(payload)
    assert caught.value.kind == "bad_request"
    return str(caught.value)


def test_joint_state_decode_is_bounded() -> None:
    good = encode_joint_state(0, ["a", "b"], [0.0, 1.0])
    assert "header" in _refused(b"\x01\x01\x00\x00" + good[4:])
    assert "header" in _refused(b"")
    for cut in (12, 20, len(good) - 4):
        assert "malformed" in _refused(good[:cut])
    assert "finite" in _refused(encode_joint_state(0, ["a", "b"], [0.0, math.nan]))
    assert "finite" in _refused(encode_joint_state(0, ["a"], [math.inf]))
    assert "repeat" in _refused(encode_joint_state(0, ["a", "a"], [0.0, 1.0]))
    assert "expected 2" in _refused(encode_joint_state(0, ["a", "b"], [0.0]))
    names = [f"j{i}" for i in range(MAX_JOINTS + 1)]
    assert "at most" in _refused(encode_joint_state(0, names, np.zeros(len(names))))
    assert "too long" in _refused(encode_joint_state(0, ["x" * 65], [0.0]))
    assert "limit" in _refused(good + bytes(70_000))
    huge_count = bytearray(good)
    huge_count[20:24] = struct.pack("<I", 2**31)  # the names' count
    assert "malformed" in _refused(bytes(huge_count))


def test_joint_trajectory_decode_is_bounded() -> None:
    def refused(names, t, q) -> str:
        return _refused(encode_joint_trajectory(names, t, q), decode_joint_trajectory)

    assert "after" in refused(["a"], [0.0, 0.0], [[0.0], [1.0]])
    assert "after" in refused(["a"], [1.0, 0.5], [[0.0], [1.0]])
    assert "non-negative" in refused(["a"], [-1.0, 0.5], [[0.0], [1.0]])
    assert "longer" in refused(["a"], [0.0, 601.0], [[0.0], [1.0]])
    assert "finite" in refused(["a"], [0.0, 1.0], [[0.0], [math.nan]])
    assert "no joint names" in refused([], [0.0], np.zeros((1, 0)))
    assert "points" in refused(["a"], [], np.zeros((0, 1)))
    many = np.arange(MAX_POINTS + 1) * 0.01
    assert "points" in refused(["a"], many, np.zeros((len(many), 1)))
    payload = bytearray(encode_joint_trajectory(["a"], [0.0], [[0.0]]))
    payload[-4:] = struct.pack("<I", 1_000_000_000)  # nanosec out of range
    assert "nanosec" in _refused(bytes(payload), decode_joint_trajectory)
