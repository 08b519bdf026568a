"""The renderer's GL-side helpers (:mod:`.renderer`): the GLSL sources, typed uniforms, and the
camera's projection matrix and view frustum.

The GLSL sources are package data in ``shaders/`` (read by :func:`shader_source`), so an installed
pairvo finds them too. The projection follows KITTI camera axes and OpenCV pixel centres, so pixel
(u, v) of the image is pixel (u, v) of the read-back buffer.
"""

from __future__ import annotations

from importlib import resources
from typing import TYPE_CHECKING, cast

import numpy as np

from ..readers import CameraIntrinsics

if TYPE_CHECKING:  # for annotations only: moderngl itself is imported when a Renderer starts
    import moderngl


def shader_source(name: str) -> str:
    """The GLSL source ``shaders/<name>.glsl`` (package data, so an installed pairvo finds it too)."""
    return resources.files(__package__).joinpath("shaders", f"{name}.glsl").read_text(encoding="utf-8")


def uniform(prog: moderngl.Program, name: str) -> moderngl.Uniform:
    """``prog[name]`` as the plain uniform every name used here is (moderngl types a program's
    members as uniform, uniform block, attribute or varying)."""
    return cast("moderngl.Uniform", prog[name])


def projection_matrix(K: CameraIntrinsics, near: float, far: float) -> np.ndarray:
    """(4, 4) clip-from-camera for KITTI camera axes and OpenCV pixel centres.

    Pixel (u, v) of the image lands on window pixel (u, v) of the read-back buffer: x right,
    and window row 0 (the first row ``glReadPixels`` returns) is image row 0.
    """
    W, H = K.width, K.height
    P = np.zeros((4, 4))
    P[0, 0] = 2 * K.fx / W
    P[0, 2] = 2 * (K.cx + 0.5) / W - 1
    P[1, 1] = 2 * K.fy / H
    P[1, 2] = 2 * (K.cy + 0.5) / H - 1
    P[2, 2] = (far + near) / (far - near)
    P[2, 3] = -2 * far * near / (far - near)
    P[3, 2] = 1.0
    return P


def frustum_planes(K: CameraIntrinsics) -> np.ndarray:
    """(5, 3) inward unit normals of the view frustum's planes through the camera centre
    (left, right, top, bottom, near) in camera axes; a sphere (c, r) is outside if n·c < −r."""
    aL, aR = (K.cx + 0.5) / K.fx, (K.width - K.cx) / K.fx
    aT, aB = (K.cy + 0.5) / K.fy, (K.height - K.cy) / K.fy
    n = np.array([[1, 0, aL], [-1, 0, aR], [0, 1, aT], [0, -1, aB], [0, 0, 1.0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)
