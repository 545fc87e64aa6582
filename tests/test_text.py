"""``armctl.text``'s joint formats: a prismatic joint's value (m) in mm, a revolute one's (rad) in deg, by hand."""

from __future__ import annotations

import math

import numpy as np

from armctl.text import fmt_joint, fmt_joint_range, joint_scale, joint_unit, joints_json


def test_a_slide_is_shown_in_mm_and_a_revolute_joint_in_degrees() -> None:
    assert fmt_joint(0.25, True) == "250.00 mm"
    assert fmt_joint(0.25, False) == "14.32 deg"  # 0.25 · 180 / π = 14.3239…
    assert fmt_joint(0.04, True, ".1f", "/s") == "40.0 mm/s"
    assert fmt_joint(math.radians(200.0), False, ".0f", "/s²") == "200 deg/s²"
    assert fmt_joint(np.float64(-0.0125), np.bool_(True), "g") == "-12.5 mm"
    assert fmt_joint_range(0.0, 1.0, True, ".1f") == "[0.0, 1000.0] mm"
    assert fmt_joint_range(-math.pi / 2, math.pi / 2, False, "g") == "[-90, 90] deg"
    assert (joint_unit(True), joint_unit(False)) == ("mm", "deg")
    assert joint_scale(True) == 1000.0 and joint_scale(False) == math.degrees(1.0)


def test_joints_json_keeps_q_deg_for_revolute_arms_and_gives_si_with_units_otherwise() -> None:
    q = [0.1, -0.2]
    assert joints_json(q, [False, False]) == {"q_deg": [math.degrees(0.1), math.degrees(-0.2)]}
    assert joints_json(q, [True, False]) == {"q": [0.1, -0.2], "q_units": ["m", "rad"]}
    assert joints_json(q, np.array([True, False]), "goal_q", units=False) == {"goal_q": [0.1, -0.2]}
    assert joints_json(q, [False, False], "goal_q", units=False) == {
        "goal_q_deg": [math.degrees(0.1), math.degrees(-0.2)]
    }
