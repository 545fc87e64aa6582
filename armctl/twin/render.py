"""Pictures of the twin: :func:`render` draws the arm in a pose offscreen, :func:`render_rig` a whole rig's scene,
:func:`write_png` saves the pixels.

MuJoCo is imported only when a picture is made; it needs an OpenGL context (``MUJOCO_GL=egl`` or ``osmesa``
without a display).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.twin.geometry import finger_opening
from armctl.twin.mjcf import load_model

if TYPE_CHECKING:
    import mujoco

    from armctl.model.arm import Arm
    from armctl.rig.tree import Rig

__all__ = ["render", "render_rig", "write_png"]


def render(
    arm: Arm,
    q: ArrayLike,
    path: str | Path,
    width: int = 640,
    height: int = 480,
    *,
    gripper: float | None = None,
    camera: str = "overview",
) -> Path:
    """Render the arm at joints ``q`` (n,) rad (and gripper servo angle rad) offscreen to a PNG at ``path``.

    Needs an OpenGL context (``MUJOCO_GL=egl`` or ``osmesa`` without a display). Returns the path.
    """
    import mujoco

    model = load_model(arm)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.qpos[: arm.n] = np.asarray(q, dtype=float)
    if arm.gripper is not None and gripper is not None:
        _set_gripper(model, data, arm, "", gripper)
    return _draw(model, data, path, width, height, camera)


def render_rig(
    rig: Rig,
    q: ArrayLike,
    path: str | Path,
    width: int = 640,
    height: int = 480,
    *,
    gripper: float | None = None,
    camera: str = "overview",
) -> Path:
    """Render the rig's scene (:mod:`armctl.twin.rig_scene`) at the rig's joints ``q`` (N_total,) rad offscreen to
    a PNG at ``path``; ``gripper`` (rad) sets every arm's gripper servo (default: open); ``camera``: ``overview``
    or a fixed frame's name (its view along the frame's +z). Returns the path."""
    import mujoco

    from armctl.rig.tree import SEPARATOR
    from armctl.twin.rig_scene import load_rig_model, qpos_addresses

    model = load_rig_model(rig)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.qpos[qpos_addresses(model, rig)] = rig.as_q(q)
    if gripper is not None:
        for a in rig.arms:
            if a.arm.gripper is not None:
                _set_gripper(model, data, a.arm, a.name + SEPARATOR, gripper)
    return _draw(model, data, path, width, height, camera)


def _set_gripper(model: mujoco.MjModel, data: mujoco.MjData, arm: Arm, prefix: str, angle: float) -> None:
    """The gripper servo at ``angle`` (rad) and its fingers where that puts them."""
    assert arm.gripper is not None
    g = prefix + arm.gripper.name
    data.qpos[model.joint(g).qposadr] = angle
    for side in ("left", "right"):
        data.qpos[model.joint(f"{g}_finger_{side}").qposadr] = finger_opening(arm, angle)


def _draw(model: mujoco.MjModel, data: mujoco.MjData, path: str | Path, width: int, height: int, camera: str) -> Path:
    """Pose everything (``mj_forward``), draw it from ``camera`` at ``width`` × ``height`` pixels, write the PNG."""
    import mujoco

    from armctl.errors import ParameterError
    from armctl.files import quoted

    cameras = [model.camera(i).name for i in range(model.ncam)]
    if camera not in cameras:
        raise ParameterError(f"no camera {quoted(camera)} in the scene (cameras: {', '.join(cameras)})")
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)  # the offscreen buffer fits the picture
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        renderer.update_scene(data, camera=camera)
        pixels = renderer.render()
    return write_png(path, pixels)


def write_png(path: str | Path, rgb: NDArray[np.uint8]) -> Path:
    """Write an (H, W, 3) uint8 image as an 8-bit RGB PNG (zlib, no filter). Returns the path."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w, channels = rgb.shape
    if channels != 3:
        raise ValueError(f"expected an (H, W, 3) image, got {rgb.shape}")
    raw = np.concatenate([np.zeros((h, 1), dtype=np.uint8), rgb.reshape(h, w * 3)], axis=1).tobytes()

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    png = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw, 6))
        + chunk(b"IEND", b"")
    )
    path = Path(path)
    path.write_bytes(png)
    return path
