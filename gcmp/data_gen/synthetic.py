"""A synthetic dataset in the real format, without rendering: flat colored rectangles.

For tests of training, evaluation and tools that read datasets, and for trying a
perceptor without MuJoCo. It goes through the real writer, so its files are exactly
what `gcmp-data generate` writes, only with simpler scenes and expressions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcmp.data_gen.programs import dumps, run_program
from gcmp.data_gen.scene_graph import Camera, SceneGraph, SceneObject
from gcmp.data_gen.writer import SPLITS, finalize_dataset, scene_row, write_chunk

_COLORS = {"red": (220, 40, 40), "green": (40, 180, 60), "blue": (40, 80, 220), "yellow": (230, 210, 40)}
_SHAPES = ("block", "cylinder")


def _scene(index: int, seed: int, size: int, split: str):
    rng = np.random.default_rng([seed, index])
    image = np.full((size, size, 3), 128, np.uint8)
    objects, masks = [], []
    cells = rng.permutation(9)[: int(rng.integers(2, 5))]
    cell = size // 3
    for obj_id, c in enumerate(cells):
        color = str(rng.choice(list(_COLORS)))
        shape = str(rng.choice(_SHAPES))
        w, h = int(rng.integers(cell // 3, cell - 2)), int(rng.integers(cell // 3, cell - 2))
        x1 = int((c % 3) * cell + rng.integers(0, cell - w))
        y1 = int((c // 3) * cell + rng.integers(0, cell - h))
        image[y1 : y1 + h, x1 : x1 + w] = _COLORS[color]
        mask = np.zeros((size, size), bool)
        mask[y1 : y1 + h, x1 : x1 + w] = True
        masks.append(mask)
        position = (x1 / size - 0.5, 0.5 - y1 / size, 0.02)
        objects.append(
            SceneObject(
                id=obj_id, name=shape, shape=shape, color=color, texture="plain", size="small",
                category="shape", facts=(), position=position, yaw=0.0,
                cam_position=position,  # the camera below maps world to camera frame by the identity
                bbox=(float(x1), float(y1), float(x1 + w), float(y1 + h)),
                point=(x1 + w / 2, y1 + h / 2), visible_pixels=w * h, referable=True,
            )
        )
    camera = Camera(size, size, 45.0, (size * 1.2, size * 1.2, size / 2, size / 2), tuple(np.eye(4).ravel().tolist()), (0.0, -1.0, 1.0))
    graph = SceneGraph(tuple(objects), camera, {"synthetic": True})
    expressions = []
    for obj in objects:
        same = [o for o in objects if o.color == obj.color and o.shape == obj.shape]
        if len(same) == 1:
            expressions.append(dict(text=f"the {obj.color} {obj.shape}", type="simple", relation="color_shape",
                                    target_ids=[obj.id], template="simple_color_shape", program=""))
    left = min(objects, key=lambda o: o.bbox[0])
    expressions.append(dict(text="the leftmost object", type="spatial", relation="ordinal_left",
                            target_ids=[left.id], template="spatial_leftmost", program=""))
    color = objects[0].color
    expressions.append(dict(text=f"every {color} object", type="attribute", relation="all_color",
                            target_ids=[o.id for o in objects if o.color == color], template="attr_all_color", program=""))
    anchor = next((o for o in objects if sum(p.color == o.color and p.shape == o.shape for p in objects) == 1), None)
    if anchor is not None:  # a relation, with its program (so anchors can be read back)
        named = {"op": "unique", "in": {"op": "filter", "where": {"color": anchor.color, "shape": anchor.shape},
                                        "in": {"op": "scene"}}}
        program = {"op": "relate", "rel": "left_of", "anchor": named, "in": {"op": "scene"}}
        expressions.append(dict(text=f"all objects left of the {anchor.color} {anchor.shape}", type="spatial",
                                relation="left_of", target_ids=run_program(program, graph),
                                template="spatial_rel_all", program=dumps(program)))
    missing = [c for c in _COLORS if all(o.color != c for o in objects)]
    if missing:
        expressions.append(dict(text=f"the {missing[0]} sphere", type="simple", relation="color_shape",
                                target_ids=[], template="simple_color_shape", program=""))
    row = scene_row(scene_id=f"{seed}-{index:06d}", scene_index=index, split=split, image=image,
                    graph=graph, expressions=expressions, masks=masks)
    return row


def make_synthetic_dataset(out_dir: str | Path, num_scenes: int = 12, seed: int = 0, image_size: int = 96,
                           splits: tuple[str, ...] = SPLITS, rows_per_file: int = 1000) -> Path:
    """Write a synthetic dataset of `num_scenes` scenes, assigned round-robin to `splits`."""
    out_dir = Path(out_dir)
    rows = [_scene(i, seed, image_size, splits[i % len(splits)]) for i in range(num_scenes)]
    chunk = write_chunk(rows, out_dir, 0)
    config = {"synthetic": True, "seed": seed, "num_scenes": num_scenes, "image_size": image_size}
    categories = [(s, "shape") for s in _SHAPES]
    finalize_dataset(out_dir, [chunk], config=config, categories=categories, rows_per_file=rows_per_file)
    chunk.unlink()
    chunk.parent.rmdir()
    return out_dir
