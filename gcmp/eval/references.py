"""Ground truth for scoring: one `RefTruth` per referring expression.

Scoring needs only the COCO annotation file of a split (`annotations/<split>.json`,
see docs/dataset_format.md): image sizes, the referable objects' boxes and masks,
and the `refs` list. Images are never decoded, so any perceptor's prediction file
can be scored quickly from files alone.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from gcmp.data_gen.reader import load_coco
from gcmp.errors import GcmpError


@dataclass(frozen=True)
class RefTruth:
    """What a correct answer to one expression is.

    `target_boxes` are `[x1, y1, x2, y2]` pixels; `target_masks` holds one COCO RLE dict
    (`size`, `counts`) per target, or `None` where masks were not stored.
    """

    scene_id: str
    expression_index: int
    text: str
    type: str
    relation: str
    split: str
    width: int
    height: int
    target_boxes: tuple[tuple[float, float, float, float], ...]
    target_masks: tuple[dict | None, ...] = ()

    @property
    def key(self) -> tuple[str, int]:
        """`(scene_id, expression_index)`, how predictions find this expression."""
        return (self.scene_id, self.expression_index)

    @property
    def group(self) -> str:
        """The paper's Table 6 grouping: `simple` or `complex` (everything else)."""
        return "simple" if self.type == "simple" else "complex"


def truth_from_coco(coco: dict, split: str) -> list[RefTruth]:
    """Build `RefTruth`s from a split's COCO annotation dict (with its `refs` list)."""
    for key in ("images", "annotations", "refs"):
        if key not in coco:
            raise GcmpError(f"COCO annotations of split '{split}' have no '{key}' list")
    images = {img["id"]: img for img in coco["images"]}
    anns = {ann["id"]: ann for ann in coco["annotations"]}
    truths = []
    for ref in coco["refs"]:
        image = images.get(ref["image_id"])
        if image is None:
            raise GcmpError(f"split '{split}': ref {ref.get('ref_id')} names unknown image_id {ref['image_id']}")
        boxes, masks = [], []
        for ann_id in ref["ann_ids"]:
            ann = anns.get(ann_id)
            if ann is None:
                raise GcmpError(f"split '{split}': ref {ref.get('ref_id')} names unknown annotation {ann_id}")
            x, y, w, h = (float(v) for v in ann["bbox"])
            boxes.append((x, y, x + w, y + h))
            seg = ann.get("segmentation")
            masks.append(seg if isinstance(seg, dict) and seg.get("counts") else None)
        truths.append(
            RefTruth(
                scene_id=image["file_name"],
                expression_index=int(ref["expression_index"]),
                text=ref["text"],
                type=ref["type"],
                relation=ref["relation"],
                split=split,
                width=int(image["width"]),
                height=int(image["height"]),
                target_boxes=tuple(boxes),
                target_masks=tuple(masks),
            )
        )
    return truths


def load_truth(data_dir: str | os.PathLike, split: str) -> list[RefTruth]:
    """Ground truth of every expression of `split` in the dataset at `data_dir`."""
    return truth_from_coco(load_coco(data_dir, split), split)
