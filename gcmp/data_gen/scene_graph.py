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

A dataset row (`writer.scene_row`) stores the graph; `SceneGraph.from_row` reads it
back, so a stored program or `resolve()` can be run on any row.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from typing import Any

import yaml

from gcmp.errors import GcmpError


@lru_cache(maxsize=1)
def square_profile_shapes() -> frozenset[str]:
    """Shapes whose outline seen from above is square (`gcmp/data_gen/assets/profiles.yaml`); the rest
    are round (`SceneObject.profile`)."""
    data = yaml.safe_load(resources.files("gcmp.data_gen").joinpath("assets/profiles.yaml").read_text())
    return frozenset(str(s) for s in data["square"])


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
    def profile(self) -> str:
        """The outline seen from above, "square" or "round" (VIMA-Bench's profile; `square_profile_shapes`)."""
        return "square" if self.shape in square_profile_shapes() else "round"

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

    @classmethod
    def from_row(cls, row: dict[str, Any]) -> SceneGraph:
        """The scene graph a dataset row stores: the inverse of `writer.scene_row`.

        Needs the row's `objects`, `camera`, `width`, `height` and `meta` (images are not
        read). Values come back as the row stores them (float32); `cam_position`, which rows
        do not store, is recomputed from `position` and the camera, so programs give the
        answers they gave when the row was written (the generator asks nothing within
        `expressions.spatial_margin` of a tie). An invisible object's `[0, 0, 0, 0]` box and
        `[0, 0]` point read back as None.
        """
        from gcmp.data_gen.camera import to_camera_frame

        cam = row["camera"]
        camera = Camera(
            width=int(row["width"]), height=int(row["height"]), fovy=float(cam["fovy"]),
            intrinsics=tuple(float(v) for v in cam["intrinsics"]),  # type: ignore[arg-type]
            world_to_camera=tuple(float(v) for v in cam["world_to_camera"]),
            position=tuple(float(v) for v in cam["position"]),  # type: ignore[arg-type]
        )
        positions = [tuple(float(v) for v in o["position"]) for o in row["objects"]]
        in_camera = to_camera_frame(camera, positions) if positions else []
        objects = []
        for i, (o, position) in enumerate(zip(row["objects"], positions)):
            if int(o["id"]) != i:
                raise GcmpError(f"scene {row.get('scene_id')}: object {i} has id {o['id']} (ids must be 0..n-1)")
            visible = int(o["visible_pixels"]) > 0
            objects.append(SceneObject(
                id=i, name=o["name"], shape=o["shape"], color=o["color"], texture=o["texture"], size=o["size"],
                category=o["category"], facts=tuple(o["facts"]), position=position,  # type: ignore[arg-type]
                yaw=float(o["yaw"]), cam_position=tuple(float(v) for v in in_camera[i]),  # type: ignore[arg-type]
                bbox=tuple(float(v) for v in o["bbox"]) if visible else None,  # type: ignore[arg-type]
                point=tuple(float(v) for v in o["point"]) if visible else None,  # type: ignore[arg-type]
                visible_pixels=int(o["visible_pixels"]), referable=bool(o["referable"]),
            ))
        meta = row.get("meta")
        return cls(objects=tuple(objects), camera=camera,
                   meta=json.loads(meta) if isinstance(meta, str) and meta else dict(meta or {}))
