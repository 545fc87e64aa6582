"""``armctl serve``: one arm as a Zenoh service that ROS 2 (rmw_zenoh) sees as a node publishing its state.

Published every control tick, with rmw_zenoh's key expressions and per-sample attachment (:mod:`.keys`,
:mod:`.attachment`): ``/joint_states`` (``sensor_msgs/msg/JointState``, the arm's joints then the gripper) and
``/tool_pose`` (``geometry_msgs/msg/PoseStamped``, frame ``world``), in CDR (:mod:`.messages`). Liveliness tokens
announce the node and both publishers in the ROS graph, and the arm to armctl clients (``armctl/served/<name>``).

Requests are Zenoh queries on ``armctl/<name>/<verb>`` (:mod:`.requests` for the bodies). Each gets a JSON reply
``{"status": ...}``: ``accepted`` when a motion starts, then one of ``done`` (with the measured joints, gripper
and tool pose), ``refused`` (``kind`` and ``reason``: nothing moved), ``stopped`` (a stop or the dead-man ended
it; the arm braked and holds) or ``failed`` (a backend fault). Commands need the lease (``?lease=TOKEN`` in the
selector); ``status`` and ``stop`` are open to every client. Motions run in :class:`~.control.ServedArm`.
"""

from __future__ import annotations

import json
import queue
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from armctl.errors import RemoteError
from armctl.model.arm import Arm
from armctl.motion.backend import Backend
from armctl.remote import keys
from armctl.remote.attachment import Attachment, gid_for
from armctl.remote.control import Job, ServedArm, StateSample
from armctl.remote.lease import DEFAULT_DEADMAN, Lease
from armctl.remote.messages import MAX_TRAJECTORY_BYTES, JointStateTemplate, PoseStampedTemplate
from armctl.remote.requests import (
    MAX_JSON_BYTES,
    parse_gripper,
    parse_jog,
    parse_lease,
    parse_stream,
    parse_torque,
    parse_trajectory,
)
from armctl.remote.stream import DEFAULT_STREAM_DELAY
from armctl.remote.transport import DEFAULT_ENDPOINT, callback, open_session, zenoh_config

__all__ = ["ArmServer", "ServeOptions", "VERBS", "prepare"]

VERBS = ("status", "lease", "trajectory", "stream", "jog", "gripper", "torque", "stop")
MAX_HEARTBEAT_BYTES = 128
CLOSE_TIMEOUT = 15.0  # s for the control loop to bring the arm to rest and stop
TRAJECTORY_QUEUE = 4  # trajectory requests waiting to be decoded (bounded: a flood blocks its own sender)


@dataclass(frozen=True)
class ServeOptions:
    """How to serve: ``name`` (default the arm's), Zenoh endpoints to listen on / connect to, the ROS domain
    and namespace, the control rate (Hz), margin (rad), speed fraction, dead-man (s), stream delay (s) and an
    optional Zenoh configuration file (TLS, access control)."""

    name: str | None = None
    listen: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    connect: tuple[str, ...] = ()
    domain: int = keys.DEFAULT_DOMAIN
    namespace: str = ""
    rate_hz: float = 100.0
    margin: float = 0.0
    speed: float = 1.0
    deadman: float = DEFAULT_DEADMAN
    stream_delay: float = DEFAULT_STREAM_DELAY
    zenoh_config: str | None = None
    backend_kind: str = "sim"


def prepare(arm: Arm) -> None:
    """Load (or compile) the IK kernel now, before a backend connects: the first jog then plans at once, and
    servos whose Bus Watchdog is armed are not left without commands while it loads."""
    arm.ik(arm.fk(arm.home), q0=arm.home)


class _QueryReplier:
    """Replies to one query with JSON; :meth:`finish` sends the last reply and finalises the query."""

    def __init__(self, query: Any, key: str) -> None:
        self._query, self._key = query, key
        self._lock = threading.Lock()
        self._done = False

    def _send(self, body: dict[str, Any]) -> None:
        try:
            self._query.reply(self._key, json.dumps(body, allow_nan=False), encoding="application/json")
        except Exception:  # the client may be gone; nothing to tell it
            pass

    def accepted(self, body: dict[str, Any]) -> None:
        with self._lock:
            if not self._done:
                self._send({"status": "accepted", **body})

    def finish(self, status: str, body: dict[str, Any]) -> None:
        with self._lock:
            if self._done:
                return
            self._done = True
            self._send({"status": status, **body})
            try:
                self._query.drop()
            except Exception:
                pass


class ArmServer:
    """Serves the connected ``backend`` of ``arm`` as ``options`` say. :meth:`start`, then :meth:`close`
    (also a context manager). ``log`` receives one-line messages (default: stderr)."""

    def __init__(
        self, arm: Arm, backend: Backend, options: ServeOptions, log: Callable[[str], None] | None = None
    ) -> None:
        self.arm, self.backend, self.options = arm, backend, options
        self.name = keys.check_arm_name(options.name or arm.name)
        self.keys = keys.ArmKeys(self.name)
        self.joint_states_topic = keys.topic_name("joint_states", options.namespace)
        self.tool_pose_topic = keys.topic_name("tool_pose", options.namespace)
        self.joint_states_key = keys.topic_key(options.domain, self.joint_states_topic, keys.JOINT_STATE)
        self.tool_pose_key = keys.topic_key(options.domain, self.tool_pose_topic, keys.POSE_STAMPED)
        self._log = log or (lambda line: print(line, file=sys.stderr))
        names = list(arm.joint_names) + ([arm.gripper.name] if arm.gripper is not None else [])
        self._state_template = JointStateTemplate(names)
        self._joints_template = JointStateTemplate(arm.joint_names)
        self._pose_template = PoseStampedTemplate("world")
        self.lease = Lease(options.deadman)
        self.served: ServedArm | None = None
        self._session: Any = None
        self._entities: list[Any] = []
        self._thread: threading.Thread | None = None
        self._worker: threading.Thread | None = None
        self._trajectories: queue.Queue[Any] = queue.Queue(TRAJECTORY_QUEUE)
        self._sequence = 0

    # -------------------------------------------------------------------------------------- lifecycle

    def start(self) -> ArmServer:
        options = self.options
        config = zenoh_config(listen=options.listen, connect=options.connect, config_file=options.zenoh_config)
        self._session = session = open_session(config, ", ".join(options.listen + options.connect) or "the network")
        zid = str(session.zid())
        node = keys.ros_node_name(self.name)
        namespace = keys.topic_name(options.namespace) if options.namespace else "/"
        state_token = keys.publisher_token(
            options.domain, zid, 0, 1, node, self.joint_states_topic, keys.JOINT_STATE, namespace=namespace
        )
        pose_token = keys.publisher_token(
            options.domain, zid, 0, 2, node, self.tool_pose_topic, keys.POSE_STAMPED, namespace=namespace
        )
        self._state_gid, self._pose_gid = gid_for(state_token), gid_for(pose_token)
        self.served = ServedArm(
            self.backend,
            self.lease,
            self._publish,
            rate_hz=options.rate_hz,
            margin=options.margin,
            speed=options.speed,
            stream_delay=options.stream_delay,
            log=self._log,
        )
        self._state_pub = session.declare_publisher(self.joint_states_key, encoding="application/cdr")
        self._pose_pub = session.declare_publisher(self.tool_pose_key, encoding="application/cdr")
        liveliness = session.liveliness()
        for token in (keys.node_token(options.domain, zid, 0, node, namespace=namespace), state_token, pose_token):
            self._entities.append(liveliness.declare_token(token))
        self._entities.append(session.declare_subscriber(self.keys.heartbeat, callback(self._on_heartbeat)))
        for verb in VERBS:
            handler = self._enqueue_trajectory if verb == "trajectory" else self._handler(verb)
            self._entities.append(session.declare_queryable(self.keys.command(verb), callback(handler)))
        self._worker = threading.Thread(target=self._decode_trajectories, name="armctl-trajectories", daemon=True)
        self._worker.start()
        self._thread = threading.Thread(target=self.served.run, name="armctl-control", daemon=True)
        self._thread.start()
        # announced last: a client that finds the arm finds it answering
        self._entities.append(liveliness.declare_token(self.keys.alive))
        return self

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the control loop ends (a backend fault or :meth:`close`); True if it has."""
        assert self.served is not None
        return self.served.finished.wait(timeout)

    def close(self) -> None:
        """Brake and hold, stop the control loop, undeclare everything, close the session. Idempotent."""
        if self.served is not None and self._thread is not None:
            self.served.shutdown()
            if not self.served.finished.wait(CLOSE_TIMEOUT):
                self._log("armctl serve: the control loop did not stop in time")
        if self._worker is not None:
            while True:  # make room for the worker's stop signal: requests still waiting are dropped
                try:
                    self._trajectories.put_nowait(None)
                    break
                except queue.Full:
                    self._trajectories.get_nowait()
            self._worker.join(2.0)
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except Exception:
                pass
        self._entities.clear()
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> ArmServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------- publishing

    def _publish(self, sample: StateSample) -> None:
        self._sequence += 1
        if self.arm.gripper is not None and sample.gripper is not None:
            state = self._state_template.encode(sample.stamp_ns, [*sample.q, sample.gripper])
        else:  # no gripper, or not read this tick: the joints alone
            state = self._joints_template.encode(sample.stamp_ns, sample.q)
        pose = self._pose_template.encode(sample.stamp_ns, sample.pose)
        for publisher, payload, gid in (
            (self._state_pub, state, self._state_gid),
            (self._pose_pub, pose, self._pose_gid),
        ):
            publisher.put(payload, attachment=Attachment(self._sequence, sample.stamp_ns, gid).encode())

    # --------------------------------------------------------------------------------------- requests

    def _on_heartbeat(self, sample: Any) -> None:
        payload = sample.payload
        if len(payload) <= MAX_HEARTBEAT_BYTES:
            self.lease.touch(payload.to_bytes().decode("ascii", "replace"))

    def _handler(self, verb: str) -> Callable[[Any], None]:
        def on_query(query: Any) -> None:
            self._answer(verb, query)

        return on_query

    def _enqueue_trajectory(self, query: Any) -> None:
        try:
            self._trajectories.put_nowait(query)  # decoded on a worker thread, never on Zenoh's
        except queue.Full:
            _QueryReplier(query, self.keys.command("trajectory")).finish(
                "refused", {"kind": "busy", "reason": "too many trajectory requests at once"}
            )

    def _decode_trajectories(self) -> None:
        while (query := self._trajectories.get()) is not None:
            self._answer("trajectory", query)

    def _answer(self, verb: str, query: Any) -> None:
        reply = _QueryReplier(query, self.keys.command(verb))
        try:
            payload = query.payload
            limit = MAX_TRAJECTORY_BYTES if verb == "trajectory" else MAX_JSON_BYTES
            if payload is not None and len(payload) > limit:
                raise RemoteError(f"request of {len(payload)} bytes is over the {limit}-byte limit", kind="bad_request")
            data = payload.to_bytes() if payload is not None else b""
            token = query.parameters.get("lease")
            encoding = str(query.encoding) if query.encoding is not None else ""
            self._dispatch(verb, data, token, encoding, reply)
        except RemoteError as exc:
            reply.finish("refused", {"kind": exc.kind, "reason": str(exc)})
        except Exception as exc:  # never let a request take the server down
            reply.finish("refused", {"kind": "bad_request", "reason": f"{type(exc).__name__}: {str(exc)[:200]}"})

    def _dispatch(self, verb: str, data: bytes, token: str | None, encoding: str, reply: _QueryReplier) -> None:
        served = self.served
        assert served is not None
        arm = self.arm
        if verb == "status":
            reply.finish("done", self._status())
            return
        if verb == "stop":
            served.stop("stopped by a stop request", reply)
            return
        if verb == "lease":
            request = parse_lease(data)
            if request.op == "acquire":
                lease = self.lease.acquire(request.client)
                reply.finish("done", {"lease": lease, "deadman_s": self.lease.deadman})
            else:
                reply.finish("done", {"released": self.lease.release(token)})
            return
        self.lease.check(token)
        if verb == "stream":
            target = parse_stream(arm, data)
            served.push_target(target)
            reply.finish("accepted", {"t": target.t})
            return
        parsers: dict[str, Callable[[], Any]] = {
            "trajectory": lambda: parse_trajectory(arm, data, encoding),
            "jog": lambda: parse_jog(arm, data),
            "gripper": lambda: parse_gripper(arm, data),
            "torque": lambda: parse_torque(data),
        }
        served.submit(Job(verb, parsers[verb](), reply))

    def _status(self) -> dict[str, Any]:
        served = self.served
        assert served is not None
        arm, sample = self.arm, served.latest
        return {
            "name": self.name,
            "arm": arm.name,
            "joints": list(arm.joint_names),
            "gripper": arm.gripper.name if arm.gripper is not None else None,
            "backend": self.options.backend_kind,
            "rate_hz": self.options.rate_hz,
            "joint_states_key": self.joint_states_key,
            "tool_pose_key": self.tool_pose_key,
            "q": sample.q.tolist(),
            "gripper_angle": sample.gripper,
            "xyz": sample.pose[:3, 3].tolist(),
            **served.status(),
        }
