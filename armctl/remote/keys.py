"""Zenoh key expressions: the rmw_zenoh (ROS 2) names of the topics a served arm publishes, and armctl's own.

rmw_zenoh maps a ROS 2 topic to ``<domain>/<topic without its outer '/'>/<DDS type name>/<type hash>``, e.g.
``0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13e…``; inner slashes stay (only liveliness tokens
replace them with ``%``). The type hash is REP-2011's RIHS01 of the message definition, which changes with the
ROS distribution: the hashes here are Jazzy's (Humble puts the literal ``TypeHashNotSupported`` there instead).

Discovery in the ROS graph (``ros2 topic list``) goes through liveliness tokens under ``@ros2_lv``;
:func:`node_token` and :func:`publisher_token` build them as rmw_zenoh_cpp's ``liveliness_utils.cpp`` does.

armctl's own keys live under ``armctl/<name>/…`` (:class:`ArmKeys`): the command queryables, the heartbeat, and
a liveliness token ``armctl/served/<name>`` by which clients find served arms.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = [
    "DEFAULT_DOMAIN",
    "JOINT_STATE",
    "JOINT_TRAJECTORY",
    "POSE_STAMPED",
    "PUBLISHER_QOS",
    "SERVED_PREFIX",
    "ArmKeys",
    "RosType",
    "check_arm_name",
    "mangle",
    "node_token",
    "publisher_token",
    "ros_node_name",
    "topic_key",
    "topic_name",
]

DEFAULT_DOMAIN = 0  # ROS_DOMAIN_ID
SERVED_PREFIX = "armctl/served"  # liveliness tokens of served arms: armctl/served/<name>
ROS_ADMIN_SPACE = "@ros2_lv"


@dataclass(frozen=True)
class RosType:
    """A ROS 2 message type: its name (``pkg/msg/Type``), DDS type name and RIHS01 hash (ROS 2 Jazzy)."""

    name: str
    type_hash: str

    @property
    def dds_name(self) -> str:
        """``pkg::msg::dds_::Type_``, the name rmw_zenoh puts in key expressions."""
        package, kind, base = self.name.split("/")
        return f"{package}::{kind}::dds_::{base}_"


# RIHS01 hashes of ROS 2 Jazzy's message definitions (tests/remote check them against rosbags' own computation
# and against ``ros2 topic info --verbose`` output on Jazzy machines).
JOINT_STATE = RosType(
    "sensor_msgs/msg/JointState", "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
)
JOINT_TRAJECTORY = RosType(
    "trajectory_msgs/msg/JointTrajectory", "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e"
)
POSE_STAMPED = RosType(
    "geometry_msgs/msg/PoseStamped", "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
)

# The QoS field of a liveliness token, as rmw_zenoh writes it: every field equal to rmw_zenoh's default
# (reliable, volatile, keep-last 42, infinite deadline/lifespan, automatic liveliness) is left empty, so
# reliable + volatile + keep-last 10 (rclcpp's default profile, which armctl publishes with) is "::,10:,:,:,,".
PUBLISHER_QOS = "::,10:,:,:,,"

_ROS_NAME = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")
_ARM_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,62}$")


def topic_name(topic: str, namespace: str = "") -> str:
    """The fully qualified ROS topic name (``/ns/topic``); ValueError if it is not a valid ROS name."""
    name = "/" + "/".join(part for part in (namespace.strip("/"), topic.strip("/")) if part)
    if not _ROS_NAME.match(name):
        raise ValueError(f"{name!r} is not a valid ROS topic name (letters, digits and '_', parts separated by '/')")
    return name


def topic_key(domain: int, topic: str, ros_type: RosType) -> str:
    """rmw_zenoh's key expression of a ROS topic: ``<domain>/<topic without outer '/'>/<DDS type>/<hash>``."""
    if not 0 <= domain <= 232:
        raise ValueError(f"ROS domain id must be in [0, 232], got {domain}")
    return f"{domain}/{topic_name(topic).strip('/')}/{ros_type.dds_name}/{ros_type.type_hash}"


def mangle(name: str) -> str:
    """A ROS name as it appears inside one liveliness-token chunk: every '/' becomes '%'."""
    return name.replace("/", "%")


def ros_node_name(arm_name: str) -> str:
    """The ROS node name a served arm announces: ``armctl_<arm name>``, with characters ROS forbids as '_'."""
    return "armctl_" + re.sub(r"[^A-Za-z0-9_]", "_", arm_name)


def node_token(domain: int, zid: str, node_id: int, node: str, namespace: str = "/", enclave: str = "/") -> str:
    """The liveliness token of a ROS node (entity kind ``NN``)."""
    return "/".join(
        (ROS_ADMIN_SPACE, str(domain), zid, str(node_id), str(node_id), "NN", mangle(enclave), mangle(namespace), node)
    )


def publisher_token(
    domain: int,
    zid: str,
    node_id: int,
    entity_id: int,
    node: str,
    topic: str,
    ros_type: RosType,
    *,
    namespace: str = "/",
    enclave: str = "/",
    qos: str = PUBLISHER_QOS,
) -> str:
    """The liveliness token of a ROS publisher (entity kind ``MP``) of ``topic`` (fully qualified)."""
    return "/".join(
        (
            ROS_ADMIN_SPACE,
            str(domain),
            zid,
            str(node_id),
            str(entity_id),
            "MP",
            mangle(enclave),
            mangle(namespace),
            node,
            mangle(topic_name(topic)),
            ros_type.dds_name,
            ros_type.type_hash,
            qos,
        )
    )


def check_arm_name(name: str) -> str:
    """``name`` if it can be one chunk of a key expression (letters, digits, ``_ . -``, at most 63), else
    ValueError."""
    if not _ARM_NAME.match(name):
        raise ValueError(
            f"served-arm name {name!r} must be 1-63 letters, digits, '_', '.' or '-' (no '/', '*', '$', '?', '#')"
        )
    return name


@dataclass(frozen=True)
class ArmKeys:
    """armctl's key expressions for the served arm called ``name``."""

    name: str

    def __post_init__(self) -> None:
        check_arm_name(self.name)

    @property
    def prefix(self) -> str:
        return f"armctl/{self.name}"

    @property
    def alive(self) -> str:
        """The server's liveliness token (gone when the server is)."""
        return f"{SERVED_PREFIX}/{self.name}"

    @property
    def heartbeat(self) -> str:
        """Where the commanding client puts its lease token to say it is still there (the dead-man)."""
        return f"{self.prefix}/heartbeat"

    def command(self, verb: str) -> str:
        """The queryable of one request kind (``lease``, ``trajectory``, ``stream``, ``jog``, ...)."""
        return f"{self.prefix}/{verb}"
