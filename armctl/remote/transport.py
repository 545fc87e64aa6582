"""Zenoh sessions for served arms and their clients: configuration, and opening with one clear error.

Sessions are peers with multicast scouting off: nothing is discovered, or announced, beyond the endpoints
given (``tcp/HOST:PORT``, ``tls/HOST:PORT``, ...). A Zenoh configuration file (JSON5; e.g. one that turns on
TLS and access control) may be given as the base; the endpoints given here are set over it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from armctl.errors import BackendError, MissingDependencyError, UsageError

__all__ = ["DEFAULT_ENDPOINT", "callback", "open_session", "zenoh_config", "zenoh_message", "zenoh_module"]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7448"  # one port above Zenoh's (and rmw_zenohd's) 7447


def zenoh_module() -> Any:
    """The ``zenoh`` module (MissingDependencyError without the 'remote' extra)."""
    try:
        import zenoh
    except ImportError:  # pragma: no cover - the remote extra brings it
        raise MissingDependencyError(
            "serving an arm needs eclipse-zenoh (the 'remote' extra is not installed)"
        ) from None
    return zenoh


def callback(function: Callable[[Any], Any], drop: Callable[[], Any] | None = None) -> Any:
    """A Zenoh callback handler run on Zenoh's own thread. (The default runs each handler in a Python thread
    of its own, which keeps the interpreter from exiting while a session is left open.) Callbacks here are
    short and never block."""
    zenoh = zenoh_module()
    try:
        return zenoh.handlers.Callback(function, drop, indirect=False)
    except TypeError:  # pragma: no cover - a Zenoh without the (unstable) indirect switch
        return zenoh.handlers.Callback(function, drop)


def zenoh_message(exc: BaseException) -> str:
    """A Zenoh error as one readable line (without the Rust source locations it carries)."""
    text = re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(exc)).replace("[", "").replace("]", "")
    return " ".join(text.split()).strip(" .") or type(exc).__name__


def zenoh_config(
    *,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    config_file: str | Path | None = None,
) -> Any:
    """A ``zenoh.Config``: peer mode, multicast scouting off, these endpoints (over ``config_file`` if given)."""
    zenoh = zenoh_module()
    try:
        config = zenoh.Config.from_file(str(config_file)) if config_file is not None else zenoh.Config()
    except zenoh.ZError as exc:
        raise UsageError(f"{config_file}: not a usable Zenoh configuration: {zenoh_message(exc)}") from None
    for endpoint in (*listen, *connect):
        if "/" not in endpoint or endpoint.split("/", 1)[1] == "":
            raise UsageError(f"{endpoint!r} is not a Zenoh endpoint (expected e.g. tcp/127.0.0.1:7448)")
    try:
        if config_file is None:
            config.insert_json5("mode", json.dumps("peer"))
        config.insert_json5("scouting/multicast/enabled", "false")
        if listen:
            config.insert_json5("listen/endpoints", json.dumps(list(listen)))
        if connect:
            config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    except zenoh.ZError as exc:
        raise UsageError(f"bad Zenoh setting: {zenoh_message(exc)}") from None
    return config


def open_session(config: Any, what: str) -> Any:
    """Open a Zenoh session; BackendError naming ``what`` (e.g. the endpoint) if it cannot be."""
    zenoh = zenoh_module()
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise BackendError(f"cannot open a Zenoh session on {what}: {zenoh_message(exc)}") from None
