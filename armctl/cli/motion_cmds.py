"""``armctl jog``, ``record``, ``replay``, ``gripper``: the user's jobs, on the twin (default) or on servos; each
motion's measured joints (and gripper) can be kept with ``--record FILE``.

Every motion goes through :class:`armctl.motion.controller.Controller` and so through the safety gate. Human output is
in degrees and millimetres; ``--json`` prints one object. ``--backend sim`` runs a fresh twin inside the
command, starting at the home pose; for one simulated arm that persists across commands, run
``armctl sim-bus CONFIG`` and point the commands at its port with ``--backend dynamixel --port``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np
from numpy.typing import NDArray

from armctl.cli.common import add_config_argument, arm_from, print_json
from armctl.cli.numbers import ANGLE, DISPLACEMENT, JOG_DURATION, PLAYBACK_SPEED, POSITION, RECORD_DURATION
from armctl.cli.session import ProgressBar, add_force_flag, add_motion_options, describe_pose, motion_session, pose_json
from armctl.cli.stop_signals import stop_signal_received
from armctl.errors import Interrupted, UsageError
from armctl.model.arm import Arm
from armctl.motion.planning import LinePlan
from armctl.motion.trajectory import Trajectory
from armctl.text import fmt_joint

if TYPE_CHECKING:
    from armctl.motion.controller import Controller
    from armctl.motion.servo_inverse import ServoResponse

# a jog has reached its goal when the measured tool is this close (m, rad)
REACHED_POSITION, REACHED_ROTATION = 1e-3, math.radians(0.5)
FINE_RATE = 100.0  # Hz: the default rate; a line that plans at it but not at a lower --rate is too coarsely sampled
REPLAY_END_TOLERANCE = math.radians(0.5)  # rad: a replay succeeded if every joint ended this close to the last sample


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("jog", help="move the tool to a Cartesian goal (absolute or relative)")
    add_config_argument(p)
    p.add_argument(
        "--to",
        nargs=3,
        type=POSITION,
        metavar=("X", "Y", "Z"),
        help=f"absolute goal position: m, or with a unit (300mm, 30cm, 0.3m); {POSITION.describe()}",
    )
    p.add_argument(
        "--rpy",
        nargs=3,
        type=ANGLE,
        metavar=("R", "P", "Y"),
        help=f"absolute goal orientation, {ANGLE.describe()} (omit: orientation free)",
    )
    p.add_argument(
        "--pitch",
        type=ANGLE,
        metavar="DEG",
        help="absolute tool pitch, deg, with --to (arms with a planar wrist: the yaw follows the position)",
    )
    for axis in "xyz":
        p.add_argument(
            f"--d{axis}",
            type=DISPLACEMENT,
            default=0.0,
            metavar="LEN",
            help=f"relative move along {axis}: m, or with a unit (20mm, 2cm, 0.02m); {DISPLACEMENT.describe()}",
        )
    for angle in ("roll", "pitch", "yaw"):
        p.add_argument(
            f"--d{angle}", type=ANGLE, default=0.0, metavar="DEG", help=f"relative {angle}, {ANGLE.describe()}"
        )
    p.add_argument(
        "--frame",
        choices=("base", "tool"),
        default="base",
        help="axes of a relative move: the base's or the tool's (default base)",
    )
    p.add_argument(
        "--path",
        choices=("line", "joint"),
        default="line",
        help="line: straight Cartesian line (default); joint: smooth joint-space move",
    )
    p.add_argument(
        "--duration",
        type=JOG_DURATION,
        metavar="S",
        help=f"move duration, {JOG_DURATION.describe()}, no shorter than the limits allow (default: the shortest)",
    )
    add_motion_options(p)
    p.set_defaults(run=run_jog)

    p = commands.add_parser("record", help="record the arm's joint positions to a trajectory file")
    add_config_argument(p)
    p.add_argument("--out", required=True, metavar="FILE", help="trajectory file to write (CSV)")
    p.add_argument(
        "--duration",
        type=RECORD_DURATION,
        metavar="S",
        help=f"seconds to record, {RECORD_DURATION.describe()} (default: until Ctrl-C)",
    )
    p.add_argument(
        "--torque",
        choices=("off", "on"),
        default="off",
        help="off (default): limp, to guide the arm by hand; on: hold position",
    )
    add_force_flag(p, "--out")
    add_motion_options(p, record=False)
    p.set_defaults(run=run_record)

    p = commands.add_parser("replay", help="replay a trajectory file (approaching its first sample slowly)")
    add_config_argument(p)
    p.add_argument("file", metavar="FILE", help="trajectory file (CSV) recorded for this arm")
    p.add_argument(
        "--retime", action="store_true", help="slow a file that is too fast for the limits instead of refusing it"
    )
    p.add_argument(
        "--allow-gaps", action="store_true", help="accept samples more than 10 s apart (the arm holds between them)"
    )
    add_motion_options(p, speed=PLAYBACK_SPEED, speed_help="play K times as fast as recorded")
    p.set_defaults(run=run_replay)

    p = commands.add_parser("gripper", help="open or close the gripper, or set its servo angle")
    add_config_argument(p)
    p.add_argument("position", metavar="open|close|DEG", help="'open', 'close', or a servo angle in degrees")
    add_motion_options(p)
    p.set_defaults(run=run_gripper)


# ----------------------------------------------------------------------------------------------- jog


def _jog_goal(
    args: argparse.Namespace, arm: Arm, current: NDArray[np.float64], q: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[str]]:
    """The goal pose (4, 4), task mask and notes (what the arm cannot follow) of a jog, from the flags and the
    measured tool pose."""
    from armctl.motion.planning import relative_goal, task_goal

    deltas = (args.dx, args.dy, args.dz, args.droll, args.dpitch, args.dyaw)
    relative = any(v != 0.0 for v in deltas)
    if args.to is None and not relative:
        raise UsageError("give an absolute goal (--to X Y Z [--rpy R P Y]) or a relative one (--dx ... --dyaw)")
    if args.to is not None and relative:
        raise UsageError("--to and relative moves (--dx ... --dyaw) exclude each other")
    if args.to is not None:
        if args.rpy is not None and args.pitch is not None:
            raise UsageError("--rpy and --pitch exclude each other")
        # in the arm's own task: without --rpy/--pitch the orientation is free (a planar wrist keeps its pitch)
        rpy = None if args.rpy is None else np.radians(args.rpy)
        pitch = None if args.pitch is None else math.radians(args.pitch)
        goal, mask, notes = task_goal(arm, args.to, rpy, pitch=pitch, current=current, q=q)
        return goal, mask, notes
    if args.rpy is not None or args.pitch is not None:
        raise UsageError("--rpy and --pitch go with --to; a relative turn is --droll/--dpitch/--dyaw")
    goal, mask = relative_goal(
        arm, current, [args.dx, args.dy, args.dz], np.radians([args.droll, args.dpitch, args.dyaw]), args.frame, q
    )
    return goal, mask, []


def _plan_jog(
    controller: Controller, args: argparse.Namespace, goal: NDArray[np.float64], mask: NDArray[np.float64]
) -> Trajectory:
    """The jog's plan. A plan that fails only because of the flags — a ``--duration`` shorter than the limits
    allow, or a ``--rate`` too coarse to follow a straight line (the planner sees joints jump between samples, as
    at a singularity) — is a UsageError naming the flag, not the planner's singularity message."""
    from armctl.errors import PlanningError
    from armctl.motion.planning import line_move

    def plan(rate: float, duration: float | None) -> Trajectory:
        if args.path == "line" and rate != args.rate:
            q, speed = controller.q, controller.speed
            return line_move(controller.plan_arm, q, goal, dt=1.0 / rate, speed=speed, mask=mask, duration=duration)
        return controller.plan_move(goal, path=args.path, duration=duration, mask=mask)

    try:
        return plan(args.rate, args.duration)
    except PlanningError as failed:
        coarse = args.path == "line" and args.rate < FINE_RATE
        for rate in (args.rate, FINE_RATE) if coarse else (args.rate,):
            if args.duration is None:
                break
            with contextlib.suppress(PlanningError):
                shortest = plan(rate, None).duration
                if shortest > args.duration:
                    raise UsageError(
                        f"--duration {args.duration:g} s is shorter than the {shortest:.2f} s the limits allow"
                    ) from failed
                break
        if coarse:
            with contextlib.suppress(PlanningError):
                plan(FINE_RATE, args.duration)
                raise UsageError(
                    f"--rate {args.rate:g} Hz samples the straight line too coarsely to follow it "
                    f"(it plans at {FINE_RATE:g} Hz)"
                ) from failed
        raise


def run_jog(args: argparse.Namespace) -> int:
    from armctl.kinematics.ik import pose_error

    arm = arm_from(args)
    speed = args.speed
    with motion_session(args, arm, record_to=args.record, controller_speed=speed) as controller:
        # the plan's arm (limits less the margin) judges which goals are in reach
        goal, mask, task_notes = _jog_goal(args, controller.plan_arm, controller.pose(), controller.q)
        # planned in full before anything moves: a PlanningError (exit 1) leaves the arm where it was
        plan = _plan_jog(controller, args, goal, mask)
        with ProgressBar("jog") as bar:
            controller.follow(plan, progress=bar)  # Ctrl-C: the arm brakes and holds, Interrupted (exit 130)
        q = controller.q
        e = pose_error(goal, arm.fk(q)) * (mask > 0)
        pos_err, rot_err = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
    success = pos_err <= REACHED_POSITION and rot_err <= REACHED_ROTATION
    notes = task_notes + (plan.notes() if isinstance(plan, LinePlan) else [])
    if args.json:
        print_json(
            {
                **pose_json(arm, q),
                "pos_err_m": pos_err,
                "rot_err_deg": math.degrees(rot_err),
                "success": success,
                "ok": success,
                "duration_s": plan.duration,
                "line_deviation_mm": plan.deviation * 1000 if isinstance(plan, LinePlan) else None,
                "notes": notes,
            }
        )
    else:
        for note in notes:
            print(f"note: {note}")
        print(describe_pose(arm, q))
        print(f"error: {pos_err * 1000:.2f} mm, {math.degrees(rot_err):.2f} deg after {plan.duration:.2f} s")
    if not success:
        print(
            f"armctl jog: the arm stopped {pos_err * 1000:.1f} mm / {math.degrees(rot_err):.1f} deg from the goal",
            file=sys.stderr,
        )
        return 1
    return 0


# -------------------------------------------------------------------------------------- record, replay


class RecordingStatus:
    """While a recording without a duration runs: a line on stderr (a terminal only), refreshed every
    ``period`` s from a background thread, with the time elapsed and the samples written so far."""

    def __init__(self, count: Callable[[], int], dt: float, period: float = 0.25, stream: TextIO | None = None) -> None:
        self.count, self.dt, self.period = count, dt, period
        self.stream = stream if stream is not None else sys.stderr
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="record-status", daemon=True)
        self._drawn = False

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            n = self.count()
            self.stream.write(f"\rrecording: {n * self.dt:7.1f} s, {n} samples (Ctrl-C ends it)")
            self.stream.flush()
            self._drawn = True

    def __enter__(self) -> RecordingStatus:
        if self.stream.isatty():
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()


def run_record(args: argparse.Namespace) -> int:
    from armctl.motion.trajectory_file import count_samples

    arm = arm_from(args)
    out = Path(args.out)
    with motion_session(args, arm, record_to=str(out)) as controller:
        controller.set_torque(args.torque == "on")
        recorder = controller.recorder
        assert recorder is not None
        start = recorder.count
        if args.duration is None:  # until Ctrl-C, its normal end: show what is being recorded meanwhile
            with RecordingStatus(lambda: recorder.count - start, controller.dt):
                controller.record(None)  # returns on Ctrl-C, every sample written
        else:
            with ProgressBar("record") as bar:
                controller.record(args.duration, progress=bar)  # returns on Ctrl-C, every sample written
        dt = controller.dt
    # count what the file holds: a Ctrl-C can land between a row reaching the file and any counter
    count = count_samples(out)
    stopped_early = args.duration is not None and count * dt < args.duration - 1e-9
    if args.json:
        print_json({"file": str(out), "samples": count, "duration_s": count * dt, "interrupted": stopped_early})
    else:
        early = f", stopped before {args.duration:g} s" if stopped_early else ""
        print(f"recorded {count} samples ({count * dt:.2f} s) to {out}{early}")
    if stop_signal_received():  # SIGTERM/SIGHUP: the file is complete too, but that is no normal end
        raise Interrupted(message="stopped by a signal")
    return 0  # Ctrl-C ends a recording: the file is complete either way


def run_replay(args: argparse.Namespace) -> int:
    from armctl.motion.conditioning import condition
    from armctl.motion.controller import APPROACH_SPEED
    from armctl.motion.trajectory_file import MAX_GAP, read_trajectory

    arm = arm_from(args)
    speed = args.speed
    # the whole file is validated before anything connects
    raw = read_trajectory(args.file, arm, max_gap=None if args.allow_gaps else MAX_GAP)
    dt = 1.0 / args.rate
    conditioned = condition(arm, raw, speed=speed, retime=args.retime, dt=dt, source=args.file)
    trajectory = conditioned.trajectory
    if conditioned.changed and not args.json:
        print(f"{args.file}: {conditioned.summary()}")
    with motion_session(args, arm, record_to=args.record, inputs=(args.file,)) as controller:
        try:
            approach = _approach(arm, controller.q, trajectory, APPROACH_SPEED * controller.speed, controller.dt)
            with ProgressBar("approach") as bar:  # slowly to the first sample, from wherever the arm is
                controller.follow(approach, progress=bar)
            with ProgressBar("replay") as bar:
                lead = gripper_lead(arm)
                report = controller.replay(trajectory, speed=speed, source=args.file, progress=bar, gripper_lead=lead)
        except Interrupted as stop:  # the partial report on stdout; the one-line "interrupted" is main()'s
            ticks = stop.report.ticks if stop.report is not None else 0
            if args.json:
                print_json(
                    {
                        **pose_json(arm, controller.q),
                        "samples": len(trajectory),
                        "ticks": ticks,
                        "success": False,
                        "ok": False,
                    }
                )
            else:
                print(f"interrupted after {ticks} ticks of {args.file}; the arm is holding position")
                print(describe_pose(arm, controller.q))
            raise
        q = controller.q
    # the arm, not the stream, says whether the replay happened: a jammed or stopped joint ends elsewhere
    miss = np.abs(q - trajectory.q[-1])
    # the tolerance is an angle; a prismatic joint's is as many mm (1 mm counts as 1 deg, Arm.per_radian)
    success = bool((miss / arm.per_radian).max() <= REPLAY_END_TOLERANCE)
    if args.json:
        print_json(
            {
                **pose_json(arm, q),
                "samples": len(trajectory),
                "ticks": report.ticks,
                "success": success,
                "ok": success,
                # an arm with a prismatic joint: the error per joint in SI, in the units q_units names
                **(
                    {"end_error": miss.tolist()}
                    if arm.has_prismatic
                    else {"end_error_deg": math.degrees(float(miss.max()))}
                ),
                "conditioned": conditioned.summary(),
            }
        )
    else:
        print(f"replayed {len(trajectory)} samples ({trajectory.duration / speed:.2f} s) from {args.file}")
        print(describe_pose(arm, q))
    if not success:
        j = int(np.argmax(miss / arm.per_radian))
        slides, tolerance = arm.prismatic[j], REPLAY_END_TOLERANCE * arm.per_radian[j]
        print(
            f"armctl replay: the arm did not follow: {arm.joint_names[j]} ended {fmt_joint(miss[j], slides, '.1f')} "
            f"from the last sample (tolerance {fmt_joint(tolerance, slides, '.1f')})",
            file=sys.stderr,
        )
        return 1
    return 0


def gripper_lead(arm: Arm) -> ServoResponse | None:
    """The gripper servo's nominal drive (:func:`armctl.dynamics.drives.gripper_drive`: its P, D and I gains,
    back-EMF, friction, rotor and finger inertia) as replay inverts it; None for an arm without a gripper."""
    if arm.gripper is None:
        return None
    from armctl.dynamics.drives import GRIPPER_INERTIA, gripper_drive
    from armctl.motion.servo_inverse import ServoResponse

    d = gripper_drive(arm)
    return ServoResponse(gripper_lag(arm), (d.armature + GRIPPER_INERTIA) / d.kp, d.ki / d.kp, d.imax)


def gripper_lag(arm: Arm) -> float:
    """How far (s) the gripper servo trails a target moving at constant speed: a PID position loop without
    feed-forward (armctl writes none to the gripper) lags a ramp by (kv + damping + friction) / kp of its
    nominal drive (:func:`armctl.dynamics.drives.gripper_drive`; the twin's and sim-bus's gripper: 78 ms on
    the OM-X, 68 ms on the wx250s; measured on the twin: ~70 ms). 0 for an arm without a gripper."""
    if arm.gripper is None:
        return 0.0
    from armctl.dynamics.drives import gripper_drive

    d = gripper_drive(arm)
    return (d.kv + d.damping + d.friction) / d.kp if d.kp > 0 else 0.0


def _approach(arm: Arm, q: NDArray[np.float64], trajectory: Trajectory, speed: float, dt: float) -> Trajectory:
    """A gentle (minimum-jerk quintic) joint move from ``q`` (n,) rad to the first sample of ``trajectory`` at
    ``speed`` × the limits, sampled every ``dt`` s: a slow approach whose stop, if interrupted, is soft."""
    from armctl.motion.planning import MIN_DURATION, quintic, start_within_limits

    q0 = start_within_limits(arm, q)
    d = np.abs(trajectory.q[0] - q0)
    v, a = arm.max_velocity * speed, arm.max_acceleration * speed * speed
    T = max(MIN_DURATION, float(np.max(15.0 / 8.0 * d / v)), float(np.max(np.sqrt(10.0 / math.sqrt(3.0) * d / a))))
    t = np.arange(int(math.ceil(T / dt - 1e-9)) + 1, dtype=np.float64) * dt
    g = None if trajectory.gripper is None else np.full(len(t), float(trajectory.gripper[0]))
    return Trajectory(t, q0 + quintic(t / t[-1])[:, None] * (trajectory.q[0] - q0), g)


def run_gripper(args: argparse.Namespace) -> int:
    arm = arm_from(args)
    if arm.gripper is None:
        raise UsageError(f"{arm.name} has no gripper ([gripper] in {args.config})")
    g = arm.gripper
    word = args.position.lower()
    if word in ("open", "close", "closed"):
        target = g.open if word == "open" else g.closed
    else:
        try:
            target = math.radians(float(args.position))
        except ValueError:
            raise UsageError(
                f"gripper position must be open, close or an angle in degrees, got {args.position!r}"
            ) from None
        if not g.lower - 1e-9 <= target <= g.upper + 1e-9:
            raise UsageError(
                f"gripper angle {args.position} deg is outside [{math.degrees(g.lower):.1f}, "
                f"{math.degrees(g.upper):.1f}] deg"
            )
    speed = args.speed
    with motion_session(args, arm, record_to=args.record, controller_speed=speed) as controller:
        measured = controller.move_gripper(target)
    reached = controller.gripper_reached(measured, target)
    at = "unknown" if measured is None else f"{math.degrees(measured):.1f} deg"
    if args.json:
        print_json(
            {
                "gripper_deg": None if measured is None else math.degrees(measured),
                "target_deg": math.degrees(target),
                "success": reached,
            }
        )
    else:
        print(f"gripper at {at} (target {math.degrees(target):.1f} deg)")
    if not reached:
        print(
            f"armctl gripper: the gripper ended at {at}, not at its target {math.degrees(target):.1f} deg",
            file=sys.stderr,
        )
        return 1
    return 0
