"""One MuJoCo scene for a whole rig: every fixed frame, every arm under its parent at its mount, a floor.

The scene is the rig's tree of frames (:mod:`armctl.rig.tree`) written as MJCF bodies: a fixed frame is a body at
its mount in its parent's body, with a site of its name (and, if the rig gives it a ``box``, a solid box under
it: a table); an arm is a body named after it at its mount, holding the arm's own body tree
(:func:`armctl.twin.mjcf.arm_bodies`) under the prefix ``ARM/``. So every rig frame is a site of the same name
(``world``, ``table``, ``ARM/base``, ``ARM/JOINT``, ``ARM/tool``) whose pose is the rig's FK of that frame, and the
joints, actuators and link bodies read ``ARM/JOINT``, ``ARM/JOINT``, ``ARM/JOINT_link``. Each fixed frame is also a
camera of its name looking along the frame's +z axis, the picture's x along the frame's x and its y down the
frame's y (the optical convention of camera frames); ``overview`` frames the whole rig (a frame of that name
has no camera). A frame or an arm whose
parent is an arm's frame hangs in the body that moves that frame (an arm riding on an arm).

Contacts: the floor and the tables touch every arm; links of different arms touch each other; links of one arm
never touch each other (as in the single-arm twin), nor does the first body of an arm fixed in the world (the
column on its base) touch the floor or a table. A riding arm's first body does not touch the link it is mounted on either: its mount body
has no joint, so MuJoCo welds it to that link and filters parent and child. Each arm has its own collision bit,
so a rig twin holds at most :data:`MAX_ARMS` arms.

MuJoCo is imported only by :func:`load_rig_model` and the functions that take a model.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import ParameterError
from armctl.files import atomic_write, quoted
from armctl.rig.kinematics import fk_frames
from armctl.rig.tree import SEPARATOR, WORLD, Frame, Rig, RigArm, arm_frame_names
from armctl.twin.mjcf import (
    CONTYPE_ARM,
    CONTYPE_WORLD,
    ArmNames,
    _attr,
    _g,
    _header,
    _placement,
    _v,
    arm_actuators,
    arm_bodies,
    arm_defaults,
    arm_equalities,
    arm_home,
    overview_camera,
    scene_assets,
    twin_folder,
)

if TYPE_CHECKING:
    import mujoco

__all__ = [
    "MAX_ARMS",
    "rig_scene_xml",
    "load_rig_model",
    "export_rig",
    "rig_frame_names",
    "qpos_addresses",
    "set_rig_q",
    "site_poses",
    "contacts_between_arms",
]

MAX_ARMS = 29  # collision bits 2..30 of MuJoCo's 32-bit contype (bits 0 and 1: the world and "any arm")
_FIRST_ARM_BIT = 2
SITE_SIZE = 0.02  # m, a fixed frame's site
OVERVIEW = "overview"  # the camera framing the whole rig


def _arm_bits(rig: Rig) -> dict[str, int]:
    if len(rig.arms) > MAX_ARMS:
        raise ParameterError(f"rig {quoted(rig.name)}: a rig twin holds at most {MAX_ARMS} arms, not {len(rig.arms)}")
    return {a.name: 1 << (_FIRST_ARM_BIT + i) for i, a in enumerate(rig.arms)}


def _check_names(rig: Rig) -> None:
    """Refuse a rig built in Python whose names are not identifiers (the rig file checks them)."""
    from armctl.model.arm_file import check_name

    for kind, name in (
        [("rig", rig.name)] + [("frame", f.name) for f in rig.frames] + [("arm", a.name) for a in rig.arms]
    ):
        why = check_name(name)
        if why is not None:
            raise ParameterError(f"{kind} name {quoted(name)} {why}")


def rig_frame_names(rig: Rig) -> tuple[str, ...]:
    """Every frame of the rig, as :func:`armctl.rig.kinematics.fk_frames` names them: the world, the fixed
    frames, then each arm's ``ARM/base``, ``ARM/JOINT``…, ``ARM/tool``; each is a site of the scene."""
    return (WORLD, *(f.name for f in rig.frames), *(n for a in rig.arms for n in arm_frame_names(a.name, a.arm)))


# ------------------------------------------------------------------------------------------------------ MJCF


class _Writer:
    """Writes the rig's bodies depth first; remembers the bodies holding a table."""

    def __init__(self, rig: Rig, gravcomp: bool) -> None:
        self.rig, self.gravcomp = rig, gravcomp
        self.kids = rig.children()
        self.boxed: list[str] = []  # bodies holding a table box

    def children(self, parent: str, T: NDArray[np.float64], indent: str) -> list[str]:
        """The frames and arms whose parent is the frame ``parent``, that frame at ``T`` in the current body."""
        out: list[str] = []
        for node in self.kids.get(parent, []):
            out += self.node(node, T @ node.mount, indent)
        return out

    def node(self, node: Frame | RigArm, P: NDArray[np.float64], indent: str) -> list[str]:
        inner = indent + "  "
        out = [f"{indent}<body name={_attr(node.name)}{_placement(P)}>"]
        if isinstance(node, Frame):
            out.append(f'{inner}<site name={_attr(node.name)} size="{_g(SITE_SIZE)}"/>')
            if node.name != OVERVIEW:  # a camera looking along the frame's +z, image x along x, y along −y
                out.append(f'{inner}<camera name={_attr(node.name)} quat="0 1 0 0"/>')
            if node.box is not None:
                sx, sy, sz = (float(v) for v in node.box)
                out.append(
                    f'{inner}<geom name={_attr(f"{node.name}{SEPARATOR}box")} type="box" '
                    f'size="{_g(sx / 2)} {_g(sy / 2)} {_g(sz / 2)}" pos="0 0 {_g(-sz / 2)}" '
                    f'contype="{CONTYPE_WORLD}" conaffinity="{CONTYPE_ARM}" rgba="0.55 0.42 0.3 1"/>'
                )
                self.boxed.append(node.name)
            out += self.children(node.name, np.eye(4), inner)
        else:
            names = ArmNames(node.name + SEPARATOR)
            frames = arm_frame_names(node.name, node.arm)

            def attach(k: int, T: NDArray[np.float64], at: str) -> list[str]:
                return self.children(frames[k], T, at)

            out += arm_bodies(node.arm, names, inner, gravcomp=self.gravcomp, attach=attach)
        out.append(f"{indent}</body>")
        return out


def rig_scene_xml(rig: Rig, *, gravcomp: bool = False) -> str:
    """The rig's scene as one self-contained MJCF text (floor, light, ``overview`` camera framing every frame,
    the fixed frames and the arms, each arm's actuators, a ``home`` keyframe: the rig's home, grippers open).
    ``gravcomp`` marks every moving body ``gravcomp="1"``, as :func:`armctl.twin.mjcf.model_xml`."""
    _check_names(rig)
    bits = _arm_bits(rig)
    every_arm = sum(bits.values())
    writer = _Writer(rig, gravcomp)
    bodies = writer.children(WORLD, np.eye(4), "    ")
    centre, radius = _framing(rig)
    out = [
        f"<!-- Generated by armctl.twin from the rig {rig.name if '--' not in rig.name else 'file'}: do not edit. -->",
        f"<mujoco model={_attr(f'{rig.name} rig')}>",
        *_header(),
        f'  <statistic center="{_v(np.round(centre, 4))}" extent="{_g(radius)}"/>',
        *scene_assets(),
        "  <default>",
        '    <geom condim="3" friction="0.8 0.02 0.001"/>',
        '    <site group="3" rgba="0.9 0.1 0.1 1"/>',
    ]
    for a in rig.arms:  # an arm's links touch the world (bit 0) and every other arm, never themselves
        out += [
            f"    <default class={_attr(a.name)}>",
            f'      <geom contype="{CONTYPE_ARM | bits[a.name]}" '
            f'conaffinity="{CONTYPE_WORLD | (every_arm & ~bits[a.name])}"/>',
            *arm_defaults(ArmNames(a.name + SEPARATOR), "      "),
            "    </default>",
        ]
    size = _g(max(2.0, 3.0 * radius))
    out += [
        "  </default>",
        "  <worldbody>",
        f'    <light pos="{_v(np.round(centre + [0, 0, 3 * radius], 4))}" dir="0 0 -1" directional="true"/>',
        f'    <geom name="floor" type="plane" size="{size} {size} 0.05" material="grid" '
        f'contype="{CONTYPE_WORLD}" conaffinity="{CONTYPE_ARM}"/>',
        overview_camera(centre, radius / math.sin(math.radians(22.5))),  # MuJoCo's field of view: 45° high
        f'    <site name="{WORLD}" size="{_g(SITE_SIZE)}"/>',
        *bodies,
        "  </worldbody>",
        "  <contact>",
    ]
    for a in [a for a in rig.arms if _grounded(rig, a)]:  # the column on a fixed base stands in the floor, a table
        first = f"{a.name}{SEPARATOR}{a.arm.joints[0].name}_link"
        out += [f"    <exclude body1={_attr(b)} body2={_attr(first)}/>" for b in (WORLD, *writer.boxed)]
    out += ["  </contact>", "  <actuator>"]
    for a in rig.arms:
        out += arm_actuators(a.arm, ArmNames(a.name + SEPARATOR))
    out.append("  </actuator>")
    equalities = [line for a in rig.arms for line in arm_equalities(a.arm, ArmNames(a.name + SEPARATOR))]
    if equalities:
        out += ["  <equality>", *equalities, "  </equality>"]
    out += _keyframe(rig, bodies)
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


def _grounded(rig: Rig, arm: RigArm) -> bool:
    """Whether the arm's base is fixed in the world (its parents are fixed frames up to the world), not carried."""
    frames = {f.name: f for f in rig.frames}
    parent = arm.parent
    while parent in frames:
        parent = frames[parent].parent
    return parent == WORLD


def _keyframe(rig: Rig, bodies: list[str]) -> list[str]:
    """The ``home`` key: qpos in MuJoCo's order, the order the joints appear in the bodies' text."""
    qpos: dict[str, float] = {}
    ctrl: list[float] = []
    for a in rig.arms:
        q, c = arm_home(a.arm, ArmNames(a.name + SEPARATOR))
        qpos.update(q)
        ctrl += c
    tree = ET.fromstring("<worldbody>" + "\n".join(bodies) + "</worldbody>")
    order = [joint.get("name", "") for joint in tree.iter("joint")]
    values = [qpos[name] for name in order]
    return ["  <keyframe>", f'    <key name="home" qpos="{_v(values)}" ctrl="{_v(ctrl)}"/>', "  </keyframe>"]


def _framing(rig: Rig) -> tuple[NDArray[np.float64], float]:
    """Centre (3,) m and radius (m) of a sphere around every frame at home (the world's origin aside: it is only
    the floor) and the corners of every table's top, a fifth larger: what the overview camera frames."""
    frames = fk_frames(rig, rig.home)
    points = [T[:3, 3] for name, T in frames.items() if name != WORLD]
    for f in rig.frames:
        if f.box is not None:
            sx, sy, _ = f.box
            corners = [(x, y, 0.0) for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2)]
            points += [(frames[f.name] @ np.array([*c, 1.0]))[:3] for c in corners]
    P = np.array(points)
    centre = (P.min(axis=0) + P.max(axis=0)) / 2.0
    radius = 1.2 * float(np.max(np.linalg.norm(P - centre, axis=1)))
    return centre, max(radius, 0.1)


# ------------------------------------------------------------------------------------------------ files, MuJoCo


def export_rig(rig_path: str | Path, sim_root: str | Path = "sim") -> list[Path]:
    """Load the rig file at ``rig_path`` and write its scene to ``<sim_root>/<stem>/scene.xml`` (one file,
    atomically), ``stem`` the rig file's name without ``.toml``, as :func:`armctl.twin.mjcf.export_twin`."""
    from armctl.rig.rig_file import load_rig

    rig = load_rig(rig_path)
    text = rig_scene_xml(rig)
    out_dir = twin_folder(rig_path, sim_root)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"{out_dir}: cannot create the folder: {exc.strerror or exc}") from None
    path = out_dir / "scene.xml"
    with atomic_write(path, lambda reason: ParameterError(f"{path}: {reason}")) as f:
        f.write(text)
    return [path]


def load_rig_model(rig: Rig, *, gravcomp: bool = False) -> mujoco.MjModel:
    """Compile the rig's scene in memory (no files)."""
    import mujoco

    mujoco.set_mju_user_warning(lambda message: None)  # not MUJOCO_LOG.TXT in the cwd
    return mujoco.MjModel.from_xml_string(rig_scene_xml(rig, gravcomp=gravcomp))


def qpos_addresses(model: mujoco.MjModel, rig: Rig) -> NDArray[np.intp]:
    """Where each of the rig's joints (``q`` order, N_total) is in ``data.qpos``."""
    return np.array([model.joint(name).qposadr[0] for name in rig.joint_names], dtype=np.intp)


def set_rig_q(model: mujoco.MjModel, data: mujoco.MjData, rig: Rig, q: ArrayLike) -> None:
    """Put the rig's joints ``q`` (N_total,) rad into ``data.qpos`` and compute the poses (``mj_kinematics``)."""
    import mujoco

    data.qpos[qpos_addresses(model, rig)] = rig.as_q(q)
    mujoco.mj_kinematics(model, data)


def site_poses(model: mujoco.MjModel, data: mujoco.MjData, names: tuple[str, ...]) -> dict[str, NDArray[np.float64]]:
    """World poses (4, 4) of the named sites, as the last kinematics left them."""
    poses = {}
    for name in names:
        site = model.site(name).id
        T = np.eye(4)
        T[:3, :3] = data.site_xmat[site].reshape(3, 3)
        T[:3, 3] = data.site_xpos[site]
        poses[name] = T
    return poses


def contacts_between_arms(model: mujoco.MjModel, data: mujoco.MjData) -> list[tuple[str, str]]:
    """The contacts of the last collision pass (``mj_forward``, ``mj_collision``) between the link bodies of two
    different arms (bodies ``ARM/…``), as pairs of body names."""
    found = []
    for c in data.contact[: data.ncon]:
        b1, b2 = (model.body(int(model.geom_bodyid[g])).name for g in (c.geom1, c.geom2))
        if SEPARATOR in b1 and SEPARATOR in b2 and b1.split(SEPARATOR, 1)[0] != b2.split(SEPARATOR, 1)[0]:
            found.append((b1, b2))
    return found
