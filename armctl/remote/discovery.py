"""Finding served arms: their liveliness tokens (``armctl/served/<name>``) and status replies.

:func:`list_served_arms` is what ``armctl scan --remote`` lists. The helpers here are shared with the client.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from armctl.remote import keys
from armctl.remote.transport import open_session, zenoh_config, zenoh_module

__all__ = ["ServedArmInfo", "decode_reply", "endpoints_of", "info_from_status", "list_served_arms", "served_names"]


@dataclass(frozen=True)
class ServedArmInfo:
    """One served arm as its status reply describes it."""

    name: str
    arm: str
    joints: tuple[str, ...]
    gripper: str | None
    backend: str
    rate_hz: float
    commanded_by: str | None
    joint_states_key: str


def endpoints_of(endpoint: str | Sequence[str]) -> tuple[str, ...]:
    """One endpoint or several, as a tuple."""
    return (endpoint,) if isinstance(endpoint, str) else tuple(endpoint)


def served_names(session: Any, timeout: float) -> list[str]:
    """The names of the arms whose liveliness tokens the session sees (sorted)."""
    names = []
    for reply in session.liveliness().get(f"{keys.SERVED_PREFIX}/*", timeout=timeout):
        if reply.ok is not None:
            names.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    return sorted(set(names))


def info_from_status(status: dict[str, Any]) -> ServedArmInfo:
    """A status reply as a :class:`ServedArmInfo`."""
    return ServedArmInfo(
        name=str(status["name"]),
        arm=str(status["arm"]),
        joints=tuple(status["joints"]),
        gripper=status.get("gripper"),
        backend=str(status.get("backend", "?")),
        rate_hz=float(status.get("rate_hz", 0.0)),
        commanded_by=status.get("commanded_by"),
        joint_states_key=str(status["joint_states_key"]),
    )


def list_served_arms(
    endpoint: str | Sequence[str], *, timeout: float = 5.0, config_file: str | None = None
) -> list[ServedArmInfo]:
    """The arms served at (or reachable through) ``endpoint``, found by their liveliness tokens."""
    session = open_session(zenoh_config(connect=endpoints_of(endpoint), config_file=config_file), str(endpoint))
    try:
        deadline = time.monotonic() + timeout
        names: list[str] = []
        while not names and time.monotonic() < deadline:  # the link may take a moment to come up
            names = served_names(session, min(0.5, timeout))
        found = []
        for name in names:
            replies = _collect(session, keys.ArmKeys(name).command("status"), b"", None, timeout)
            if replies and replies[-1].get("status") == "done":
                found.append(info_from_status(replies[-1]))
        return found
    finally:
        session.close()


def decode_reply(reply: Any) -> dict[str, Any]:
    """A reply's JSON object (a ``failed`` body if it is not one)."""
    sample = reply.ok if reply.ok is not None else reply.err
    try:
        body = json.loads(sample.payload.to_bytes())
    except ValueError:
        return {"status": "failed", "kind": "bad_reply", "reason": "the server sent a reply that is not JSON"}
    return body if isinstance(body, dict) else {"status": "failed", "kind": "bad_reply", "reason": "not an object"}


def _collect(session: Any, key: str, payload: bytes, encoding: str | None, timeout: float) -> list[dict[str, Any]]:
    """Every reply to one query, in order (blocking until it is finalised or ``timeout`` s)."""
    zenoh = zenoh_module()
    return [
        decode_reply(r)
        for r in session.get(
            key, payload=payload, encoding=encoding, consolidation=zenoh.ConsolidationMode.NONE, timeout=timeout
        )
    ]
