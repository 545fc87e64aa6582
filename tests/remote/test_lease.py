"""The command lease and its dead-man, on a clock the test moves by hand."""

from __future__ import annotations

import pytest

from armctl.errors import RemoteError
from armctl.remote.lease import DEFAULT_DEADMAN, Lease


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _kind(call) -> tuple[str, str]:
    with pytest.raises(RemoteError) as caught:
        call()
    return caught.value.kind, str(caught.value)


def test_default_deadman_is_200_ms() -> None:
    assert DEFAULT_DEADMAN == 0.2 and Lease().deadman == 0.2


def test_one_commanding_client_at_a_time() -> None:
    clock = Clock()
    lease = Lease(0.2, clock)
    token = lease.acquire("alice")
    kind, message = _kind(lambda: lease.acquire("bob"))
    assert kind == "lease" and "alice" in message
    lease.check(token)  # the holder may command
    kind, message = _kind(lambda: lease.check("not-the-token"))
    assert kind == "lease" and "alice" in message
    assert _kind(lambda: lease.check(None))[0] == "lease"
    assert lease.state().holder == "alice"
    assert lease.release(token) and lease.state().holder is None
    assert not lease.release(token)
    assert lease.acquire("bob") != token


def test_heartbeats_keep_the_lease_and_silence_ends_it() -> None:
    clock = Clock()
    lease = Lease(0.2, clock)
    token = lease.acquire("alice")
    for _ in range(20):  # 2 s of heartbeats every 0.1 s
        clock.now += 0.1
        assert lease.touch(token)
        assert lease.expire_if_silent() is None
    clock.now += 0.19
    assert lease.expire_if_silent() is None
    clock.now += 0.02  # 0.21 s silent
    assert not lease.touch(token)  # too late: a heartbeat cannot revive it
    assert lease.expire_if_silent() == "alice"
    assert lease.expire_if_silent() is None
    kind, message = _kind(lambda: lease.check(token))
    assert kind == "lease" and "expired" in message
    other = lease.acquire("bob")  # free again
    lease.check(other)


def test_a_silent_holder_cannot_block_others() -> None:
    clock = Clock()
    lease = Lease(0.2, clock)
    lease.acquire("alice")
    clock.now += 0.3  # not yet expired by the control loop, but silent past the dead-man
    assert lease.acquire("bob")


def test_foreign_tokens_do_not_touch() -> None:
    clock = Clock()
    lease = Lease(0.2, clock)
    token = lease.acquire("alice")
    clock.now += 0.15
    assert not lease.touch("forged")
    clock.now += 0.1
    assert lease.expire_if_silent() == "alice"
    assert token  # (the real token was never refreshed by the forged one)


def test_bad_deadman() -> None:
    with pytest.raises(ValueError):
        Lease(0.0)
