"""A prismatic joint's servo: ticks ↔ m through its lead (mm of travel per servo revolution), by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from armctl.dynamixel.servo_map import ServoMap
from tests.helpers import load


def test_the_rail_servo_counts_4096_ticks_per_40_mm() -> None:
    rail = load("linear_rail")  # lead 40 mm, XM430-W210 (4096 ticks/rev), zero tick 0, extended position
    smap = ServoMap.from_arm(rail)
    c = smap.channel(1)
    assert c.lead == pytest.approx(0.04)
    # by hand: 0.5 m / 0.04 m per turn = 12.5 turns = 51 200 ticks; 1 m = 25 turns = 102 400 ticks
    assert c.to_tick(0.5) == 51_200 and c.to_tick(1.0) == 102_400 and c.to_tick(0.0) == 0
    assert c.to_tick_unrounded(0.00001) == pytest.approx(1.024)  # 10 µm = 1.024 ticks
    assert c.to_rad(4096) == pytest.approx(0.04)  # one turn: one lead (m, despite the method's name)
    assert c.tick_range == (0, 102_400)  # extended position: no clip to one turn
    assert smap.range_problems() == []
    ids, ticks = smap.goal_ticks(np.array([0.25]))
    assert ids == (1,) and ticks.tolist() == [25_600]
    q, grip = smap.positions([25_600])
    assert grip is None and q.tolist() == [0.25]


def test_direction_and_zero_tick_apply_to_the_shaft_angle(tmp_path) -> None:
    from armctl import load_arm
    from tests.helpers import config

    text = Path(config("linear_rail")).read_text()
    text = text.replace("zero_tick = 0", "zero_tick = 1000\ndirection = -1").replace("lead_mm = 40.0", "lead_mm = 8.0")
    path = tmp_path / "rail.toml"
    path.write_text(text)
    c = ServoMap.from_arm(load_arm(path)).channel(1)
    # by hand: 0.1 m / 0.008 m = 12.5 turns = 51 200 ticks, counted down from 1000
    assert c.to_tick(0.1) == 1000 - 51_200
    assert c.to_rad(1000 - 51_200) == pytest.approx(0.1, abs=1e-15)
    assert c.tick_range == (1000 - 512_000, 1000)  # 1 m = 125 turns = 512 000 ticks, the low tick first


def test_a_position_mode_rail_reports_its_range_in_mm(tmp_path) -> None:
    from armctl import load_arm
    from tests.helpers import config

    text = Path(config("linear_rail")).read_text().replace('operating_mode = "extended_position"\n', "")
    path = tmp_path / "rail.toml"
    path.write_text(text)
    (problem,) = ServoMap.from_arm(load_arm(path)).range_problems()
    assert "limits [0.00 mm, 1000.00 mm]" in problem and "ticks 0 ~ 102400" in problem
