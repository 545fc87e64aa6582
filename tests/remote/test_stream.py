"""The stream's jitter buffer: interpolation, late arrival (hold, then resume on the same path), bounds."""

from __future__ import annotations

import numpy as np
import pytest

from armctl.errors import RemoteError
from armctl.motion.controller import MAX_CATCH_UP
from armctl.remote.stream import TargetStream

DT = 0.01


def _ramp(t: float) -> np.ndarray:
    return np.array([t, -2.0 * t])


def test_plays_delay_behind_and_interpolates() -> None:
    stream = TargetStream(2, delay=0.03, dt=DT)
    assert stream.next(0.0) is None
    played = []
    for tick in range(0, 15):
        if tick % 2 == 0:  # a sender at 50 Hz, the arm at 100 Hz, the sample arriving as it is sent
            stream.push(tick * DT, _ramp(tick * DT))
        q, g = stream.next(tick * DT)
        if tick == 0:
            continue
        played.append(q[0])
        assert g is None
        assert np.allclose(q, _ramp(q[0]))  # on the path
    # tick k plays sender time k·dt − delay (clamped at the first sample): interpolated between samples
    expected = np.clip(np.arange(1, 15) * DT - 0.03, 0.0, None)
    assert np.allclose(played, expected, atol=1e-9)


def test_late_targets_hold_then_resume_on_the_same_path() -> None:
    stream = TargetStream(2, delay=0.0, dt=DT)
    stream.push(0.0, _ramp(0.0))
    stream.push(0.05, _ramp(0.05))
    now, positions = 0.0, []
    for _ in range(20):  # 0.2 s with only 0.05 s of targets: the rest of the time it holds the last
        now += DT
        positions.append(stream.next(now)[0][0])
    assert positions[-1] == pytest.approx(0.05) and positions.count(positions[-1]) >= 14
    stream.push(0.06, _ramp(0.06))  # the stream comes back: play resumes from 0.05, not from "now"
    now += DT
    q = stream.next(now)[0]
    assert 0.05 < q[0] <= 0.06 + 1e-12
    assert np.allclose(q, _ramp(q[0]))


def test_catches_up_no_faster_than_the_controller_would() -> None:
    stream = TargetStream(1, delay=0.0, dt=DT)
    for k in range(200):  # 2 s of targets arrive at once: play catches up, ramping to at most MAX_CATCH_UP
        stream.push(k * DT, np.array([k * DT]))
    previous, rates = stream.next(0.0)[0][0], []
    for tick in range(1, 150):
        position = stream.next(tick * DT)[0][0]
        rates.append((position - previous) / DT)
        previous = position
    assert max(rates) <= MAX_CATCH_UP + 1e-9
    assert max(rates) > 1.2  # it did play faster
    assert np.all(np.diff(rates) <= 0.01 + 1e-9)  # ramped


def test_gripper_is_interpolated_when_both_ends_have_one() -> None:
    stream = TargetStream(1, delay=0.1, dt=DT)
    stream.push(0.0, np.zeros(1), 0.0)
    stream.next(0.0)
    stream.push(0.1, np.zeros(1), 1.0)
    assert stream.next(0.15)[1] == pytest.approx(0.5)


def test_bounds() -> None:
    stream = TargetStream(2, delay=0.0, dt=DT, capacity=4)
    stream.push(1.0, np.zeros(2))
    for bad_t in (1.0, 0.5, 1.0 + 61.0):
        with pytest.raises(RemoteError, match="after the last"):
            stream.push(bad_t, np.zeros(2))
    with pytest.raises(RemoteError, match="finite"):
        stream.push(2.0, np.array([0.0, np.nan]))
    with pytest.raises(RemoteError):
        stream.push(2.0, np.zeros(3))
    for k in range(3):
        stream.push(2.0 + k, np.zeros(2))
    with pytest.raises(RemoteError) as full:
        stream.push(10.0, np.zeros(2))
    assert full.value.kind == "busy"
    assert len(stream) == 4


def test_end_plays_out_then_holds() -> None:
    stream = TargetStream(1, delay=0.0, dt=DT)
    stream.push(0.0, np.zeros(1))
    stream.push(0.02, np.ones(1))
    stream.end()
    assert not stream.played_out
    with pytest.raises(RemoteError):
        stream.push(0.03, np.ones(1))
    for tick in range(5):
        q = stream.next(tick * DT)[0]
    assert stream.played_out and q[0] == 1.0
