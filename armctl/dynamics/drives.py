"""How the twin drives each joint: a Dynamixel-like position servo expressed as MuJoCo ``pid`` parameters.

A Dynamixel in position mode is a DC motor behind a gearbox, run by a PID on the position error. The twin models
each joint as (SI units, joint side):

* ``kp`` = stall torque / e_sat, where e_sat is the error at which the firmware's default Position P Gain (800,
  i.e. 800/128 PWM units per tick) reaches the PWM limit (885): 0.217 rad for a 4096-tick servo. This is the
  stiffness of a stock servo (≈ 18.9 N·m/rad for an XM430-W350; the identified OP3 model in MuJoCo Menagerie,
  ``robotis_op3/op3.xml``, uses 21.1).
* ``force`` = stall torque (``forcerange``); ``damping`` (actuator, active only with torque on) = stall torque /
  no-load speed, the back-EMF line of a voltage-driven DC motor, so a saturated servo cannot exceed its no-load
  speed.
* ``armature`` = reflected rotor inertia, 0.045 kg·m² for the XM430-W350 (Menagerie OP3 identification) and
  scaled with the back-EMF constant for other models (both go as gear ratio²). ``friction`` (joint damping, also
  with torque off) = gearbox viscous loss, 0.1 N·m·s/rad for the XM430 (ROBOTIS' own ``robotis_omx/omx.xml``).
* ``ki``: integral action (the firmware's Position I Gain, 0 by default on a real servo) for what the model's
  gravity compensation (:mod:`armctl.twin.mjcf`) leaves, with anti-windup ``imax``; ``kv``: velocity feedback (Position
  D Gain) topping the damping up to ``DAMPING_RATIO`` at the joint's worst-case inertia.

Joints with two servos (a shadow servo) get twice the torque, stiffness, damping and armature. Arms without
servos (the textbook chains) get the :data:`~armctl.model.servos.DEFAULT_SERVO` behind a gearbox of ratio G ≥ 1,
chosen so the joint holds twice its worst-case gravity torque and reaches a small-signal bandwidth of
:data:`BANDWIDTH` rad/s with its worst-case inertia: torque × G, speed ÷ G, stiffness, damping and armature × G².
The load bounds and inertias come from the arm's bodies (:mod:`armctl.dynamics.bodies`).

A prismatic joint's servo turns a lead screw or belt (``lead`` m per revolution): a transmission of ratio
r = 2π / lead rad per m, so it is the same servo behind a "gearbox" of ratio r (force = r × torque N, stiffness,
damping and armature × r², speed ÷ r), loaded by the mass it carries (kg) and at most that weight (N) along its
axis. A servo-less prismatic joint gets a ratio chosen as for a servo-less revolute one, in those linear terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from armctl.dynamics.bodies import GRAVITY, LINK_DENSITY, axis_inertia, bodies, gripper_mass, load_bounds, servo_mass
from armctl.model.servos import DEFAULT_SERVO, ServoModel

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = ["Drive", "GRIPPER_INERTIA", "drives", "gripper_drive"]

P_GAIN_DEFAULT, PWM_LIMIT = 800, 885  # Dynamixel X firmware defaults (Position P Gain, PWM Limit)
ARMATURE_REF, FRICTION_REF = 0.045, 0.1  # XM430-W350: kg·m², N·m·s/rad (see module docstring)
DAMPING_RATIO = 0.8  # target small-signal damping ratio at the worst-case inertia
INTEGRAL_TIME = 0.25  # s: ki = kp / INTEGRAL_TIME
BANDWIDTH = 12.0  # rad/s: small-signal natural frequency a gearbox should reach (servo-less arms)
SPEED_MARGIN = 1.0  # ... while its no-load speed stays at least this many times the joint's max_velocity
HOLD_MARGIN, IMAX_FLOOR = 1.25, 0.05  # integral authority: 1.25 × gravity bound + 5 % of the force range


@dataclass(frozen=True)
class Drive:
    """One joint's actuator in the twin (joint side, SI).

    kp N·m/rad, kv N·m·s/rad, ki N·m/(rad·s), imax rad·s, force N·m, damping (back-EMF, actuator) and friction
    (gearbox, joint) N·m·s/rad, armature kg·m², mass kg (servo housing); ``gear`` is 1 for a real servo
    (2π / lead rad per m for a prismatic joint's servo: then N, N/m, N·s/m and kg in place of the rotary units).
    """

    servo: str
    count: int
    gear: float
    kp: float
    kv: float
    ki: float
    imax: float
    force: float
    damping: float
    armature: float
    friction: float
    mass: float

    @property
    def max_speed(self) -> float:
        """No-load speed at the joint, rad/s."""
        return self.force / self.damping


def _servo(arm: Arm, i: int) -> tuple[ServoModel, int]:
    servo = arm.joints[i].servo
    if servo is None:
        return DEFAULT_SERVO, 1
    return servo.model, len(servo.ids)


def _e_sat(model: ServoModel) -> float:
    return PWM_LIMIT / (P_GAIN_DEFAULT / 128.0) / model.ticks_per_rad


def _drive(model: ServoModel, count: int, gear: float, inertia: float, gravity_torque: float) -> Drive:
    """``inertia``: the load about the axis (kg·m², at home) that sets ``kv``."""
    b_ref = DEFAULT_SERVO.stall_torque / DEFAULT_SERVO.no_load_speed
    emf = model.stall_torque / model.no_load_speed
    scale = count * gear * gear
    kp = scale * model.stall_torque / _e_sat(model)
    damping = scale * emf
    armature = scale * ARMATURE_REF * emf / b_ref
    friction = scale * FRICTION_REF * emf / b_ref
    kv = max(0.0, 2.0 * DAMPING_RATIO * math.sqrt(kp * (inertia + armature)) - damping - friction)
    force = count * gear * model.stall_torque
    ki = kp / INTEGRAL_TIME
    # anti-windup: the integral may supply what gravity needs (and a little for friction), no more
    imax = (HOLD_MARGIN * gravity_torque + IMAX_FLOOR * force) / ki
    return Drive(
        model.name,
        count,
        gear,
        kp,
        kv,
        ki,
        imax,
        force,
        damping,
        armature,
        friction,
        count * model.mass,
    )


def _gear(model: ServoModel, gravity_torque: float, inertia: float, max_velocity: float) -> int:
    """Gearbox for a servo-less joint: the smallest that reaches BANDWIDTH at ``inertia``, but no larger than
    still lets the joint run at ``max_velocity`` (rad/s) — and in any case large enough to hold 2× gravity."""
    b_ref = DEFAULT_SERVO.stall_torque / DEFAULT_SERVO.no_load_speed
    kp1 = model.stall_torque / _e_sat(model)
    armature1 = ARMATURE_REF * (model.stall_torque / model.no_load_speed) / b_ref
    g_hold = 2.0 * gravity_torque / model.stall_torque
    denominator = kp1 - BANDWIDTH**2 * armature1
    g_band = math.sqrt(BANDWIDTH**2 * inertia / denominator) if denominator > 0 else 1.0
    g_speed = max(1, math.floor(model.no_load_speed / (SPEED_MARGIN * max_velocity)))
    return max(1, math.ceil(g_hold - 1e-9), min(math.ceil(g_band - 1e-9), g_speed))


def drives(arm: Arm) -> tuple[Drive, ...]:
    """Every joint's :class:`Drive`, from the bodies' bounds over all configurations on each joint's gravity
    torque (N·m) and load inertia about its axis (kg·m², without armature; they size a gearbox), and the load
    inertia at the home pose (kg·m²; it sets the velocity feedback)."""
    gravity_torque, inertia = load_bounds(arm)
    home_inertia = axis_inertia(arm, arm.home)
    carried = _carried_masses(arm) if arm.has_prismatic else None
    out = []
    for i in range(arm.n):
        model, count = _servo(arm, i)
        joint = arm.joints[i]
        if carried is not None and joint.prismatic:  # linear terms: N (at most the weight carried) and kg
            gravity_torque[i] = GRAVITY * carried[i]
            inertia[i] = home_inertia[i] = carried[i]
        gear: float
        if joint.servo is None:
            gear = _gear(model, gravity_torque[i], inertia[i], joint.max_velocity)
        else:
            gear = 1 if joint.servo.lead is None else 2.0 * math.pi / joint.servo.lead
        out.append(_drive(model, count, gear, home_inertia[i], gravity_torque[i]))
    return tuple(out)


def _carried_masses(arm: Arm) -> list[float]:
    """Mass (kg) each joint moves: the servos and link tubes of its own and every later body, and the gripper."""
    _, chain = bodies(arm)
    own = [
        servo_mass(arm, i) + LINK_DENSITY * float(np.sum(np.linalg.norm(np.diff(b.path, axis=0), axis=1)))
        for i, b in enumerate(chain)
    ]
    return [sum(own[i:]) + gripper_mass(arm) for i in range(arm.n)]


GRIPPER_INERTIA = 1e-4  # kg·m²: the gripper servo's load, its horn and two fingers


def gripper_drive(arm: Arm, inertia: float = GRIPPER_INERTIA) -> Drive:
    """The gripper servo's :class:`Drive` (its load, ``inertia`` kg·m²: the horn and two fingers)."""
    g = arm.gripper
    model = g.servo.model if g is not None and g.servo is not None else DEFAULT_SERVO
    return _drive(model, 1, 1, inertia, 0.0)
