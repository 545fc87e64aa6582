"""A leader on an emulated bus (in-process ``VirtualBus``, through the real SDK over its pty) behind the follow
loop, the follower on the twin: a transient loss of replies is retried (the latched leader reconnected) and the
follow goes on; a port that goes away is a lost leader. Nothing timed: the loop runs on the wall clock but only
counts are judged."""

from __future__ import annotations

import numpy as np

import armctl
from armctl.dynamixel.backend import CloseAction, DynamixelBackend
from armctl.dynamixel.virtual_bus import VirtualBus
from armctl.errors import LeaderLost
from armctl.follow.loop import FollowLoop
from armctl.follow.mapping import build_map
from armctl.follow.pair import PairLink, Phase
from tests.helpers import load

DT = 0.01


def run(event: str) -> tuple[PairLink, bool, BaseException | None]:
    """(the pair, whether the leader was connected and fault-free at the end, the LeaderLost raised or None)."""
    lead, fol = load("wx250s"), load("vx300s")
    with VirtualBus.from_arm(lead) as bus:  # limp, torque off: a hand-moved leader at rest
        leader = DynamixelBackend(
            lead, port=bus.port, torque=False, on_close=CloseAction.TORQUE_OFF, watchdog=None, calibration_file=False
        )
        with leader, armctl.make_backend(fol, "sim") as follower:
            link = PairLink("p", leader, follower, build_map(lead, fol), DT, follower_simulated=True)

            def inject(loop: FollowLoop) -> None:
                if loop.report.ticks == 50:
                    if event == "drop":  # every attempt of one Sync Read loses servo 1's reply
                        bus.drop_replies(leader.retries + 1, servo_id=1)
                    else:
                        bus.close_port()

            try:
                FollowLoop([link]).run(2.5, inject)  # the dropped read costs the link's ~0.8 s of retries
            except LeaderLost as exc:
                return link, leader.connected and leader.fault is None, exc
            return link, leader.connected and leader.fault is None, None


def test_a_transient_loss_of_replies_is_retried_and_the_follow_goes_on() -> None:
    link, healthy, error = run("drop")
    assert error is None
    assert link.report.leader_retries == 1  # one read failed after the link's own retries, the next one worked
    assert healthy  # the latched leader was reconnected
    assert link.phase is Phase.STOPPED and link.report.ticks > 60


def test_a_leader_port_that_goes_away_is_a_lost_leader() -> None:
    link, _, error = run("close")
    assert isinstance(error, LeaderLost) and "leader lost" in str(error)
    assert link.report.leader_retries >= 1
    assert link.phase is Phase.STOPPED and not link.gate.moving
    assert np.all(np.isfinite(link.command))
