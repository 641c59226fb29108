"""The scene graph: what the renderer measured about a scene, and what expressions run on.

The scene sampler and renderer produce a `SceneGraph`; the expression engine reads
it and never looks at pixels. Coordinates:

- `position`: world frame, metres, z up, table top at z = 0 (after physics settled).
- `cam_position`: camera frame in the OpenCV convention (x right, y down, z forward
  along the optical axis), metres. "left of" compares `cam_position[0]`; "behind"
  (farther from the viewer) compares depth along the table, see `ground_depth`.
- `bbox`: tight visible ("modal") box in pixels `[x1, y1, x2, y2]`, pixel edges, so
  `x2 - x1` is the box width in pixels (x2, y2 exclusive). `None` when not visible.
- `point`: a pixel `[x, y]` inside the visible mask (the distance-transform maximum,
  at the pixel centre: column + 0.5, row + 0.5).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class SceneObject:
    """One object of a rendered scene with its attributes and measured labels."""

    id: int
    name: str
    shape: str
    color: str
    texture: str
    size: str
    category: str
    facts: tuple[str, ...]
    position: tuple[float, float, float]
    yaw: float
    cam_position: tuple[float, float, float]
    bbox: tuple[float, float, float, float] | None
    point: tuple[float, float] | None
    visible_pixels: int
    referable: bool

    @property
    def ground_depth(self) -> float:
        """Distance from the camera along the table (larger = farther = "behind")."""
        return float(self.cam_position[2])


@dataclass(frozen=True)
class Camera:
    """Pinhole camera of a rendered image (OpenCV convention)."""

    width: int
    height: int
    fovy: float
    intrinsics: tuple[float, float, float, float]  # fx, fy, cx, cy in pixels
    world_to_camera: tuple[float, ...]  # 4x4 row-major, OpenCV camera frame
    position: tuple[float, float, float]  # camera centre in world frame


@dataclass(frozen=True)
class SceneGraph:
    """All objects of a scene (referable or not) and the camera that saw them."""

    objects: tuple[SceneObject, ...]
    camera: Camera
    meta: dict = field(default_factory=dict)

    @property
    def referable(self) -> tuple[SceneObject, ...]:
        """Objects visible enough to be referred to."""
        return tuple(o for o in self.objects if o.referable)

    def by_id(self, object_id: int) -> SceneObject:
        """The object with id `object_id`."""
        return self.objects[object_id]
