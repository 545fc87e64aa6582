"""The digital twin: a MuJoCo model (MJCF text) generated from an :class:`~armctl.model.arm.Arm`'s DH description.

The chain ``T_tool = M_0 · Rz(θ_1) · M_1 · … · Rz(θ_n) · M_n`` (:func:`armctl.kinematics.chain.chain_constants`) maps
one-to-one onto MuJoCo bodies: body i sits at ``M_{i-1} · Rz(θoffset_i)`` in its parent and turns about its own z
axis (a prismatic joint: slides along it, a ``slide`` joint), so MuJoCo's ``qpos`` *is* ``q`` (rad, m) and the ``tool`` site (``M_n`` in the last body) is ``arm.fk(q)``.
Each body also carries a ``<joint>_frame`` site at DH frame i (``arm.fk_all(q)[i]``).

Files (see ``sim/README.md``): ``sim/<arm>/<arm>.xml`` is the arm (bodies, joints, actuators, gripper, ``home``
keyframe), ``sim/<arm>/scene.xml`` adds floor, light and camera and includes it. The text is pure numpy + string
work; MuJoCo is imported only by :func:`load_model` (pictures: :mod:`armctl.twin.render`). Bodies, masses and load
bounds are :mod:`armctl.dynamics.bodies`; how each joint is driven (gains, damping, armature) is
:mod:`armctl.dynamics.drives`; the drawn shapes (link radius, housings, fingers, floor) are :mod:`armctl.twin.geometry`.

Each joint actuator is a ``pid`` with the inputs :data:`JOINT_INPUTS` = ``"pos vel ff"``: in ``data.ctrl`` the
position setpoint (rad) at :data:`POS`, the velocity setpoint (rad/s) at :data:`VEL` and the feed-forward torque
(N·m) at :data:`FF`, counted from the actuator's ``actuator_ctrladr``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.dynamics.bodies import FINGER_MASS, LINK_DENSITY, bodies
from armctl.dynamics.drives import Drive, drives, gripper_drive
from armctl.errors import ConfigError, ParameterError
from armctl.files import atomic_write, quoted
from armctl.twin.geometry import (
    FINGER_CLOSED,
    FINGER_OPEN,
    HOUSING_HALF_LENGTH,
    HOUSING_RADIUS,
    finger_opening,
    floor_height,
    link_radius,
)

if TYPE_CHECKING:
    import mujoco

    from armctl.model.arm import Arm

__all__ = [
    "ArmNames",
    "SINGLE_ARM",
    "model_xml",
    "scene_assets",
    "overview_camera",
    "twin_folder",
    "arm_bodies",
    "arm_defaults",
    "arm_actuators",
    "arm_equalities",
    "arm_home",
    "scene_xml",
    "export",
    "export_twin",
    "load_model",
    "TIMESTEP",
    "JOINT_INPUTS",
    "POS",
    "VEL",
    "FF",
]


TIMESTEP = 0.002  # s, default physics step
JOINT_INPUTS = "pos vel ff"  # each joint actuator's pid inputs, written into the MJCF
POS, VEL, FF = 0, 1, 2  # their offsets in data.ctrl: position (rad), velocity (rad/s), feed-forward torque (N·m)
ARM_GROUP, GRIPPER_GROUP = 0, 1  # actuator groups
CONTYPE_ARM, CONTYPE_WORLD = 2, 1  # arm geoms touch the floor, never each other

# --------------------------------------------------------------------------------------------------- MJCF text


def _f(x: float) -> str:
    """Shortest round-trip text of a float; exact zeros for |x| < 1e-15 (cos 90° residue)."""
    x = float(x)
    return "0" if abs(x) < 1e-15 else repr(x)


def _v(values: ArrayLike) -> str:
    return " ".join(_f(x) for x in np.asarray(values, dtype=float).ravel())


def _attr(value: str) -> str:
    """An XML attribute value, quoted and escaped (a validated name needs no escaping: the text is unchanged)."""
    return quoteattr(value)


def _g(x: float) -> str:
    """Derived physical parameters: 6 significant digits."""
    return f"{float(x):.6g}"


def _quat(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method), w ≥ 0."""
    t = np.trace(R)
    k = int(np.argmax([t, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + t)
        wxyz = [s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        wxyz = [(R[2, 1] - R[1, 2]) / s, s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        wxyz = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        wxyz = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4]
    q = np.array(wxyz)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def _placement(T: NDArray[np.float64]) -> str:
    """``pos``/``quat`` attributes of a pose; identity parts left out."""
    attrs = []
    if np.any(np.abs(T[:3, 3]) >= 1e-15):
        attrs.append(f'pos="{_v(T[:3, 3])}"')
    q = _quat(T[:3, :3])
    if abs(q[0] - 1.0) > 1e-15 or np.any(np.abs(q[1:]) >= 1e-15):
        attrs.append(f'quat="{_v(q)}"')
    return (" " + " ".join(attrs)) if attrs else ""


def _segments(path: NDArray[np.float64], r: float, cls: str, indent: str) -> list[str]:
    """Capsules along a polyline (m) of geom class ``cls`` (already prefixed)."""
    lines = []
    for a, b in zip(path[:-1], path[1:]):
        mass = LINK_DENSITY * float(np.linalg.norm(b - a))
        lines.append(
            f'{indent}<geom class="{cls}" type="capsule" size="{_g(r)}" fromto="{_v(a)} {_v(b)}" mass="{_g(mass)}"/>'
        )
    return lines


@dataclass(frozen=True)
class ArmNames:
    """The MJCF names of one arm's elements. ``prefix`` goes before every name (bodies ``JOINT_link``, joints,
    actuators, geom classes). Without a prefix (the single-arm twin) the sites are ``base_frame``, ``JOINT_frame``
    and ``tool``; with one (``"ARM/"``: an arm of a rig) they are the rig's frame names ``ARM/base``,
    ``ARM/JOINT`` and ``ARM/tool``."""

    prefix: str = ""

    def __call__(self, name: str) -> str:
        return self.prefix + name

    def frame_site(self, joint: str) -> str:
        return f"{self.prefix}{joint}" if self.prefix else f"{joint}_frame"

    @property
    def base_site(self) -> str:
        return f"{self.prefix}base" if self.prefix else "base_frame"

    @property
    def tool_site(self) -> str:
        return f"{self.prefix}tool"


SINGLE_ARM = ArmNames()

# ``attach(k, T, indent)``: the lines to place beside DH frame k of an arm (0 base, 1..n links, n + 1 tool) in the
# body that holds it, T (4, 4) that frame's pose in that body (the rig hangs its other frames and arms there).
Attach = Callable[[int, NDArray[np.float64], str], list[str]]


def model_xml(arm: Arm, *, gravcomp: bool = False) -> str:
    """The arm's MJCF (``sim/<arm>/<arm>.xml``): a ``<mujoco>`` element for a scene to include. ``gravcomp``
    marks every moving body ``gravcomp="1"`` (compensated through the actuators; not in the committed files)."""
    _check_names(arm)
    arm_drives = drives(arm)
    out = [
        f"<!-- Generated by armctl.twin from {_source(arm)}: do not edit; run `armctl twin export`. -->",
        f"<mujoco model={_attr(arm.name)}>",
        *_header(),
        "  <default>",
        f'    <geom contype="{CONTYPE_ARM}" conaffinity="{CONTYPE_WORLD}" condim="3" friction="0.8 0.02 0.001"/>',
        *arm_defaults(SINGLE_ARM, "    "),
        '    <site group="3" rgba="0.9 0.1 0.1 1"/>',
        "  </default>",
        "  <worldbody>",
        *arm_bodies(arm, SINGLE_ARM, "    ", gravcomp=gravcomp),
        "  </worldbody>",
        "  <actuator>",
        *arm_actuators(arm, SINGLE_ARM, arm_drives),
        "  </actuator>",
    ]
    equalities = arm_equalities(arm, SINGLE_ARM)
    if equalities:
        out += ["  <equality>", *equalities, "  </equality>"]
    out += _keyframe(arm)
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


def _header() -> list[str]:
    """The compiler and option lines every generated model starts with (radians, the physics step)."""
    return [
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_g(TIMESTEP)}" integrator="implicitfast"/>',
    ]


def arm_defaults(names: ArmNames, indent: str) -> list[str]:
    """The arm's geom classes (``link``, ``servo``, ``finger``, ``base``, each prefixed), one line each."""
    return [
        f'{indent}<default class={_attr(names("link"))}><geom rgba="0.93 0.55 0.15 1"/></default>',
        f'{indent}<default class={_attr(names("servo"))}><geom type="cylinder" rgba="0.15 0.15 0.17 1"/></default>',
        f'{indent}<default class={_attr(names("finger"))}><geom type="box" rgba="0.6 0.62 0.65 1"/></default>',
        f'{indent}<default class={_attr(names("base"))}><geom contype="0" conaffinity="0" rgba="0.3 0.3 0.33 1"/>'
        "</default>",
    ]


def arm_bodies(
    arm: Arm, names: ArmNames, indent: str, *, gravcomp: bool = False, attach: Attach | None = None
) -> list[str]:
    """One arm's body tree in the arm's world frame (the world, or the body it is mounted in): base geoms and the
    base site, one body per joint with its hinge, housing, link capsules and frame site, the tool site and the
    gripper. ``attach`` adds lines beside each DH frame (see :data:`Attach`)."""
    _check_names(arm)
    body_extra = ' gravcomp="1"' if gravcomp else ""
    r = link_radius(arm)
    base_path, chain = bodies(arm)
    floor = floor_height(arm)
    arm_drives = drives(arm)
    out = []
    base_xyz = arm.base[:3, 3]
    if base_xyz[2] - floor > 1e-9:
        bottom = np.array([base_xyz[0], base_xyz[1], floor])
        out.append(
            f'{indent}<geom class={_attr(names("base"))} type="cylinder" size="{_g(1.6 * r)}" '
            f'fromto="{_v(bottom)} {_v(base_xyz)}" mass="0"/>'
        )
    out += _segments(base_path, r, names("base"), indent)
    out.append(f'{indent}<site name={_attr(names.base_site)} size="{_g(0.6 * r)}"{_placement(arm.base)}/>')
    if attach is not None:
        out += attach(0, arm.base, indent)
    for i, (body, drive) in enumerate(zip(chain, arm_drives)):
        joint = arm.joints[i]
        out.append(f"{indent}<body name={_attr(names(f'{body.joint}_link'))}{_placement(body.offset)}{body_extra}>")
        indent += "  "
        kind = "slide" if joint.prismatic else "hinge"  # a prismatic joint slides along the same z axis (range m)
        out.append(
            f'{indent}<joint name={_attr(names(joint.name))} type="{kind}" axis="0 0 1" '
            f'range="{_f(joint.lower)} {_f(joint.upper)}" damping="{_g(drive.friction)}" '
            f'actuatorgravcomp="true" actuatorfrcrange="{_g(-drive.force)} {_g(drive.force)}"/>'
        )
        geoms = [
            f'{indent}<geom class={_attr(names("servo"))} size="{_g(HOUSING_RADIUS * r)} {_g(HOUSING_HALF_LENGTH * r)}" '
            f'mass="{_g(drive.mass)}"/>',
            *_segments(body.path, r, names("link"), indent),
        ]
        if i == 0 and arm.workspace.table_z is not None:  # the column standing on the table: part of the base
            geoms = [g.replace("<geom ", '<geom contype="0" conaffinity="0" ', 1) for g in geoms]
        out += geoms
        out.append(
            f'{indent}<site name={_attr(names.frame_site(body.joint))} size="{_g(0.5 * r)}"{_placement(body.frame)}/>'
        )
        if attach is not None:
            out += attach(i + 1, body.frame, indent)
    tool = arm.chain_constants[arm.n]
    out.append(f'{indent}<site name={_attr(names.tool_site)} size="{_g(0.6 * r)}" group="2"{_placement(tool)}/>')
    if attach is not None:
        out += attach(arm.n + 1, tool, indent)
    if arm.gripper is not None:
        out += _gripper_bodies(arm, names, tool, r, indent, body_extra)
    for _ in chain:
        indent = indent[:-2]
        out.append(f"{indent}</body>")
    return out


def _source(arm: Arm) -> str:
    """What the generated files name as their source, safe inside an XML comment."""
    text = f"hardware_configs/{arm.path.name}" if arm.path is not None else arm.name
    return text if _COMMENT_SAFE.fullmatch(text) and "--" not in text else "an arm description"


_COMMENT_SAFE = re.compile(r"[\w./-]+")


def _check_names(arm: Arm) -> None:
    """Refuse an arm whose names are not identifiers (one built in Python, bypassing the file's checks)."""
    from armctl.model.arm_file import check_name

    names = [("arm", arm.name)] + [("joint", j.name) for j in arm.joints]
    if arm.gripper is not None:
        names.append(("gripper", arm.gripper.name))
    for kind, name in names:
        why = check_name(name)
        if why is not None:
            raise ParameterError(f"{kind} name {quoted(name)} {why}")


def _gripper_bodies(
    arm: Arm, names: ArmNames, tool: NDArray[np.float64], r: float, indent: str, body_extra: str
) -> list[str]:
    """Servo horn (hinge = the gripper servo, rad) and two fingers sliding along the tool's ±y axis."""
    g = arm.gripper
    assert g is not None
    drive = gripper_drive(arm)
    fl = 3.0 * r  # finger length along tool x, ending at the tool point
    back = tool @ _translation(-fl - 1.5 * r, 0.0, 0.0)
    lines = [
        f"{indent}<body name={_attr(names(f'{g.name}_horn'))}{_placement(back)}{body_extra}>",
        f'{indent}  <joint name={_attr(names(g.name))} type="hinge" axis="1 0 0" range="{_f(g.lower)} {_f(g.upper)}" '
        f'damping="{_g(drive.friction)}"/>',
        f'{indent}  <geom class={_attr(names("servo"))} size="{_g(1.2 * r)} {_g(0.8 * r)}" quat="0.7071067811865476 0 '
        f'0.7071067811865476 0" mass="{_g(drive.mass)}"/>',
        f"{indent}</body>",
    ]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        T = tool @ _translation(-fl / 2.0, 0.0, 0.0)
        lines += [
            f"{indent}<body name={_attr(names(f'{g.name}_finger_{side}'))}{_placement(T)}{body_extra}>",
            f'{indent}  <joint name={_attr(names(f"{g.name}_finger_{side}"))} type="slide" axis="0 {_g(sign)} 0" '
            f'range="{_g(FINGER_CLOSED)} {_g(FINGER_OPEN)}" damping="{_g(2.0)}"/>',
            f'{indent}  <geom class={_attr(names("finger"))} size="{_g(fl / 2)} {_g(0.2 * r)} {_g(0.6 * r)}" '
            f'mass="{_g(FINGER_MASS)}"/>',
            f"{indent}</body>",
        ]
    return lines


def _translation(x: float, y: float, z: float) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _actuator(name: str, joint: str, d: Drive, lo: float, hi: float, group: int, inputs: str) -> str:
    """A ``pid`` servo: ``inputs`` "pos vel ff" (position and velocity setpoints, torque feed-forward) or "pos".
    The joint actuators come first, in joint order (the backend relies on it)."""
    return (
        f'    <pid name={_attr(name)} joint={_attr(joint)} group="{group}" input="{inputs}" kp="{_g(d.kp)}" kv="{_g(d.kv)}" '
        f'ki="{_g(d.ki)}" imax="{_g(d.imax)}" ctrlrange="{_f(lo)} {_f(hi)}" '
        f'forcerange="{_g(-d.force)} {_g(d.force)}" damping="{_g(d.damping)}" armature="{_g(d.armature)}"/>'
    )


def arm_actuators(arm: Arm, names: ArmNames, arm_drives: tuple[Drive, ...] | None = None) -> list[str]:
    """The arm's ``<pid>`` lines for an ``<actuator>`` element: the joints in joint order, then the gripper."""
    arm_drives = drives(arm) if arm_drives is None else arm_drives
    lines = []
    for joint, d in zip(arm.joints, arm_drives):
        name = names(joint.name)
        lines.append(_actuator(name, name, d, joint.lower, joint.upper, ARM_GROUP, JOINT_INPUTS))
    g = arm.gripper
    if g is not None:
        name = names(g.name)
        lines.append(_actuator(name, name, gripper_drive(arm), g.lower, g.upper, GRIPPER_GROUP, "pos"))
    return lines


def arm_equalities(arm: Arm, names: ArmNames) -> list[str]:
    """The lines of an ``<equality>`` element coupling the fingers to the gripper servo (none without one)."""
    g = arm.gripper
    if g is None:
        return []
    # finger = FINGER_CLOSED + (θ - closed) · slope, for both fingers
    slope = (FINGER_OPEN - FINGER_CLOSED) / (g.open - g.closed)
    c0 = FINGER_CLOSED - slope * g.closed
    return [
        f"    <joint joint1={_attr(names(f'{g.name}_finger_{side}'))} joint2={_attr(names(g.name))} "
        f'polycoef="{_f(c0)} {_f(slope)} 0 0 0"/>'
        for side in ("left", "right")
    ]


def arm_home(arm: Arm, names: ArmNames) -> tuple[dict[str, float], list[float]]:
    """The home pose as the twin holds it: each joint's position by MJCF joint name (rad; the gripper open, its
    fingers where that puts them, m) and the arm's actuator inputs in :func:`arm_actuators` order."""
    qpos = {names(j.name): float(h) for j, h in zip(arm.joints, arm.home)}
    ctrl = [value for h in arm.home for value in (float(h), 0.0, 0.0)]  # position, velocity, feed-forward
    g = arm.gripper
    if g is not None:
        w = finger_opening(arm, g.open)
        qpos[names(g.name)] = g.open
        qpos.update({names(f"{g.name}_finger_{side}"): w for side in ("left", "right")})
        ctrl.append(g.open)
    return qpos, ctrl


def _keyframe(arm: Arm) -> list[str]:
    # the single arm's qpos order: its joints, then the gripper servo and its two fingers (arm_bodies' order)
    qpos, ctrl = arm_home(arm, SINGLE_ARM)
    return [
        "  <keyframe>",
        f'    <key name="home" qpos="{_v(list(qpos.values()))}" ctrl="{_v(ctrl)}"/>',
        "  </keyframe>",
    ]


def scene_xml(arm: Arm, model_file: str | None = None) -> str:
    """``sim/<arm>/scene.xml``: floor, light and camera around ``<include file="<model_file>"/>`` (default
    ``<arm>.xml``)."""
    model_file = model_file or f"{arm.name}.xml"
    floor = floor_height(arm)
    reach = float(np.sum(np.linalg.norm(np.diff(bodies(arm)[0], axis=0), axis=1))) + sum(
        float(np.sum(np.linalg.norm(np.diff(b.path, axis=0), axis=1))) for b in bodies(arm)[1]
    )
    reach = max(reach, 0.1)
    centre = arm.base[:3, 3] + np.array([0.3 * reach, 0.0, 0.25 * reach])
    size = _g(max(2.0, 3.0 * reach))
    return (
        "\n".join(
            [
                f"<!-- Generated by armctl.twin from {_source(arm)}: do not edit; run `armctl twin export`. -->",
                f"<mujoco model={_attr(f'{arm.name} scene')}>",
                f"  <include file={_attr(model_file)}/>",
                '  <statistic center="' + _v(np.round(centre, 4)) + f'" extent="{_g(reach)}"/>',
                *scene_assets(),
                "  <worldbody>",
                f'    <light pos="{_v(np.round(centre + [0, 0, 3 * reach], 4))}" dir="0 0 -1" directional="true"/>',
                f'    <geom name="floor" type="plane" size="{size} {size} 0.05" pos="0 0 {_f(floor)}" material="grid" '
                f'contype="{CONTYPE_WORLD}" conaffinity="{CONTYPE_ARM}"/>',
                overview_camera(centre, 1.7 * reach),
                "  </worldbody>",
                "</mujoco>",
            ]
        )
        + "\n"
    )


def scene_assets() -> list[str]:
    """A scene's ``<visual>`` (offscreen buffer, headlight) and ``<asset>`` (the floor's checker) lines."""
    return [
        "  <visual>",
        '    <global offwidth="1280" offheight="960"/>',
        '    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>',
        "  </visual>",
        "  <asset>",
        '    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"'
        ' markrgb="0.8 0.8 0.8" width="300" height="300"/>',
        '    <material name="grid" texture="grid" texrepeat="5 5" texuniform="true" reflectance="0.1"/>',
        "  </asset>",
    ]


def overview_camera(centre: ArrayLike, distance: float) -> str:
    """The ``overview`` camera line: ``distance`` m from ``centre`` (3,) m, looking down at it from the front
    right (along −(1.2, −1.6, 0.9)), its image upright."""
    view = np.array([1.2, -1.6, 0.9])
    view /= np.linalg.norm(view)
    cam = np.asarray(centre, dtype=float) + distance * view
    x_axis = np.cross(-view, [0.0, 0.0, 1.0])  # camera right = forward × up; camera up = right × forward
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(x_axis, -view)
    return (
        f'    <camera name="overview" pos="{_v(np.round(cam, 4))}" '
        f'xyaxes="{_v(np.round(x_axis, 6))} {_v(np.round(y_axis, 6))}"/>'
    )


# ------------------------------------------------------------------------------------------------ files, MuJoCo


def export(arm: Arm, out_dir: str | Path, stem: str | None = None) -> list[Path]:
    """Write ``<out_dir>/<stem>.xml`` (default stem: the arm's name) and ``<out_dir>/scene.xml``, each atomically
    and only over regular files; returns the two paths."""
    out_dir = Path(out_dir)
    stem = stem or arm.name
    model_file = f"{stem}.xml"
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"{out_dir}: cannot create the folder: {exc.strerror or exc}") from None
    paths = [out_dir / model_file, out_dir / "scene.xml"]
    for path, text in zip(paths, (model_xml(arm), scene_xml(arm, model_file))):
        with atomic_write(path, _export_error(path)) as f:
            f.write(text)
    return paths


def _export_error(path: Path) -> Callable[[str], ParameterError]:
    return lambda reason: ParameterError(f"{path}: {reason}")


def export_twin(config_path: str | Path, sim_root: str | Path = "sim") -> list[Path]:
    """Load the arm description at ``config_path`` and export its twin into ``<sim_root>/<stem>/``, ``stem`` the
    config's file name without ``.toml``: the folder and files are named after the file, never after anything
    inside it, and must resolve inside ``sim_root`` (a symlinked folder pointing elsewhere is refused)."""
    from armctl.model.arm_file import load_arm

    config_path = Path(config_path)
    arm = load_arm(config_path)
    out_dir = twin_folder(config_path, sim_root)
    return export(arm, out_dir, out_dir.name)


def twin_folder(config_path: str | Path, sim_root: str | Path) -> Path:
    """``<sim_root>/<stem>``, ``stem`` the file name of ``config_path`` without ``.toml``: ConfigError if the
    stem is not an identifier, ParameterError if the folder resolves outside ``sim_root`` (a symlink)."""
    from armctl.model.arm_file import check_name

    config_path = Path(config_path)
    stem = config_path.stem
    why = check_name(stem)
    if why is not None:
        raise ConfigError(config_path, None, f"the file name {quoted(stem)}, which names the twin's folder, {why}")
    root = Path(sim_root).resolve()
    out_dir = (root / stem).resolve()
    if out_dir.parent != root:
        raise ParameterError(f"{Path(sim_root) / stem} resolves to {out_dir}, outside {root}")
    return Path(sim_root) / stem


def load_model(arm: Arm, *, scene: bool = True, gravcomp: bool = False) -> mujoco.MjModel:
    """Compile the twin in memory (no files): the scene (floor, camera) or the bare arm; ``gravcomp`` as in
    :func:`model_xml` (MuJoCo applies gravity compensation only if some body had it at compile time)."""
    import mujoco

    mujoco.set_mju_user_warning(lambda message: None)  # not MUJOCO_LOG.TXT in the cwd: MjData.warning counts them
    arm_xml = model_xml(arm, gravcomp=gravcomp)
    assets = {f"{arm.name}.xml": arm_xml.encode("utf-8")}
    return mujoco.MjModel.from_xml_string(scene_xml(arm) if scene else arm_xml, assets)
