"""The kinematics benchmark on tiny sizes: the report's structure and sanity, never its timings' values.

The success check it relies on is tested against facts that hold whatever the solver does: the configuration a
target came from reaches it; a wrist roll about the tool axis keeps the position but not the orientation; the
same pose a whole turn beyond a limit is not a solution.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

import armctl
from armctl.bench import kinematics as bench
from armctl.kinematics.ik import default_mask
from tests.helpers import config, load

TINY = {"n_targets": 4, "fk_batch": 64, "fk_calls": 16}


def _peer_importable() -> bool:
    try:
        import roboticstoolbox  # noqa: F401
    except Exception:
        return False
    return True


@pytest.fixture(scope="module")
def report_without_peer() -> dict:
    paths = [config("wx250s"), config("open_manipulator_x")]
    return bench.run_kinematics_bench(paths, peer=False, seed=3, **TINY)


def _check_solves(section: dict, n: int) -> None:
    assert section["n"] == n
    assert 0.0 <= section["success_rate"] <= 1.0
    assert 0.0 <= section["flag_rate"] <= 1.0
    assert 0 <= section["claimed_but_failed"] <= n
    for key in ("median_us", "p90_us", "mean_us", "total_s"):
        assert section[key] > 0.0, key
    assert section["p90_us"] >= section["median_us"]
    assert section["mean_iterations"] >= 0.0
    assert section["mean_searches"] >= 1.0


def test_report_structure(report_without_peer: dict) -> None:
    r = report_without_peer
    assert r["schema"] == bench.SCHEMA
    assert r["settings"]["n_targets"] == TINY["n_targets"] and r["settings"]["seed"] == 3
    assert r["peer"]["available"] is False and r["peer"]["reason"]
    assert [a["name"] for a in r["arms"]] == ["wx250s", "open_manipulator_x"]
    wx, omx = r["arms"]
    assert (wx["n_joints"], wx["task"], wx["mask"]) == (6, "pose", [1.0] * 6)
    assert (omx["n_joints"], omx["task"], omx["mask"]) == (4, "position", [1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    for arm in r["arms"]:
        assert arm["peer"] is None
        assert arm["fk"]["single_us"] > 0 and arm["fk"]["batch_per_s"] > 0
        assert arm["fk"]["batch_size"] == TINY["fk_batch"]
        _check_solves(arm["ik"], TINY["n_targets"])
        _check_solves(arm["jog"], TINY["n_targets"])
        batch = arm["ik_batch"]
        assert 0.0 <= batch["success_rate"] <= 1.0 and batch["per_s"] > 0 and batch["total_s"] > 0


def test_report_is_json(report_without_peer: dict) -> None:
    text = json.dumps(report_without_peer, allow_nan=False)
    assert json.loads(text) == report_without_peer


def test_format_report_lists_every_arm_and_row(report_without_peer: dict) -> None:
    text = bench.format_report(report_without_peer)
    assert "peer: none" in text
    for name in ("wx250s", "open_manipulator_x"):
        assert name in text
    for label in (
        "FK single, median",
        "FK batch",
        "IK success",
        "IK median",
        "IK p90",
        "IK mean iterations",
        "IK batch",
        "jog median iterations",
        "jog median",
    ):
        assert label in text
    assert "DHRobot.fkine (µs" not in text  # a peer-only row is left out when there is no peer
    header = next(line for line in text.splitlines() if line.strip().startswith("metric"))
    assert header.split() == ["metric", "armctl"]


def test_peer_section_present_exactly_when_importable() -> None:
    paths = [config("wx250s"), config("textbook_planar_abc")]  # standard and modified DH
    r = bench.run_kinematics_bench(paths, peer=True, **TINY)
    importable = _peer_importable()
    assert r["peer"]["available"] is importable
    text = bench.format_report(r)
    for arm in r["arms"]:
        if not importable:
            assert arm["peer"] is None
            continue
        peer = arm["peer"]
        assert 0.0 <= peer["fk_agreement"] <= bench.PEER_FK_AGREEMENT
        assert peer["fk"]["single_us"] > 0 and peer["fk"]["batch_per_s"] > 0 and peer["fkine_single_us"] > 0
        _check_solves(peer["ik"], TINY["n_targets"])
        _check_solves(peer["jog"], TINY["n_targets"])
        assert all(v > 0 and math.isfinite(v) for v in peer["ratios"].values())
    headers = [line.split() for line in text.splitlines() if line.strip().startswith("metric")]
    assert headers == [["metric", "armctl"] + (["rtb", "ratio"] if importable else [])] * len(paths)
    json.dumps(r, allow_nan=False)


def test_peer_absent_when_not_importable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "roboticstoolbox", None)  # makes `import roboticstoolbox` raise ImportError
    r = bench.run_kinematics_bench([config("planar_2link")], peer=True, **TINY)
    assert r["peer"]["available"] is False and "roboticstoolbox" in r["peer"]["reason"]
    assert r["arms"][0]["peer"] is None
    assert "peer: none" in bench.format_report(r)


def test_peer_fk_mismatch_fails_loudly(monkeypatch: pytest.MonkeyPatch) -> None:
    rtb = pytest.importorskip("roboticstoolbox")
    from spatialmath import SE3

    build = bench.build_peer_robot

    def without_tool(arm: armctl.Arm, module: object):
        robot = build(arm, module)
        robot.tool = SE3()
        return robot

    monkeypatch.setattr(bench, "build_peer_robot", without_tool)
    with pytest.raises(bench.PeerMismatchError, match="wx250s"):
        bench.bench_arm(load("wx250s"), rtb=rtb, **TINY)


def test_verify_solutions_facts() -> None:
    arm = load("wx250s")
    rng = np.random.default_rng(7)
    q = arm.random_q(rng, 50) * 0.9  # clear of the limits, so the wrist roll below stays inside them
    T = arm.fk(q)
    pose, position = default_mask(arm), np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    assert bench.verify_solutions(arm, T, q, pose).all()

    rolled = q.copy()
    rolled[:, 5] += 0.2  # wrist_rotate turns about the axis the tool point lies on
    assert bench.verify_solutions(arm, T, rolled, position).all()
    assert not bench.verify_solutions(arm, T, rolled, pose).any()

    nudged = q + 1e-3
    assert not bench.verify_solutions(arm, T, nudged, position).any()

    turned = q.copy()
    turned[:, 0] += np.where(turned[:, 0] < 0, 2 * np.pi, -2 * np.pi)  # same pose, a whole turn out of limits
    assert np.allclose(arm.fk(turned), T, atol=1e-12)
    assert not bench.verify_solutions(arm, T, turned, pose).any()
