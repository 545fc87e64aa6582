"""The timing benchmark runs and reports sane keys (tiny sizes; speed and ratios live in ``armctl bench``)."""

from __future__ import annotations

import json
import math

from armctl.bench.timing import benchmark_timing, format_timing
from armctl.motion.line_path import DEVIATION_LIMIT
from tests.helpers import load


def test_timing_benchmark_runs_and_reports_every_section() -> None:
    report = benchmark_timing(load("open_manipulator_x"), n_moves=2, seed=1, recording="twin")
    json.dumps(report)  # JSON-serialisable, as `armctl bench --json` prints it
    assert report["arm"] == "open_manipulator_x" and report["moves"] == 2
    for kind in ("joint_move", "line_move"):
        moves = report[kind]
        assert moves["moves"] == 2
        assert 1.0 <= moves["ratio_median"] <= moves["ratio_worst"] < 10.0  # today's planner is never faster
        assert moves["optimal_median_s"] > 0
    lines = report["line_move"]
    assert lines["optimal_gate_limited"] == 0 and lines["optimal_tick_usage_max"] <= 1.0 + 1e-6
    assert lines["max_line_error_mm"] < DEVIATION_LIMIT * 1000  # the line planner's own stated bound (m → mm)
    assert report["recording"]["source"] == "twin" and report["recording"]["samples"] > 10
    edits = {e["edit"]: e for e in report["edits"]}
    assert set(edits) == {"none (the recording)", "warp 20 mm", "warp 0.1 um", "grid deform"}
    for edit in edits.values():
        if "error" not in edit:
            assert 1.0 <= edit["local_factor"] <= edit["uniform_factor"] * 1.01 + 1e-9
            assert edit["local_gate_passes"] and math.isfinite(edit["local_max_deviation_deg"])
    text = format_timing([report])
    assert "open_manipulator_x" in text and "warp 20 mm" in text


def test_joint_moves_through_the_table_are_refused_and_counted_not_fatal() -> None:
    """``armctl bench --timing`` (60 moves, seed 0) met a random joint line through the OM-X's table and died on
    the planner's refusal: such a move is counted and another drawn."""
    import numpy as np

    from armctl.bench.timing import _joint_moves

    moves = _joint_moves(load("open_manipulator_x"), np.random.default_rng(0), 60, 0.01)
    assert moves["moves"] == 60 and moves["refused_by_planner"] >= 1
    assert 1.0 <= moves["ratio_median"] <= moves["ratio_worst"]


def test_a_line_the_reference_cannot_time_is_counted_not_fatal(monkeypatch) -> None:
    """``armctl bench --timing`` died on textbook_planar_abc (the 30th line of seed 0, 47 s in): TOPP-RA found a
    planned line's own samples too sharp to time at the control period ("1.035× the limits between 7998
    gridpoints"). Such a move has no reference: it is counted, not fatal (that refusal is injected here)."""
    import numpy as np

    import armctl.motion.timing as timing
    from armctl.bench.timing import _line_moves
    from armctl.errors import PlanningError

    real, calls = timing.time_optimal, []

    def refuses_the_first(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise PlanningError("the path bends too sharply to be timed within the limits at this control period")
        return real(*args, **kwargs)

    monkeypatch.setattr(timing, "time_optimal", refuses_the_first)
    lines = _line_moves(load("open_manipulator_x"), np.random.default_rng(1), 2, 0.01)
    assert lines["moves"] == 2 and lines["optimal_failed"] == 1 and len(calls) == 3
