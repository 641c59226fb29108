"""The one place that knows the camera math (pinhole, OpenCV convention).

Camera frame: x right, y down, z forward along the optical axis. Pixels: origin at
the image's top-left corner, `u = fx * X / Z + cx`, `v = fy * Y / Z + cy`, where
pixel edges are at integers (the centre of column c is c + 0.5). Depth means Z,
the distance along the optical axis (what `SceneRenderer` returns as `depth`).
MuJoCo cameras look along their -z axis with y up; `mujoco_quat` converts.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from gcmp.data_gen.scene_graph import Camera


def intrinsics(fovy_deg: float, width: int, height: int) -> tuple[float, float, float, float]:
    """`(fx, fy, cx, cy)` of a camera with vertical field of view `fovy_deg` and square pixels."""
    fy = 0.5 * height / math.tan(math.radians(fovy_deg) / 2)
    return fy, fy, width / 2.0, height / 2.0


def look_at(eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """The 4x4 world-to-camera matrix of a camera at `eye` looking at `target` (OpenCV frame)."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the view direction is parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rot = np.stack([x, y, z])  # rows: camera axes in world coordinates
    w2c = np.eye(4)
    w2c[:3, :3] = rot
    w2c[:3, 3] = -rot @ eye
    return w2c


def make_camera(width: int, height: int, fovy_deg: float, eye: Sequence[float], target: Sequence[float]) -> Camera:
    """A `Camera` label for an image of `width` x `height` seen from `eye` towards `target`."""
    w2c = look_at(eye, target)
    return Camera(
        width=int(width),
        height=int(height),
        fovy=float(fovy_deg),
        intrinsics=tuple(float(v) for v in intrinsics(fovy_deg, width, height)),  # type: ignore[arg-type]
        world_to_camera=tuple(float(v) for v in w2c.ravel()),
        position=tuple(float(v) for v in eye),  # type: ignore[arg-type]
    )


def world_to_camera(camera: Camera) -> np.ndarray:
    """The camera's 4x4 world-to-camera matrix."""
    return np.asarray(camera.world_to_camera, float).reshape(4, 4)


def to_camera_frame(camera: Camera, points: np.ndarray) -> np.ndarray:
    """World points (N, 3) in the camera frame (N, 3)."""
    w2c = world_to_camera(camera)
    return np.asarray(points, float) @ w2c[:3, :3].T + w2c[:3, 3]


def project(camera: Camera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels `(N, 2)` and depths `(N,)` of world points `(N, 3)`."""
    cam = to_camera_frame(camera, np.atleast_2d(points))
    fx, fy, cx, cy = camera.intrinsics
    z = cam[:, 2]
    uv = np.stack([fx * cam[:, 0] / z + cx, fy * cam[:, 1] / z + cy], axis=1)
    return uv, z


def unproject(camera: Camera, pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """World points `(N, 3)` at pixels `(N, 2)` with depths (Z along the optical axis) `(N,)`."""
    uv = np.atleast_2d(np.asarray(pixels, float))
    z = np.asarray(depth, float).reshape(-1)
    fx, fy, cx, cy = camera.intrinsics
    cam = np.stack([(uv[:, 0] - cx) / fx * z, (uv[:, 1] - cy) / fy * z, z], axis=1)
    w2c = world_to_camera(camera)
    return (cam - w2c[:3, 3]) @ w2c[:3, :3]


def pixel_to_world(camera: Camera, depth_image: np.ndarray, pixel: Sequence[float]) -> np.ndarray:
    """The world point seen at `pixel` `(x, y)` of a rendered depth image (HxW, metres)."""
    col = min(max(int(pixel[0]), 0), depth_image.shape[1] - 1)
    row = min(max(int(pixel[1]), 0), depth_image.shape[0] - 1)
    return unproject(camera, np.array([pixel], float), np.array([depth_image[row, col]]))[0]


def mujoco_quat(w2c: np.ndarray) -> np.ndarray:
    """The MuJoCo camera orientation (w, x, y, z) for an OpenCV world-to-camera matrix."""
    # MuJoCo's camera axes are OpenCV's with y and z negated.
    c2w = w2c[:3, :3].T @ np.diag([1.0, -1.0, -1.0])
    return _mat_to_quat(c2w)


def _mat_to_quat(m: np.ndarray) -> np.ndarray:
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2 * math.sqrt(tr + 1)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2 * math.sqrt(1 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2 * math.sqrt(1 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2 * math.sqrt(1 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)
