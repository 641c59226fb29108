"""Dataset writer: scene rows -> chunk files -> parquet shards, COCO files, card, preview.

Generation writes finished chunks (consecutive scene indices) to `DIR/.work/` one
file at a time, atomically; `finalize_dataset` turns the chunks into the final
layout of `docs/dataset_format.md`. Output depends only on the chunks' contents, so
it is byte-identical for any number of workers, and a merge of chunks made on
several machines equals a single run.
"""

from __future__ import annotations

import io
import json
import math
import shutil
from collections import Counter
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import datasets
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image

from gcmp import __version__
from gcmp.data_gen.scene_graph import SceneGraph
from gcmp.errors import GcmpError
from gcmp.io import atomic_path, atomic_write_json, atomic_write_text

SPLITS = ("train", "val", "test", "test_l2_combos", "test_l3_objects", "test_l4_templates")
WORK_DIR = ".work"
CARD = "README.md"
# Per-scene counts in `meta` of rendered texts the expression engine dropped (summed in the card).
DROP_COUNTS = ("readback_dropped", "wording_dropped")

_F32 = datasets.Value("float32")
FEATURES = datasets.Features(
    {
        "scene_id": datasets.Value("string"),
        "scene_index": datasets.Value("int64"),
        "split": datasets.Value("string"),
        "image": datasets.Image(),
        "width": datasets.Value("int32"),
        "height": datasets.Value("int32"),
        "objects": datasets.List(
            {
                "id": datasets.Value("int32"),
                "name": datasets.Value("string"),
                "shape": datasets.Value("string"),
                "color": datasets.Value("string"),
                "texture": datasets.Value("string"),
                "size": datasets.Value("string"),
                "category": datasets.Value("string"),
                "facts": datasets.List(datasets.Value("string")),
                "bbox": datasets.List(_F32, length=4),
                "point": datasets.List(_F32, length=2),
                "visible_pixels": datasets.Value("int32"),
                "referable": datasets.Value("bool"),
                "position": datasets.List(_F32, length=3),
                "yaw": _F32,
                "mask": datasets.Value("string"),
            }
        ),
        "expressions": datasets.List(
            {
                "text": datasets.Value("string"),
                "type": datasets.Value("string"),
                "relation": datasets.Value("string"),
                "target_ids": datasets.List(datasets.Value("int32")),
                "template": datasets.Value("string"),
                "program": datasets.Value("string"),
            }
        ),
        "camera": {
            "fovy": _F32,
            "intrinsics": datasets.List(_F32, length=4),
            "world_to_camera": datasets.List(_F32, length=16),
            "position": datasets.List(_F32, length=3),
        },
        "meta": datasets.Value("string"),
    }
)
SCHEMA = FEATURES.arrow_schema
LABEL_COLUMNS = [name for name in FEATURES if name != "image"]


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an HxWx3 uint8 image (deterministic for a given Pillow build).

    zlib level 1: 4x faster than level 6 for 7% larger files (measured at 224x224).
    """
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def mask_to_rle(mask: np.ndarray) -> str:
    """COCO RLE `counts` string of a boolean HxW mask."""
    from pycocotools import mask as mask_utils

    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return rle["counts"].decode("ascii")


def _expression_dict(expr: Any) -> dict[str, Any]:
    data = asdict(expr) if is_dataclass(expr) else dict(expr)
    program = data.get("program", "")
    return {
        "text": str(data["text"]),
        "type": str(data["type"]),
        "relation": str(data["relation"]),
        "target_ids": [int(i) for i in data["target_ids"]],
        "template": str(data["template"]),
        "program": program if isinstance(program, str) else json.dumps(program, sort_keys=True),
    }


def scene_row(
    *,
    scene_id: str,
    scene_index: int,
    split: str,
    image: np.ndarray,
    graph: SceneGraph,
    expressions: Sequence[Any],
    masks: Sequence[np.ndarray] | None = None,
    meta: dict | None = None,
) -> dict[str, Any]:
    """One dataset row (plain Python, PNG image embedded) in the format of docs/dataset_format.md."""
    height, width = image.shape[:2]
    objects = []
    for obj in graph.objects:
        objects.append(
            {
                "id": obj.id,
                "name": obj.name,
                "shape": obj.shape,
                "color": obj.color,
                "texture": obj.texture,
                "size": obj.size,
                "category": obj.category,
                "facts": list(obj.facts),
                "bbox": list(obj.bbox) if obj.bbox is not None else [0.0, 0.0, 0.0, 0.0],
                "point": list(obj.point) if obj.point is not None else [0.0, 0.0],
                "visible_pixels": int(obj.visible_pixels),
                "referable": bool(obj.referable),
                "position": list(obj.position),
                "yaw": float(obj.yaw),
                "mask": mask_to_rle(masks[obj.id]) if masks is not None else "",
            }
        )
    cam = graph.camera
    return {
        "scene_id": scene_id,
        "scene_index": int(scene_index),
        "split": split,
        "image": {"bytes": encode_png(image), "path": None},
        "width": int(width),
        "height": int(height),
        "objects": objects,
        "expressions": [_expression_dict(e) for e in expressions],
        "camera": {
            "fovy": float(cam.fovy),
            "intrinsics": list(cam.intrinsics),
            "world_to_camera": list(cam.world_to_camera),
            "position": list(cam.position),
        },
        "meta": json.dumps(meta if meta is not None else graph.meta, sort_keys=True),
    }


# --- chunks -------------------------------------------------------------------


def chunk_path(out_dir: str | Path, chunk_index: int) -> Path:
    """Where the chunk file of `chunk_index` lives inside a dataset folder."""
    return Path(out_dir) / WORK_DIR / f"chunk-{chunk_index:06d}.parquet"


def _write_table(table: pa.Table, path: Path) -> None:
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd", row_group_size=256, write_statistics=False)


def write_chunk(rows: Sequence[dict[str, Any]], out_dir: str | Path, chunk_index: int) -> Path:
    """Write the rows of one chunk atomically; returns its path."""
    path = chunk_path(out_dir, chunk_index)
    _write_table(pa.Table.from_pylist(list(rows), schema=SCHEMA), path)
    return path


def finished_chunks(out_dir: str | Path) -> dict[int, Path]:
    """Chunk index -> path for every complete chunk file in `out_dir`."""
    work = Path(out_dir) / WORK_DIR
    result = {}
    for path in sorted(work.glob("chunk-*.parquet")):
        try:
            result[int(path.stem.split("-")[1])] = path
        except ValueError:
            continue
    return result


def read_chunk(path: Path, columns: Sequence[str] | None = None) -> pa.Table:
    """A chunk file as an Arrow table (`columns` only); a corrupt file is a `GcmpError` naming it."""
    try:
        return pq.read_table(path, columns=list(columns) if columns else None, schema=SCHEMA)
    except (pa.ArrowException, OSError) as exc:
        raise GcmpError(f"corrupt chunk file {path}: {exc}; delete it and run again with --resume") from None


# --- finalize -----------------------------------------------------------------


def shard_name(split: str, index: int, count: int) -> str:
    """File name of one parquet shard of a split (the layout `datasets` recognises)."""
    return f"{split}-{index:05d}-of-{count:05d}.parquet"


def finalize_dataset(
    out_dir: str | Path,
    chunk_files: Sequence[Path],
    *,
    config: dict[str, Any],
    categories: Sequence[tuple[str, str]],
    rows_per_file: int = 1000,
    preview_scenes: int = 12,
) -> dict[str, Any]:
    """Write parquet shards, COCO files, card and preview from chunk files (in scene order).

    `categories` is the catalogue's (asset name, category) list, for COCO categories.
    Returns the statistics written into the dataset card.
    """
    out_dir = Path(out_dir)
    labels = pa.concat_tables([read_chunk(p, ["scene_index", "split"]) for p in chunk_files])
    split_counts = Counter(labels.column("split").to_pylist())
    splits = [s for s in SPLITS if split_counts.get(s)] + sorted(s for s in split_counts if s not in SPLITS)

    data_dir = out_dir / "data"
    if data_dir.exists():
        shutil.rmtree(data_dir)
    num_bytes: Counter = Counter()  # Arrow size of each split's rows, for the card
    for split in splits:
        count = max(1, math.ceil(split_counts[split] / rows_per_file))
        pending: list[pa.Table] = []
        pending_rows = 0
        shard = 0
        for path in chunk_files:
            table = read_chunk(path)
            mask = pa.compute.equal(table.column("split"), split)
            part = table.filter(mask)
            if part.num_rows == 0:
                continue
            pending.append(part)
            pending_rows += part.num_rows
            while pending_rows >= rows_per_file:
                merged = pa.concat_tables(pending)
                head = merged.slice(0, rows_per_file)
                _write_table(head, data_dir / shard_name(split, shard, count))
                num_bytes[split] += head.nbytes
                shard += 1
                rest = merged.slice(rows_per_file)
                pending, pending_rows = ([rest], rest.num_rows) if rest.num_rows else ([], 0)
        if pending_rows:
            last = pa.concat_tables(pending)
            _write_table(last, data_dir / shard_name(split, shard, count))
            num_bytes[split] += last.nbytes

    stats = {"version": __version__, "splits": {}}
    cat_ids = {name: i + 1 for i, (name, _) in enumerate(categories)}
    for split in splits:
        rows = read_label_rows(out_dir, split)
        coco = coco_from_rows(rows, categories, cat_ids)
        atomic_write_json(out_dir / "annotations" / f"{split}.json", coco)
        type_counts = Counter(ref["type"] for ref in coco["refs"])
        stats["splits"][split] = {
            "scenes": len(rows),
            "objects": sum(len(r["objects"]) for r in rows),
            "expressions": len(coco["refs"]),
            "no_target": sum(1 for ref in coco["refs"] if not ref["ann_ids"]),
            "multi_target": sum(1 for ref in coco["refs"] if len(ref["ann_ids"]) > 1),
            "types": {t: type_counts[t] for t in sorted(type_counts)},
            **drop_counts(r["meta"] for r in rows),
            "num_bytes": num_bytes[split],
        }
    atomic_write_text(out_dir / CARD, dataset_card(stats, config, splits))
    from gcmp.data_gen.preview import write_preview

    write_preview(out_dir, out_dir / "preview.png", num_scenes=preview_scenes)
    return stats


def drop_counts(metas: Iterable[str]) -> dict[str, int]:
    """The `DROP_COUNTS` summed over rows' `meta` JSON strings (0 where a row has none)."""
    totals = dict.fromkeys(DROP_COUNTS, 0)
    for meta in metas:
        values = json.loads(meta) if meta else {}
        for key in DROP_COUNTS:
            totals[key] += int(values.get(key, 0))
    return totals


def split_files(data_dir: str | Path, split: str) -> list[Path]:
    """The parquet shards of `split` in order."""
    return sorted((Path(data_dir) / "data").glob(f"{split}-*-of-*.parquet"))


def read_label_rows(data_dir: str | Path, split: str) -> list[dict[str, Any]]:
    """All rows of a split without the image column, as plain Python."""
    files = split_files(data_dir, split)
    if not files:
        return []
    return pa.concat_tables([pq.read_table(f, columns=LABEL_COLUMNS) for f in files]).to_pylist()


def coco_from_rows(
    rows: Iterable[dict[str, Any]], categories: Sequence[tuple[str, str]], cat_ids: dict[str, int]
) -> dict[str, Any]:
    """The COCO annotation dict (with `refs`) for label rows of one split."""
    images, annotations, refs = [], [], []
    extra_cats: dict[str, str] = {}
    for row in rows:
        image_id = int(row["scene_index"]) + 1
        images.append({"id": image_id, "file_name": row["scene_id"], "width": row["width"], "height": row["height"]})
        for obj in row["objects"]:
            if not obj["referable"]:
                continue
            if obj["name"] not in cat_ids:
                extra_cats.setdefault(obj["name"], obj["category"])
                cat_ids[obj["name"]] = len(cat_ids) + 1
            x1, y1, x2, y2 = obj["bbox"]
            ann = {
                "id": image_id * 1000 + obj["id"],
                "image_id": image_id,
                "category_id": cat_ids[obj["name"]],
                "bbox": [x1, y1, x2 - x1, y2 - y1],
                "area": float(obj["visible_pixels"]),
                "iscrowd": 0,
                "object_id": obj["id"],
            }
            if obj["mask"]:
                ann["segmentation"] = {"size": [row["height"], row["width"]], "counts": obj["mask"]}
            annotations.append(ann)
        for k, expr in enumerate(row["expressions"]):
            refs.append(
                {
                    "ref_id": image_id * 1000 + k,
                    "image_id": image_id,
                    "expression_index": k,
                    "text": expr["text"],
                    "type": expr["type"],
                    "relation": expr["relation"],
                    "template": expr["template"],
                    "ann_ids": [image_id * 1000 + t for t in expr["target_ids"]],
                }
            )
    cats = [{"id": cat_ids[name], "name": name, "supercategory": cat} for name, cat in categories]
    cats += [{"id": cat_ids[name], "name": name, "supercategory": cat} for name, cat in sorted(extra_cats.items())]
    return {
        "info": {"description": "gcmp referring-expression dataset", "version": __version__},
        "images": images,
        "annotations": annotations,
        "categories": cats,
        "refs": refs,
    }


def dataset_card(stats: dict[str, Any], config: dict[str, Any], splits: Sequence[str]) -> str:
    """The dataset card (README.md): a YAML header with each split's row count, then counts and config.

    The header has no `configs:` entry on purpose: with one, `datasets` caches the folder
    under its name and a hash of the file *patterns*, so a regenerated folder or another
    folder of the same name loads stale rows. Without it `datasets` finds the splits from
    `data/<split>-NNNNN-of-NNNNN.parquet` and keys its cache on the files themselves, and
    `dataset_info.splits` makes it refuse a split whose row count differs from the card's.
    """
    import yaml

    header = {
        "dataset_info": {
            "splits": [{"name": s, "num_bytes": int(stats["splits"][s]["num_bytes"]),
                        "num_examples": int(stats["splits"][s]["scenes"])} for s in splits],
        },
        "task_categories": ["object-detection"],
        "tags": ["referring-expression-comprehension", "robotics", "mujoco", "gcmp"],
    }
    types = sorted({t for s in stats["splits"].values() for t in s["types"]})
    lines = [
        "---",
        yaml.safe_dump(header, sort_keys=False).rstrip(),
        "---",
        "",
        "# gcmp referring-expression dataset",
        "",
        f"Generated by gcmp {stats['version']} (`gcmp-data generate`) from the config below, "
        f"seed {config.get('seed')}. Format: see gcmp's `docs/dataset_format.md`.",
        "",
        "```python",
        "import datasets",
        "ds = datasets.load_dataset('path/to/this/folder')",
        "```",
        "",
        "## Counts",
        "",
        "| split | scenes | objects | expressions | no-target | multi-target | " + " | ".join(types) + " |",
        "|---|---|---|---|---|---|" + "---|" * len(types),
    ]
    for split in splits:
        s = stats["splits"][split]
        cells = [split, s["scenes"], s["objects"], s["expressions"], s["no_target"], s["multi_target"]]
        cells += [s["types"].get(t, 0) for t in types]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    dropped = {key: sum(stats["splits"][s][key] for s in splits) for key in DROP_COUNTS}
    lines += [
        "",
        f"Every expression reads back through the engine's parser to its stored targets: "
        f"{dropped['readback_dropped']} rendered text(s) that read back to another answer and "
        f"{dropped['wording_dropped']} whose wording disagreed with the number of targets were dropped "
        "(`gcmp-data stats` per split; `gcmp-data audit` checks the files).",
        "",
        "![preview](preview.png)",
        "",
        "## Config",
        "",
        "```yaml",
        yaml.safe_dump(config, sort_keys=False).rstrip(),
        "```",
        "",
    ]
    return "\n".join(lines)


def card_split_rows(data_dir: str | Path) -> dict[str, int] | None:
    """Split -> row count from the dataset card's YAML header; None for a card without one.

    Raises GcmpError when the header is there but unreadable.
    """
    import yaml

    path = Path(data_dir) / CARD
    if not path.is_file():
        return None
    text = path.read_text(encoding="utf-8")
    if not text.startswith("---\n") or "\n---" not in text[4:]:
        return None
    try:
        header = yaml.safe_load(text[4:text.index("\n---", 3)]) or {}
        splits = header.get("dataset_info", {}).get("splits") if isinstance(header, dict) else None
        if splits is None:
            return None
        return {str(s["name"]): int(s["num_examples"]) for s in splits}
    except (yaml.YAMLError, AttributeError, KeyError, TypeError, ValueError) as exc:
        raise GcmpError(f"{path}: unreadable dataset card header ({exc!r})") from None


def iter_rows(data_dir: str | Path, split: str, columns: Sequence[str] | None = None) -> Iterator[dict[str, Any]]:
    """Rows of a split one at a time (images as PNG bytes), without loading the split whole."""
    for path in split_files(data_dir, split):
        parquet = pq.ParquetFile(path)
        for batch in parquet.iter_batches(batch_size=64, columns=list(columns) if columns else None):
            yield from batch.to_pylist()
