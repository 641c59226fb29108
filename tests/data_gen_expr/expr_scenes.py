"""Hand-built and random scene graphs for the expression-engine tests.

The synthetic camera looks along world +y from y = -1: camera-frame x is world x
(left/right) and the depth along the table is world y + 1 (front/behind).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gcmp.data_gen.scene_graph import Camera, SceneGraph, SceneObject

CAMERA = Camera(width=224, height=224, fovy=45.0, intrinsics=(200.0, 200.0, 112.0, 112.0),
                world_to_camera=tuple(float(v) for v in np.eye(4).ravel()), position=(0.0, -1.0, 0.5))

# name -> (category, facts); shapes have category "shape" and no facts.
ASSETS = {
    "block": ("shape", ()), "cylinder": ("shape", ()), "sphere": ("shape", ()), "bowl": ("shape", ()),
    "star": ("shape", ()), "heart": ("shape", ()), "hexagon": ("shape", ()), "triangle": ("shape", ()),
    "ring": ("shape", ()), "letter_A": ("shape", ()), "L_block": ("shape", ()),
    "cup": ("container", ("holds_liquid", "for_drinking")), "bottle": ("container", ("holds_liquid", "for_drinking")),
    "apple": ("fruit", ("edible",)), "banana": ("fruit", ("edible",)),
    "hammer": ("tool", ("drives_nails",)), "screwdriver": ("tool", ("fixes_screws",)),
    "knife": ("utensil", ("can_cut",)), "spoon": ("utensil", ("for_stirring",)),
    "book": ("stationery", ("for_reading",)), "pen": ("stationery", ("for_writing", "magnetic")),
}
COLORS = ("red", "green", "blue", "yellow", "purple", "orange", "pink", "cyan", "white", "black", "brown", "gray")
TEXTURES = ("plain", "stripes", "polka_dot", "checker", "swirl", "wood", "granite")


def obj(i: int, name: str, color: str, x: float, y: float, *, texture: str = "plain", size: str = "small",
        referable: bool = True) -> SceneObject:
    """One object at world (x, y) on the table."""
    category, facts = ASSETS[name]
    return SceneObject(
        id=i, name=name, shape=name, color=color, texture=texture, size=size, category=category,
        facts=facts, position=(x, y, 0.02), yaw=0.0, cam_position=(x, 0.3, y + 1.0),
        bbox=(10.0, 10.0, 20.0, 20.0) if referable else None, point=(15.5, 15.5) if referable else None,
        visible_pixels=100 if referable else 3, referable=referable)


def graph(*objects: SceneObject) -> SceneGraph:
    """A scene graph of `objects` (ids must be 0..n-1 in order)."""
    assert [o.id for o in objects] == list(range(len(objects)))
    return SceneGraph(objects=tuple(objects), camera=CAMERA)


def random_graph(rng: np.random.Generator, max_objects: int = 10) -> SceneGraph:
    """A random scene: 3..max_objects objects, mostly plain, a few not referable."""
    n = int(rng.integers(3, max_objects + 1))
    names = sorted(ASSETS)
    objects = []
    for i in range(n):
        texture = TEXTURES[0] if rng.random() < 0.5 else TEXTURES[int(rng.integers(1, len(TEXTURES)))]
        o = obj(i, names[int(rng.integers(len(names)))], COLORS[int(rng.integers(len(COLORS)))],
                float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.2, 0.2)), texture=texture,
                size="small" if rng.random() < 0.5 else "large", referable=bool(rng.random() < 0.9))
        if objects and rng.random() < 0.1:  # now and then stacked on the previous object
            below = objects[-1]
            o = dataclasses.replace(o, position=(below.position[0], below.position[1], below.position[2] + 0.04),
                                    cam_position=below.cam_position)
        objects.append(o)
    return graph(*objects)
