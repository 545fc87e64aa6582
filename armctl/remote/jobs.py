"""The motions a served arm runs on its control thread, each through the CLI's own planner and Controller
methods (so through the one gate): jog (a pose, relative, or named), trajectory (replayed: approached slowly,
then streamed), gripper, torque. Each replies ``accepted`` when the motion starts and returns the body of its
``done`` reply; a stop or the dead-man ends it from inside a tick (:mod:`armctl.remote.control`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.kinematics.ik import pose_error
from armctl.motion.planning import joint_move, relative_goal
from armctl.motion.trajectory import Trajectory
from armctl.remote.requests import GripperRequest, JogRequest, TorqueRequest

if TYPE_CHECKING:
    from armctl.remote.control import Job, ServedArm

__all__ = ["RUNNERS", "while_holding"]


def jog(served: ServedArm, job: Job) -> dict[str, Any]:
    """Plan the tool's move (beside the loop, which holds meanwhile), then follow it."""
    request: JogRequest = job.request
    controller, arm = served.controller, served.arm
    q0 = controller.q
    if request.named is not None:
        named = request.named
        goal, mask = arm.fk(named), np.ones(6)

        def plan_it() -> Trajectory:
            return joint_move(
                controller.plan_arm, q0, named, dt=controller.dt, speed=controller.speed, duration=request.duration
            )
    else:
        if request.relative is not None:
            xyz, rpy, frame = request.relative
            goal, mask = relative_goal(arm, arm.fk(q0), xyz, rpy, frame)
        else:
            assert request.goal is not None and request.mask is not None
            goal, mask = request.goal, request.mask

        def plan_it() -> Trajectory:
            return controller.plan_move(goal, path=request.path, duration=request.duration, mask=mask)

    plan = while_holding(served, plan_it)
    job.reply.accepted({"duration_s": plan.duration})
    controller.follow(plan)
    e = pose_error(goal, arm.fk(controller.q)) * (mask > 0)
    return {
        "pos_err_m": float(np.linalg.norm(e[:3])),
        "rot_err_rad": float(np.linalg.norm(e[3:])),
        "duration_s": plan.duration,
    }


def while_holding(served: ServedArm, work: Callable[[], Trajectory]) -> Trajectory:
    """Run ``work`` (planning: IK can take a while) in a helper thread while the arm holds and its state is
    published at the control rate; its result, or its exception raised here."""
    outcome: list[Any] = []

    def run() -> None:
        try:
            outcome.append(work())
        except BaseException as exc:
            outcome.append(exc)

    helper = threading.Thread(target=run, name="armctl-planning", daemon=True)
    helper.start()
    while helper.is_alive():
        served.controller.tick(served.hold)
    if isinstance(outcome[0], BaseException):
        raise outcome[0]
    return outcome[0]


def trajectory(served: ServedArm, job: Job) -> dict[str, Any]:
    """Replay a checked trajectory: approach its first sample at APPROACH_SPEED of the limits, then stream it."""
    plan: Trajectory = job.request
    controller = served.controller
    job.reply.accepted({"duration_s": plan.duration, "samples": len(plan)})
    controller.replay(plan, source="trajectory request")
    return {"end_error_rad": float(np.max(np.abs(controller.q - plan.q[-1])))}


def gripper(served: ServedArm, job: Job) -> dict[str, Any]:
    """Move the gripper to its target (the joints hold), as ``armctl gripper`` does."""
    request: GripperRequest = job.request
    controller, g = served.controller, served.arm.gripper
    assert g is not None
    now = controller.backend.read_gripper()
    duration = abs(request.target - (request.target if now is None else now)) / g.max_velocity + 0.5
    job.reply.accepted({"duration_s": duration})
    hold = controller.q if controller.gate.last is None else controller.gate.last
    for _ in range(int(duration / controller.dt) + 1):
        controller.tick(hold, gripper=request.target)
    return {"target": request.target}


def torque(served: ServedArm, job: Job) -> dict[str, Any]:
    """Torque on (hold where the arm is, gate restarted there) or off (limp: the loop only reads)."""
    request: TorqueRequest = job.request
    job.reply.accepted({})
    served.controller.backend.set_torque(request.on)
    served.controller.resync()
    served.limp = not request.on
    served.hold = served.controller.q
    return {"torque": request.on}


RUNNERS: dict[str, Callable[[ServedArm, Job], dict[str, Any]]] = {
    "jog": jog,
    "trajectory": trajectory,
    "gripper": gripper,
    "torque": torque,
}
