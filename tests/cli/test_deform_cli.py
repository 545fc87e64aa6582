"""``armctl warp`` / ``armctl deform`` / ``armctl plot --compare``: the installed CLI in a subprocess, the deformation
file format, and the end-to-end proof on the twin (warp a recorded or planned path, replay it, measure the tool)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import armctl
from armctl import cli
from armctl.cli import build_parser
from armctl.deform import HierarchicalFFD, Lattice, MovingLattice, deform_poses
from armctl.edit.deformation_file import GridFile, LatticeFile, load_deformation, parse_deformation
from armctl.errors import ConfigError
from armctl.motion import planning
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import read_trajectory, write_trajectory
from tests.helpers import DATA, assert_clean_error, config, load
from tests.helpers import run_armctl as run

START = {"wx250s": [20, -10, 15, 10, 20, 5], "open_manipulator_x": [10, -10, 10, 20]}
LINE = {"wx250s": [-0.05, 0.12, -0.04], "open_manipulator_x": [-0.04, 0.10, -0.03]}


def planned(name: str, path: Path, speed: float = 0.5) -> tuple[armctl.Arm, Trajectory]:
    """A straight-line move planned by armctl.motion.planning and written to ``path`` (100 Hz)."""
    arm = load(name)
    q0 = np.clip(arm.home + np.radians(START[name]), arm.lower, arm.upper)
    goal = arm.fk(q0)
    goal[:3, 3] += LINE[name]
    plan = planning.line_move(arm, q0, goal, dt=0.01, speed=speed)
    write_trajectory(path, arm, plan, rate_hz=100)
    return arm, read_trajectory(path, arm)


def lattice_toml(
    origin: np.ndarray,
    size: np.ndarray,
    divisions: tuple[int, int, int] = (2, 2, 2),
    moves: dict[tuple[int, int, int], np.ndarray] | None = None,
    s: list[float] | None = None,
) -> str:
    """A [lattice] file: an axis-aligned box from ``origin`` of edge lengths ``size`` (m)."""
    S = s if s is not None else [float(size[0]), 0.0, 0.0]
    text = (
        f"[lattice]\norigin = {list(map(float, origin))}\ns = {S}\nt = [0.0, {float(size[1])}, 0.0]\n"
        f"u = [0.0, 0.0, {float(size[2])}]\ndivisions = {list(divisions)}\n"
    )
    for index, by in (moves or {}).items():
        text += f"[[lattice.move]]\nindex = {list(index)}\nby = {list(map(float, by))}\n"
    return text


def box_around(points: np.ndarray, margin: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
    return lo, hi - lo


# ------------------------------------------------------------------------------------------- happy paths


def test_warp_writes_a_trajectory_whose_json_matches_its_fk(tmp_path: Path) -> None:
    src, out = tmp_path / "a.csv", tmp_path / "w.csv"
    arm, traj = planned("wx250s", src)
    i = len(traj) // 2
    result = run(
        "warp",
        config("wx250s"),
        str(src),
        "--sample",
        str(i),
        "--by",
        "0",
        "10",
        "15",
        "--neighbours",
        "30",
        "--retime",
        "-o",
        str(out),
        "--json",
    )
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    warped = read_trajectory(out, arm)
    assert len(warped) == data["samples"] and data["file"] == str(out)
    assert data["max_change_sample"] == i == data["sample"]
    assert data["max_change_m"] == pytest.approx(math.hypot(0.010, 0.015), abs=1e-6)
    # re-timed where too fast, so the samples moved in time: the warped sample i is at the reported time
    at = arm.fk(warped.sample(data["max_change_t_s"])[0])[:3, 3]
    assert np.linalg.norm(at - arm.fk(traj.q[i])[:3, 3]) == pytest.approx(data["max_change_m"], abs=5e-4)
    assert data["max_residual_m"] < 1e-6 and data["max_rotation_residual_deg"] < 1e-4
    assert data["retime_factor"] >= 1.0 and data["duration_s"] == pytest.approx(warped.duration, abs=1e-5)
    # the ends are more than 30 samples from the dragged one: they stay, and no warning says otherwise
    assert len(traj) > 2 * 30 + 2 and data["moved_ends"] == [] and "warning" not in result.stderr
    # --at picks the nearest sample: the same edit
    again = run(
        "warp",
        config("wx250s"),
        str(src),
        "--at",
        str(traj.t[i] + 0.004),
        "--by",
        "0",
        "10",
        "15",
        "--neighbours",
        "30",
        "--retime",
        "-o",
        str(tmp_path / "w2.csv"),
        "--json",
    )
    assert json.loads(again.stdout)["sample"] == i


def test_deform_with_a_lattice_file_moves_the_path_inside_it(tmp_path: Path) -> None:
    src, out, lat = tmp_path / "a.csv", tmp_path / "d.csv", tmp_path / "lift.toml"
    arm, traj = planned("open_manipulator_x", src)
    before = arm.fk(traj.q)[:, :3, 3]
    origin, size = box_around(before)
    lat.write_text(lattice_toml(origin, size, moves={(1, 1, 1): np.array([0.0, 0.0, 0.02])}))
    result = run("deform", config("open_manipulator_x"), str(src), "--lattice", str(lat), "-o", str(out), "--retime")
    assert result.returncode == 0, result.stderr
    assert "largest change:" in result.stdout and f"wrote {len(traj)} samples" in result.stdout
    assert "position only" in result.stdout  # a 4-joint arm: orientation is not imposed
    after = arm.fk(read_trajectory(out, arm).q)[:, :3, 3]
    expected = (
        Lattice(origin, (size[0], 0, 0), (0, size[1], 0), (0, 0, size[2]), (2, 2, 2))
        .moved((1, 1, 1), (0.0, 0.0, 0.02))
        .apply(before)
    )
    assert np.abs(after - expected).max() < 1e-6
    reported = float(result.stdout.split("largest change: ")[1].split(" mm")[0])
    assert reported == pytest.approx(np.linalg.norm(after - before, axis=1).max() * 1000, abs=0.01)
    assert reported > 2.0  # the path crosses the box's centre, where the lifted point's weight is (1/2)³ of 20 mm


def test_the_example_grid_on_a_jog_path_says_its_ends_move_and_its_plane_is_a_line(tmp_path: Path) -> None:
    # a jog's path: 50 mm straight along x from the home pose, at rest at both ends
    src, out = tmp_path / "j.csv", tmp_path / "d.csv"
    arm = load("vx300s")
    goal = arm.fk(arm.home)
    goal[0, 3] += 0.05
    write_trajectory(src, arm, planning.line_move(arm, arm.home, goal, dt=0.01, speed=0.5), rate_hz=100)
    traj = read_trajectory(src, arm)
    args = ("deform", config("vx300s"), str(src), "--lattice", str(DATA / "grid_example.toml"), "--retime")
    result = run(*args, "-o", str(out), "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    # hand: the grid spans the path's length L plus the 2 cm margin each side (s along it, 0..1) and ±2 cm across
    # it (the path at t = 1/2); the corners' bilinear map moves a point by 1 cm·(s, t, 0), the centre vertex's
    # tent by 5 mm·min(2s, 2 − 2s)·1 in z: the first end (s0 = m/(L+2m)) by 1 cm·(s0, 1/2, s0)
    x = arm.fk(traj.q)[:, 0, 3]
    L, m = float(x.max() - x.min()), 0.02
    s0, s1 = m / (L + 2 * m), (L + m) / (L + 2 * m)
    first, last = data["moved_ends"]
    assert (first["end"], first["sample"], last["end"], last["sample"]) == ("first", 0, "last", len(traj) - 1)
    assert first["moved_m"] == pytest.approx(0.01 * math.sqrt(2 * s0**2 + 0.25), abs=1e-6)
    assert last["moved_m"] == pytest.approx(0.01 * math.sqrt(s1**2 + 0.25 + (1 - s1) ** 2), abs=1e-6)
    # the joint named is the one that changes most between the files' end samples, by that much
    edited = read_trajectory(out, arm)
    for end, i in ((first, 0), (last, -1)):
        dq = np.degrees(edited.q[i] - traj.q[i])
        j = int(np.argmax(np.abs(dq)))
        assert end["joint"] == arm.joints[j].name and end["joint_change_deg"] == pytest.approx(dq[j], abs=0.01)
    (plane,) = data["assumed_planes"]
    assert plane["step"] == "grid_example.toml" and plane["shape"] == "line"
    assert plane["length_m"] == pytest.approx(L, abs=1e-6) and plane["width_m"] < 1e-3
    # the words: one line for the plane, one for the ends, on stderr; the re-timing line says where it slowed
    text = run(*args, "-o", str(tmp_path / "d2.csv"))
    assert text.returncode == 0, text.stderr
    warnings = [line for line in text.stderr.splitlines() if line.startswith("armctl deform: warning: ")]
    assert len(warnings) == 2 == len(text.stderr.splitlines())
    assert f"nearly a line ({L * 1000:.1f} mm long" in warnings[0] and "normal (" in warnings[0]
    assert f"first sample's tool point by {first['moved_m'] * 1000:.2f} mm ({first['joint']} " in warnings[1]
    assert f"last sample's tool point by {last['moved_m'] * 1000:.2f} mm" in warnings[1]
    assert warnings[1].endswith("replay will first approach the moved start")
    if data["retime_factor"] > 1.0:
        assert "× at " in text.stdout.split("re-timed to keep within the joint limits: ")[1].splitlines()[0]


def test_a_warp_of_the_last_sample_says_the_path_ends_elsewhere(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src, out = tmp_path / "a.csv", tmp_path / "w.csv"
    arm, traj = planned("open_manipulator_x", src)
    last = str(len(traj) - 1)
    code = cli.main(
        ["warp", config("open_manipulator_x"), str(src), "--sample", last, "--by", "0", "0", "3", "-o", str(out)]
    )
    assert code == 0
    (line,) = capsys.readouterr().err.splitlines()
    edited = read_trajectory(out, arm)
    dq = np.degrees(edited.q[-1] - traj.q[-1])
    j = int(np.argmax(np.abs(dq)))
    assert line == (
        f"armctl warp: warning: the edit moves the last sample's tool point by 3.00 mm ({arm.joints[j].name} "
        f"{dq[j]:+.2f} deg): the path now ends elsewhere"
    )


def test_a_prismatic_joint_s_change_is_said_in_mm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the rail's carriage slides along world x: dragging the first sample 3 mm along x moves it 3 mm (hand)
    src, out = tmp_path / "rail.csv", tmp_path / "w.csv"
    arm = load("linear_rail")
    s = 0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, 201))
    write_trajectory(src, arm, Trajectory(np.linspace(0.0, 2.0, 201), (0.5 + 0.02 * s)[:, None]), rate_hz=100)
    args = ["warp", config("linear_rail"), str(src), "--sample", "0", "--by", "3", "0", "0", "--neighbours", "40"]
    assert cli.main([*args, "--retime", "-o", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    (end,) = json.loads(captured.out)["moved_ends"]
    assert (end["end"], end["joint"]) == ("first", "carriage")
    assert end["moved_m"] == pytest.approx(0.003, abs=1e-7) and end["joint_change_mm"] == pytest.approx(3.0, abs=1e-4)
    assert captured.err.strip() == (
        "armctl warp: warning: the edit moves the first sample's tool point by 3.00 mm (carriage +3.00 mm): "
        "replay will first approach the moved start"
    )


def test_taper_and_twist_of_no_effect_give_the_path_back(tmp_path: Path) -> None:
    src, out = tmp_path / "a.csv", tmp_path / "d.csv"
    arm, traj = planned("wx250s", src)
    result = run("deform", config("wx250s"), str(src), "--taper", "1", "--twist", "0", "-o", str(out), "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["steps"] == ["taper 1", "twist 0 deg/m"] and data["max_change_m"] < 1e-8
    assert np.abs(read_trajectory(out, arm).q - traj.q).max() < 1e-6


def test_deformation_steps_keep_their_command_line_order() -> None:
    args = build_parser().parse_args(
        [
            "deform",
            "C",
            "T",
            "--lattice",
            "a.toml",
            "--taper",
            "2",
            "--twist",
            "30",
            "--lattice",
            "b.toml",
            "-o",
            "out.csv",
        ]
    )
    assert args.steps == [("lattice", "a.toml"), ("taper", 2.0), ("twist", 30.0), ("lattice", "b.toml")]


# ------------------------------------------------------------------------------------------------ errors


def test_an_unreachable_warp_exits_1_and_writes_nothing(tmp_path: Path) -> None:
    src, out, existing = tmp_path / "a.csv", tmp_path / "w.csv", tmp_path / "old.csv"
    _, traj = planned("wx250s", src)
    result = run(
        "warp", config("wx250s"), str(src), "--sample", "80", "--by", "800", "0", "0", "--retime", "-o", str(out)
    )
    assert_clean_error(
        result, 1, "cannot follow the edited path", f"of {len(traj)} samples", "not reachable", "mm", "more"
    )
    assert not out.exists()
    existing.write_text("keep me\n")
    result = run("warp", config("wx250s"), str(src), "--sample", "80", "--by", "800", "0", "0", "-o", str(existing))
    assert result.returncode == 1
    assert existing.read_text() == "keep me\n"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary file left


@pytest.mark.parametrize("kind", ["coplanar", "zero_divisions"])
def test_a_bad_lattice_file_exits_2_naming_file_and_key(tmp_path: Path, kind: str) -> None:
    src, lat = tmp_path / "a.csv", tmp_path / f"{kind}.toml"
    planned("wx250s", src)
    origin, size = np.array([0.1, -0.1, 0.05]), np.array([0.2, 0.2, 0.2])
    if kind == "coplanar":  # s in the plane of t and u
        lat.write_text(lattice_toml(origin, size, s=[0.0, 0.1, 0.1]))
        words = (lat.name, "lattice.s", "coplanar")
    else:
        lat.write_text(lattice_toml(origin, size, divisions=(2, 0, 2)))
        words = (lat.name, "lattice.divisions[1]", "≥ 1")
    result = run("deform", config("wx250s"), str(src), "--lattice", str(lat), "-o", str(tmp_path / "o.csv"))
    assert_clean_error(result, 2, *words)
    assert not (tmp_path / "o.csv").exists()


def test_a_bad_trajectory_file_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,nope\n0,1\n")
    for command in (
        ["warp", config("wx250s"), str(bad), "--sample", "0", "--by", "0", "0", "1"],
        ["deform", config("wx250s"), str(bad), "--taper", "0.9"],
    ):
        result = run(*command, "-o", str(tmp_path / "o.csv"))
        assert_clean_error(result, 2, "bad.csv")
    assert not (tmp_path / "o.csv").exists()
    src = tmp_path / "a.csv"
    planned("wx250s", src)
    assert_clean_error(
        run(
            "warp",
            config("wx250s"),
            str(src),
            "--sample",
            "100000",
            "--by",
            "0",
            "0",
            "1",
            "-o",
            str(tmp_path / "o.csv"),
        ),
        2,
        "--sample",
    )


def test_plot_draws_the_original_the_warped_path_and_the_lattice(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib", reason="the plot extra (matplotlib) is not installed")
    src, out, lat, png = tmp_path / "a.csv", tmp_path / "d.csv", tmp_path / "lift.toml", tmp_path / "cmp.png"
    arm, traj = planned("open_manipulator_x", src)
    origin, size = box_around(arm.fk(traj.q)[:, :3, 3])
    lat.write_text(lattice_toml(origin, size, moves={(1, 1, 1): np.array([0.0, 0.0, 0.02])}))
    assert (
        run(
            "deform", config("open_manipulator_x"), str(src), "--lattice", str(lat), "--retime", "-o", str(out)
        ).returncode
        == 0
    )
    result = run(
        "plot",
        config("open_manipulator_x"),
        str(src),
        "--compare",
        str(out),
        "--lattice",
        str(lat),
        "--lattice",
        str(DATA / "grid_example.toml"),
        "-o",
        str(png),
    )
    assert result.returncode == 0, result.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


# ------------------------------------------------------------------------------------------- file format


def test_the_example_lattice_file_builds_the_hierarchy_and_its_motion() -> None:
    spec = load_deformation(DATA / "lattice_example.toml")
    assert isinstance(spec, LatticeFile)
    rest = Lattice((0.10, -0.10, 0.05), (0.2, 0, 0), (0, 0.2, 0), (0, 0, 0.2), (2, 2, 2))
    parent = rest.moved((1, 1, 1), (0.0, 0.0, 0.02))
    child = rest.cell((0, 1, 1), (2, 2, 2))
    child = child.moved((1, 1, 1), np.array([0.15, 0.05, 0.19]) - child.control_points[1, 1, 1])
    assert np.allclose(spec.lattice.control_points, parent.control_points)
    assert len(spec.children) == 1 and np.allclose(spec.children[0].control_points, child.control_points)
    assert spec.velocity == pytest.approx([0.0, 0.01, 0.0])
    rng = np.random.default_rng(3)
    P = rest.origin + rng.uniform(0, 0.2, (40, 3))
    assert np.allclose(spec.static.apply(P), HierarchicalFFD(parent, (child,)).apply(P), atol=1e-15)
    # as an edit: sample n sees the lattice carried 1 cm/s × (t_n − t_0) along y
    poses = np.tile(np.eye(4), (40, 1, 1))
    poses[:, :3, 3] = P
    times = 5.0 + np.linspace(0.0, 3.0, 40)
    moved = spec(poses, times, "keep")[:, :3, 3]
    offsets = np.outer(times - 5.0, [0.0, 0.01, 0.0])
    hierarchy = HierarchicalFFD(parent, (child,))
    expected = np.stack(
        [hierarchy.apply((p - o)[None])[0] + o if rest.inside((p - o)[None])[0] else p for p, o in zip(P, offsets)]
    )
    assert np.allclose(moved, expected, atol=1e-12)
    # without children a moving lattice is armctl.deform's MovingLattice.translating
    single = parse_deformation(
        {
            "lattice": {
                "origin": [0.1, -0.1, 0.05],
                "s": [0.2, 0, 0],
                "t": [0, 0.2, 0],
                "u": [0, 0, 0.2],
                "divisions": [2, 2, 2],
                "move": [{"index": [1, 1, 1], "by": [0, 0, 0.02]}],
                "motion": {"velocity": [0.0, 0.01, 0.0]},
            }
        }
    )
    assert isinstance(single.deformation, MovingLattice)
    direct = deform_poses(
        poses, MovingLattice.translating(parent, lambda t: np.array([0.0, 0.01, 0.0]) * t), "rotate", times=times - 5.0
    )
    assert np.allclose(single(poses, times, "rotate"), direct, atol=1e-12)


def test_the_example_grid_file_is_laid_around_the_path() -> None:
    spec = load_deformation(DATA / "grid_example.toml")
    assert isinstance(spec, GridFile)
    P = np.column_stack([np.linspace(0.15, 0.25, 31), np.linspace(-0.05, 0.05, 31) ** 2, np.full(31, 0.1)])
    grid = spec.grid(P)
    rest = grid.rest_vertices()
    assert rest[0, 0] == pytest.approx([0.15 - 0.02, -0.02, 0.1])  # bounding rectangle + margin, z = 0.1 plane
    assert grid.vertices[2, 2] - rest[2, 2] == pytest.approx([0.01, 0.01, 0.0])
    assert grid.vertices[1, 1] - rest[1, 1] == pytest.approx([0.005, 0.005, 0.005])  # corners' blend + its lift
    nets = spec.control_nets(P)
    assert len(nets) == 1 and nets[0].moved.shape == (3, 3, 1, 3)


LATTICE = {"origin": [0.1, -0.1, 0.05], "s": [0.2, 0, 0], "t": [0, 0.2, 0], "u": [0, 0, 0.2], "divisions": [2, 2, 2]}


@pytest.mark.parametrize(
    "change, key, words",
    [
        ({"origin": None}, "lattice.origin", "missing required key"),
        ({"s": [0.2, 0]}, "lattice.s", "3 numbers"),
        ({"t": [0, "a", 0]}, "lattice.t[1]", "number"),
        ({"divisions": [2, 2.5, 2]}, "lattice.divisions[1]", "integer"),
        ({"divisions": [2, 2, 0]}, "lattice.divisions[2]", "≥ 1"),
        ({"u": [0.2, 0, 0]}, "lattice.s, lattice.t, lattice.u", "coplanar"),
        ({"colour": "red"}, "lattice.colour", "unknown key"),
        ({"move": [{"index": [3, 0, 0], "by": [0, 0, 0.01]}]}, "lattice.move[0].index", "out of range"),
        ({"move": [{"index": [1, 1, 1]}]}, "lattice.move[0]", "exactly one of by"),
        ({"move": [{"index": [1, 1, 1], "by": [0, 0, 0.01], "to": [0, 0, 0]}]}, "lattice.move[0]", "exactly one"),
        (
            {"move": [{"index": [1, 1, 1], "by": [0, 0, 0.01]}, {"index": [1, 1, 1], "to": [0, 0, 0]}]},
            "lattice.move[1].index",
            "already moved by lattice.move[0]",
        ),
        ({"move": {"index": [1, 1, 1]}}, "lattice.move", "array of tables"),
        ({"child": [{"cell": [2, 0, 0]}]}, "lattice.child[0].cell", "out of range"),
        (
            {"child": [{"cell": [0, 0, 0], "move": [{"index": [2, 0, 0], "by": [0, 0, 0.01]}]}]},
            "lattice.child[0].move[0].index",
            "out of range",
        ),
        ({"motion": {"velocity": [0, 0.01]}}, "lattice.motion.velocity", "3 numbers"),
        ({"motion": {"speed": 1}}, "lattice.motion.velocity", "missing required key"),
    ],
)
def test_every_bad_lattice_entry_is_named(change: dict, key: str, words: str) -> None:
    table = {k: v for k, v in {**LATTICE, **change}.items() if v is not None}
    with pytest.raises(ConfigError) as caught:
        parse_deformation({"lattice": table}, "bad.toml")
    assert str(caught.value).startswith(f"bad.toml: {key}: ") and words in str(caught.value)


@pytest.mark.parametrize(
    "data, key, words",
    [
        ({}, None, "a [lattice] or a [grid]"),
        ({"latice": {}}, "latice", "unknown key"),
        ({"lattice": LATTICE, "grid": {"divisions": [1, 1]}}, None, "found both"),
        ({"lattice": [LATTICE]}, "lattice", "must be a table"),
        ({"grid": {"divisions": [0, 1]}}, "grid.divisions[0]", "≥ 1"),
        ({"grid": {"divisions": [1, 1], "margin": -0.1}}, "grid.margin", "≥ 0"),
        ({"grid": {"divisions": [1, 1], "corners": [[0, 0, 0]] * 3}}, "grid.corners", "4 points"),
        (
            {"grid": {"divisions": [1, 1], "corners": [[0, 0, 0]] * 4, "corners_by": [[0, 0, 0]] * 4}},
            "grid.corners",
            "not both",
        ),
        (
            {"grid": {"divisions": [1, 1], "move": [{"index": [2, 0], "by": [0, 0, 1]}]}},
            "grid.move[0].index",
            "out of range",
        ),
    ],
)
def test_every_bad_file_entry_is_named(data: dict, key: str | None, words: str) -> None:
    with pytest.raises(ConfigError) as caught:
        parse_deformation(data, "bad.toml")
    assert str(caught.value).startswith(f"bad.toml: {key}: " if key else "bad.toml: ") and words in str(caught.value)


def test_an_unreadable_lattice_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_deformation(tmp_path / "missing.toml")
    (tmp_path / "broken.toml").write_text("[lattice\n")
    with pytest.raises(ConfigError, match="broken.toml: TOML syntax error"):
        load_deformation(tmp_path / "broken.toml")


# ------------------------------------------------------------------------------------- end to end: twin


def _polyline_distance(points: np.ndarray, polyline: np.ndarray, per_segment: int = 50) -> np.ndarray:
    """Distance (M,) m from each point to the polyline (K, 3), sampled ``per_segment`` points per segment."""
    f = np.arange(per_segment) / per_segment
    dense = (polyline[:-1, None] + f[None, :, None] * np.diff(polyline, axis=0)[:, None]).reshape(-1, 3)
    dense = np.vstack([dense, polyline[-1:]])
    return np.array([np.linalg.norm(dense - p, axis=1).min() for p in points])


JOG_GOAL = {"wx250s": ["0.30", "0.10", "0.25"], "open_manipulator_x": ["0.20", "0.08", "0.15"]}


def recorded(name: str, path: Path) -> tuple[armctl.Arm, Trajectory]:
    """A straight-line jog on the twin from its home pose, recorded by ``armctl jog --record``."""
    result = run(
        "jog", config(name), "--to", *JOG_GOAL[name], "--path", "line", "--speed", "0.5", "--record", str(path)
    )
    assert result.returncode == 0, result.stderr
    arm = load(name)
    return arm, read_trajectory(path, arm)


@pytest.mark.parametrize("source", ["recorded", "planned"])
@pytest.mark.parametrize("name", ["wx250s", "open_manipulator_x"])
def test_a_warped_path_replayed_on_the_twin_follows_the_warp(name: str, source: str, tmp_path: Path) -> None:
    src, warped_file, measured_file = tmp_path / "a.csv", tmp_path / "warped.csv", tmp_path / "b.csv"
    arm, traj = (recorded if source == "recorded" else planned)(name, src)
    i = len(traj) // 2
    result = run(
        "warp",
        config(name),
        str(src),
        "--sample",
        str(i),
        "--by",
        "0",
        "0",
        "20",
        "--neighbours",
        "30",
        "--retime",
        "-o",
        str(warped_file),
        "--json",
    )
    assert result.returncode == 0, result.stderr
    warped = read_trajectory(warped_file, arm)
    original_path = arm.fk(traj.q)[:, :3, 3]
    warped_path = arm.fk(warped.q)[:, :3, 3]
    assert np.linalg.norm(warped_path[i] - original_path[i]) >= 0.015  # the warp is really there (20 mm)
    result = run("replay", config(name), str(warped_file), "--record", str(measured_file), "--json")
    assert result.returncode == 0, result.stderr
    ticks = json.loads(result.stdout)["ticks"]  # the replay proper; the rows before it are the approach
    measured = arm.fk(read_trajectory(measured_file, arm).q[-ticks:])[:, :3, 3]
    off_path = _polyline_distance(measured, warped_path)
    print(
        f"{name}, {source}: measured tool within {off_path.max() * 1000:.3f} mm of the warped path "
        f"({len(measured)} ticks, {warped.duration:.2f} s)"
    )
    assert off_path.max() < 1e-3
    # and it went all the way along it: through the warped sample and to the end
    assert np.linalg.norm(measured - warped_path[i], axis=1).min() < 1e-3
    assert np.linalg.norm(measured[-1] - warped_path[-1]) < 1e-3
