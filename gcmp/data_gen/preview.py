"""Preview grid: sample images with one expression each and its target boxes drawn."""

from __future__ import annotations

import io
import textwrap
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from gcmp.data_gen.writer import SPLITS, iter_rows
from gcmp.io import atomic_path

TILE = 224
CAPTION_LINES = 3
LINE_HEIGHT = 12


def _font() -> ImageFont.ImageFont:
    return ImageFont.load_default()


def draw_boxes(image: Image.Image, boxes, color=(0, 255, 0), width: int = 2) -> Image.Image:
    """A copy of `image` with `[x1, y1, x2, y2]` pixel boxes outlined."""
    out = image.convert("RGB").copy()
    draw = ImageDraw.Draw(out)
    for x1, y1, x2, y2 in boxes:
        draw.rectangle([x1, y1, max(x1, x2 - 1), max(y1, y2 - 1)], outline=color, width=width)
    return out


def _tile(row: dict, expr_index: int) -> Image.Image:
    image = Image.open(io.BytesIO(row["image"]["bytes"])).convert("RGB")
    scale = TILE / max(image.size)
    objects = {o["id"]: o for o in row["objects"]}
    expr = row["expressions"][expr_index] if row["expressions"] else None
    boxes = [objects[i]["bbox"] for i in expr["target_ids"]] if expr else []
    image = draw_boxes(image, boxes)
    image = image.resize((round(image.width * scale), round(image.height * scale)), Image.Resampling.NEAREST)
    tile = Image.new("RGB", (TILE, TILE + CAPTION_LINES * LINE_HEIGHT + 6), "white")
    tile.paste(image, (0, 0))
    caption = f"[{row['split']}] " + (f"{expr['type']}: {expr['text']}" if expr else "(no expression)")
    if expr and not expr["target_ids"]:
        caption += " -> none"
    draw = ImageDraw.Draw(tile)
    for i, line in enumerate(textwrap.wrap(caption, width=36)[:CAPTION_LINES]):
        draw.text((3, TILE + 3 + i * LINE_HEIGHT), line, fill="black", font=_font())
    return tile


def preview_image(data_dir: str | Path, num_scenes: int = 12, columns: int = 4) -> Image.Image:
    """A grid of up to `num_scenes` scenes, taken round-robin from the splits, cycling expression types."""
    per_split = {}
    for split in SPLITS:
        rows = []
        for row in iter_rows(data_dir, split):
            rows.append(row)
            if len(rows) >= num_scenes:
                break
        if rows:
            per_split[split] = rows
    picked = []
    for i in range(num_scenes):
        for split, rows in per_split.items():
            if len(picked) < num_scenes and i < len(rows):
                picked.append(rows[i])
    tiles = []
    types = ["simple", "attribute", "spatial", "knowledge"]
    for i, row in enumerate(picked):
        want = types[i % len(types)]
        idx = next((k for k, e in enumerate(row["expressions"]) if e["type"] == want), 0)
        tiles.append(_tile(row, idx))
    if not tiles:
        return Image.new("RGB", (TILE, TILE), "white")
    rows_n = int(np.ceil(len(tiles) / columns))
    w, h = tiles[0].size
    grid = Image.new("RGB", (min(columns, len(tiles)) * w, rows_n * h), "white")
    for i, tile in enumerate(tiles):
        grid.paste(tile, ((i % columns) * w, (i // columns) * h))
    return grid


def write_preview(data_dir: str | Path, out_path: str | Path, num_scenes: int = 12) -> Path:
    """Write the preview grid PNG atomically."""
    out_path = Path(out_path)
    image = preview_image(data_dir, num_scenes=num_scenes)
    with atomic_path(out_path) as tmp:
        image.save(tmp, format="PNG")
    return out_path
