"""A client of a served arm: watch its state, take the lease, and command it (finding arms:
:mod:`armctl.remote.discovery`).

Any number of clients may watch (:meth:`ArmClient.state` is the latest ``/joint_states`` sample); one at a time
commands, after :meth:`ArmClient.acquire` — the client then sends heartbeats so the server's dead-man stays
quiet. A request that the server refuses, or a motion that a stop or the dead-man ended, raises
:class:`~armctl.errors.RemoteError` naming the reason; a server that goes away (its liveliness token vanishes,
a query ends unanswered, or no state arrives for ``stale_after`` s) raises :class:`~armctl.errors.ServerLost`.
All values are SI: rad, m, s.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import RemoteError, ServerLost
from armctl.motion.trajectory import Trajectory
from armctl.remote import keys
from armctl.remote.discovery import ServedArmInfo, decode_reply, endpoints_of, info_from_status, served_names
from armctl.remote.messages import MAX_TRAJECTORY_DURATION, decode_joint_state, encode_joint_trajectory
from armctl.remote.transport import callback, open_session, zenoh_config, zenoh_module

__all__ = ["ArmClient", "ArmState"]

MOTION_TIMEOUT = MAX_TRAJECTORY_DURATION + 120.0  # s a motion request may take, approach included
QUICK_TIMEOUT = 5.0  # s for requests that answer at once
_END = object()


@dataclass(frozen=True)
class ArmState:
    """The latest measured state: joints (n,) rad, gripper rad (None if absent), the server's stamp (ns since
    the epoch) and when it was received (``time.monotonic()`` s)."""

    q: NDArray[np.float64]
    gripper: float | None
    stamp_ns: int
    received_at: float


class ArmClient:
    """A connection to the arm served as ``name`` (None: the only one there) through ``endpoint``.

    ``client_name`` is what watchers see as the commanding client; ``stale_after`` s without a state sample
    means the server is gone. Use as a context manager, or :meth:`connect` / :meth:`close`.
    """

    def __init__(
        self,
        endpoint: str | Sequence[str],
        name: str | None = None,
        *,
        client_name: str = "armctl-client",
        timeout: float = QUICK_TIMEOUT,
        stale_after: float = 2.0,
        config_file: str | None = None,
    ) -> None:
        self.endpoints = endpoints_of(endpoint)
        self.name = name
        self.client_name = client_name
        self.timeout = timeout
        self.stale_after = stale_after
        self.config_file = config_file
        self.info: ServedArmInfo | None = None
        self.keys = keys.ArmKeys(name) if name is not None else None
        self._session: Any = None
        self._entities: list[Any] = []
        self._state: ArmState | None = None
        self._state_event = threading.Event()
        self._new_state = threading.Condition()
        self._lost: str | None = None
        self._lease: str | None = None
        self._heartbeat: threading.Thread | None = None
        self._heartbeat_stop = threading.Event()
        self._pending_error: RemoteError | None = None
        self._outstanding = 0
        self._lock = threading.Lock()

    # ------------------------------------------------------------------------------------- connection

    def connect(self) -> ArmClient:
        """Find the served arm, read its description, start watching its state. Closes again on any failure."""
        where = ", ".join(self.endpoints)
        self._session = session = open_session(
            zenoh_config(connect=self.endpoints, config_file=self.config_file), where
        )
        try:
            self.name = self._find(session, where)
            self.keys = keys.ArmKeys(self.name)
            self._entities.append(session.liveliness().declare_subscriber(self.keys.alive, callback(self._on_alive)))
            self.info = info_from_status(self._request("status", b"", lease=False))
            self._entities.append(session.declare_subscriber(self.info.joint_states_key, callback(self._on_state)))
            self._heartbeat_pub = session.declare_publisher(self.keys.heartbeat)
            if not self._state_event.wait(self.timeout):
                raise ServerLost(f"the arm served as {self.name!r} publishes no joint state")
        except BaseException:
            self.close()
            raise
        return self

    def _find(self, session: Any, where: str) -> str:
        """The served arm's name: ``self.name`` if served there, else the only one served there."""
        deadline = time.monotonic() + self.timeout
        names: list[str] = []
        while time.monotonic() < deadline and (not names or (self.name is not None and self.name not in names)):
            names = served_names(session, 0.5)
        if self.name is not None:
            if self.name not in names:
                found = f" (served there: {', '.join(names)})" if names else ""
                raise RemoteError(f"no arm is served as {self.name!r} at {where}{found}", kind="not_found")
            return self.name
        if not names:
            raise RemoteError(
                f"no arm is served at {where} (nothing answered within {self.timeout:g} s)", kind="not_found"
            )
        if len(names) > 1:
            raise RemoteError(
                f"{len(names)} arms are served at {where} ({', '.join(names)}): name one", kind="not_found"
            )
        return names[0]

    def close(self) -> None:
        """Release the lease (if held) and close the session. Idempotent."""
        if self._session is None:
            return
        if self._lease is not None and self._lost is None:
            try:
                self.release()
            except RemoteError:
                pass
        self._stop_heartbeat()
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except Exception:
                pass
        self._entities.clear()
        self._session.close()
        self._session = None

    def __enter__(self) -> ArmClient:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _on_alive(self, sample: Any) -> None:
        if sample.kind == zenoh_module().SampleKind.DELETE:
            self._lost = f"the server of {self.name!r} went away"

    def _on_state(self, sample: Any) -> None:
        try:
            message = decode_joint_state(sample.payload.to_bytes())
        except RemoteError:
            return
        info = self.info
        if info is None:
            return
        index = {n: i for i, n in enumerate(message.names)}
        if not all(j in index for j in info.joints):
            return
        q = message.position[[index[j] for j in info.joints]]
        gripper = float(message.position[index[info.gripper]]) if info.gripper in index else None
        with self._new_state:
            self._state = ArmState(q, gripper, message.stamp_ns, time.monotonic())
            self._new_state.notify_all()
        self._state_event.set()

    def check(self) -> None:
        """ServerLost if the server is gone; the RemoteError of a refused streamed target, if one came back."""
        if self._session is None:
            raise RemoteError("the client is not connected", kind="not_connected")
        if self._lost is not None:
            raise ServerLost(self._lost)
        state = self._state
        if state is not None and time.monotonic() - state.received_at > self.stale_after:
            self._lost = f"no state from the arm served as {self.name!r} for {self.stale_after:g} s"
            raise ServerLost(self._lost)
        with self._lock:
            error, self._pending_error = self._pending_error, None
        if error is not None:
            raise error

    # ------------------------------------------------------------------------------------------ state

    def state(self) -> ArmState:
        """The latest measured state (checks the server is alive)."""
        self.check()
        assert self._state is not None
        return self._state

    def next_state(self, after: ArmState | None) -> ArmState:
        """The first state sample newer than ``after`` (None: the latest), waiting for it as a servo read waits
        for its answer; ServerLost if none comes within ``stale_after`` s."""
        deadline = time.monotonic() + self.stale_after
        with self._new_state:
            while after is not None and self._state is after:
                self.check()
                if not self._new_state.wait(min(0.05, max(0.0, deadline - time.monotonic()))):
                    if time.monotonic() >= deadline:
                        self._lost = f"no state from the arm served as {self.name!r} for {self.stale_after:g} s"
                        raise ServerLost(self._lost)
        return self.state()

    def status(self) -> dict[str, Any]:
        return self._request("status", b"", lease=False)

    # ------------------------------------------------------------------------------------------ lease

    @property
    def commanding(self) -> bool:
        return self._lease is not None

    def acquire(self) -> None:
        """Take the lease (RemoteError kind ``lease`` if another client commands) and start heartbeats."""
        reply = self._request("lease", json.dumps({"op": "acquire", "client": self.client_name}).encode(), lease=False)
        self._lease = str(reply["lease"])
        deadman = float(reply.get("deadman_s", 0.2))
        self._heartbeat_stop.clear()
        self._heartbeat = threading.Thread(
            target=self._beat, args=(self._lease, deadman / 4.0), name="armctl-heartbeat", daemon=True
        )
        self._heartbeat.start()

    def release(self) -> None:
        """Give the lease up (the arm holds where it is)."""
        self._stop_heartbeat()
        token, self._lease = self._lease, None
        if token is not None:
            self._request("lease", b'{"op": "release"}', lease=False, token=token)

    def _beat(self, token: str, period: float) -> None:
        while not self._heartbeat_stop.wait(period):
            try:
                self._heartbeat_pub.put(token)
            except Exception:
                return

    def _stop_heartbeat(self) -> None:
        self._heartbeat_stop.set()
        if self._heartbeat is not None and self._heartbeat is not threading.current_thread():
            self._heartbeat.join(1.0)
        self._heartbeat = None

    # --------------------------------------------------------------------------------------- commands

    def jog(
        self,
        to: ArrayLike | None = None,
        rpy: ArrayLike | None = None,
        *,
        relative: ArrayLike | None = None,
        relative_rpy: ArrayLike | None = None,
        frame: str = "base",
        named: str | None = None,
        path: str = "line",
        duration: float | None = None,
    ) -> dict[str, Any]:
        """Move the tool to ``to`` (3,) m [with ``rpy`` (3,) rad], by ``relative`` (3,) m / ``relative_rpy``
        (3,) rad in ``frame``, or to a ``named`` pose; planned and checked by the server. Returns the done reply
        (measured ``q``, ``xyz``, ``rpy``, ``pos_err_m``, ``rot_err_rad``)."""
        body: dict[str, Any] = {"path": path, "duration": duration}
        if to is not None:
            body["to"] = np.asarray(to, dtype=float).tolist()
            body["rpy"] = None if rpy is None else np.asarray(rpy, dtype=float).tolist()
        if relative is not None or relative_rpy is not None:
            body["relative"] = {
                "xyz": np.zeros(3).tolist() if relative is None else np.asarray(relative, dtype=float).tolist(),
                "rpy": np.zeros(3).tolist() if relative_rpy is None else np.asarray(relative_rpy, dtype=float).tolist(),
                "frame": frame,
            }
        if named is not None:
            body["named"] = named
        return self._request("jog", json.dumps(body).encode(), timeout=MOTION_TIMEOUT)

    def send_trajectory(self, trajectory: Trajectory, *, cdr: bool = False) -> dict[str, Any]:
        """Replay ``trajectory`` (the arm's joint order; times from its first sample) on the served arm: the
        server checks it whole, approaches its first sample slowly, then streams it. ``cdr``: send it as a ROS
        ``trajectory_msgs/msg/JointTrajectory`` instead of JSON."""
        info = self._info()
        names = list(info.joints)
        positions = trajectory.q
        if trajectory.gripper is not None and info.gripper is not None:
            names.append(info.gripper)
            positions = np.column_stack([positions, trajectory.gripper])
        t = trajectory.t - trajectory.t[0]
        if cdr:
            payload, encoding = encode_joint_trajectory(names, t, positions), "application/cdr"
        else:
            body = {"joint_names": names, "t": t.tolist(), "positions": positions.tolist()}
            payload, encoding = json.dumps(body).encode(), "application/json"
        return self._request("trajectory", payload, encoding=encoding, timeout=MOTION_TIMEOUT)

    def stream(self, q: ArrayLike, gripper: float | None = None, *, t: float, wait: bool = True) -> None:
        """Send one streamed target ``q`` (n,) rad stamped ``t`` s (your clock; increasing). ``wait``: block for
        the server's answer (raises if refused); else return at once — a refusal is raised by the next call."""
        body = {"t": float(t), "q": np.asarray(q, dtype=float).tolist(), "gripper": gripper}
        payload = json.dumps(body, allow_nan=False).encode()
        if wait:
            self._request("stream", payload)
            return
        self.check()
        assert self.keys is not None
        with self._lock:
            if self._outstanding > 64:  # the server stopped answering streamed targets
                raise ServerLost(f"the arm served as {self.name!r} stopped answering streamed targets")
            self._outstanding += 1
        zenoh = zenoh_module()
        self._session.get(
            zenoh.Selector(self.keys.command("stream"), {"lease": self._lease or ""}),
            callback(self._on_stream_reply, self._on_stream_done),
            payload=payload,
            encoding="application/json",
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=self.timeout,
        )

    def _on_stream_reply(self, reply: Any) -> None:
        body = decode_reply(reply)
        if body.get("status") != "accepted":
            with self._lock:
                if self._pending_error is None:
                    self._pending_error = RemoteError(
                        str(body.get("reason", "refused")), kind=str(body.get("kind", "remote"))
                    )

    def _on_stream_done(self) -> None:
        with self._lock:
            self._outstanding -= 1

    def end_stream(self) -> None:
        """The streamed targets are over (the arm holds the last)."""
        self._request("stream", json.dumps({"end": True, "t": 0.0}).encode())

    def gripper(self, target: float | str) -> dict[str, Any]:
        """Move the gripper to ``target`` rad, or "open"/"close"."""
        return self._request("gripper", json.dumps({"target": target}).encode(), timeout=MOTION_TIMEOUT)

    def torque(self, on: bool) -> dict[str, Any]:
        """Torque on (hold and track) or off (limp, for hand-guiding)."""
        return self._request("torque", json.dumps({"on": bool(on)}).encode(), timeout=MOTION_TIMEOUT)

    def stop(self) -> dict[str, Any]:
        """Stop whatever moves (any client may): the arm brakes within its limits and holds."""
        return self._request("stop", b"", lease=False, timeout=MOTION_TIMEOUT)

    # -------------------------------------------------------------------------------------- plumbing

    def _info(self) -> ServedArmInfo:
        if self.info is None:
            raise RemoteError("the client is not connected", kind="not_connected")
        return self.info

    def _request(
        self,
        verb: str,
        payload: bytes,
        *,
        encoding: str = "application/json",
        lease: bool = True,
        token: str | None = None,
        timeout: float | None = None,
    ) -> dict[str, Any]:
        """Send one request and wait for its final reply, watching the server's liveness meanwhile."""
        if self._session is None:
            raise RemoteError("the client is not connected", kind="not_connected")
        if self._lost is not None:
            raise ServerLost(self._lost)
        zenoh = zenoh_module()
        if self.keys is None:
            raise RemoteError("the client is not connected", kind="not_connected")
        key = self.keys.command(verb)
        token = token if token is not None else (self._lease if lease else None)
        selector = zenoh.Selector(key, {"lease": token}) if token else key
        replies: queue.Queue[Any] = queue.Queue()
        self._session.get(
            selector,
            callback(replies.put, lambda: replies.put(_END)),
            payload=payload,
            encoding=encoding,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=timeout or self.timeout,
        )
        final: dict[str, Any] | None = None
        while True:
            try:
                item = replies.get(timeout=0.05)
            except queue.Empty:
                if self._state is not None:
                    self.check()
                elif self._lost is not None:
                    raise ServerLost(self._lost) from None
                continue
            if item is _END:
                break
            body = decode_reply(item)
            if body.get("status") == "accepted" and verb != "stream":
                continue  # a motion started; its final reply follows
            final = body
        if final is None:
            if self._lost is not None or verb == "status":
                raise ServerLost(self._lost or f"no arm served as {self.name!r} answers")
            raise ServerLost(
                f"no reply from the arm served as {self.name!r} to the {verb} request (gone, or access control "
                "denies the request)"
            )
        status = final.get("status")
        if status in ("done", "accepted"):
            return final
        reason = str(final.get("reason", status))
        kind = str(final.get("kind", status))
        if status == "stopped":
            raise RemoteError(f"the {verb} was stopped: {reason}", kind="stopped")
        raise RemoteError(reason, kind=kind)
