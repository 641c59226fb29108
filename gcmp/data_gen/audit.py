"""`gcmp-data audit`: check a dataset folder against everything the generator promises.

Each check is one row of the report; any problem makes the audit fail (exit 1):

- integrity: every split has all its shards and the row counts the card lists (`reader.check_integrity`).
- schema: `config.yaml` loads, every shard has the columns and types of `writer.FEATURES`,
  scene ids are unique, a row's split is its file's, the PNG is `width` x `height`, object
  ids are 0..n-1.
- labels: boxes, points and masks agree: a visible object's box lies in the image with its
  point inside; an invisible one has the zero box and is not referable; `referable` is
  `visible_pixels >= render.min_visible_pixels`; a stored mask has `visible_pixels` pixels,
  that box and the point; the COCO file has the rows' boxes, texts and targets.
- programs: every stored program, run on the row's scene graph (`SceneGraph.from_row`),
  returns the stored targets, and they are referable.
- read-back: every text, read with the dataset's own templates, returns the stored targets.
- lexicon: no word of the dataset's catalogue and templates names two concepts
  (`lexicon.word_clashes`), and no stored object's shape is another one's category.
- wording: no singular wording for several targets, no "every thing", no "the same X as"
  an object without X, no color the object's name implies (`ExpressionEngine.wording_problem`,
  `program_problem`).

The dataset's `config.yaml` gives the templates, catalogue and thresholds the checks use.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gcmp.data_gen.lexicon import with_catalogue, word_clashes
from gcmp.data_gen.programs import run_program
from gcmp.data_gen.reader import check_integrity
from gcmp.data_gen.scene_graph import SceneGraph
from gcmp.data_gen.templates import default_word
from gcmp.data_gen.writer import LABEL_COLUMNS, SCHEMA, split_files
from gcmp.errors import GcmpError
from gcmp.io import read_json

EXAMPLES = 5  # problems shown per check


@dataclass
class Check:
    """One row of the audit: how many things were checked, and the problems found."""

    name: str
    description: str
    checked: int = 0
    problems: int = 0
    examples: list[str] = field(default_factory=list)

    def fail(self, where: str, why: str) -> None:
        """Record one problem at `where` ("" when `why` names the place itself)."""
        self.problems += 1
        if len(self.examples) < EXAMPLES:
            self.examples.append(f"{where}: {why}" if where else why)


@dataclass
class AuditReport:
    """Every check of one dataset folder."""

    data_dir: str
    checks: list[Check]

    @property
    def ok(self) -> bool:
        """True when no check found a problem."""
        return not any(c.problems for c in self.checks)

    def to_dict(self) -> dict[str, Any]:
        """The report as plain JSON-able data."""
        return {"data_dir": self.data_dir, "ok": self.ok,
                "checks": [{"name": c.name, "description": c.description, "checked": c.checked,
                            "problems": c.problems, "examples": c.examples} for c in self.checks]}

    def table(self) -> str:
        """The report as a text table, then the first problems of each check."""
        lines = [f"audit of {self.data_dir}", f"{'check':10s} {'checked':>9s} {'problems':>9s}  what"]
        for c in self.checks:
            lines.append(f"{c.name:10s} {c.checked:9d} {c.problems:9d}  {c.description}")
        for c in self.checks:
            lines += [f"  {c.name}: {e}" for e in c.examples]
        lines.append("OK: no problems" if self.ok else
                     f"FAILED: {sum(c.problems for c in self.checks)} problem(s)")
        return "\n".join(lines)


def _png_size(data: bytes) -> tuple[int, int] | None:
    if len(data) < 24 or data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        return None
    return struct.unpack(">II", data[16:24])


def _engine(data_dir: Path, checks: dict[str, Check]):
    """(the dataset's expression engine, render.min_visible_pixels) from its config.yaml; (None, None)
    when the config is missing or unreadable (a schema problem)."""
    from gcmp.config import load_config
    from gcmp.data_gen.sources import dataset_catalogue
    from gcmp.data_gen.config import DataConfig
    from gcmp.data_gen.expressions import ExpressionEngine

    path = data_dir / "config.yaml"
    checks["schema"].checked += 1
    if not path.is_file():
        checks["schema"].fail(path.name, "missing: the dataset's templates, catalogue and thresholds are unknown")
        return None, None
    try:
        cfg = load_config(DataConfig, path)
    except GcmpError as exc:
        checks["schema"].fail(path.name, str(exc))
        return None, None
    lexicon = checks["lexicon"]
    lexicon.checked += 1
    try:
        catalogue = dataset_catalogue(cfg)
    except GcmpError as exc:  # a name that is two concepts, or a user asset gone
        lexicon.fail("catalogue", str(exc))
        catalogue = None
    engine = ExpressionEngine(cfg.expressions, templates_path=cfg.templates_file)
    if catalogue is not None:
        clashes = word_clashes(with_catalogue(engine.base_vocab, catalogue), catalogue)
        for clash in clashes:
            lexicon.fail("catalogue and templates", clash)
        if not clashes:
            engine = ExpressionEngine(cfg.expressions, templates_path=cfg.templates_file, catalogue=catalogue)
    return engine, cfg.render.min_visible_pixels


def _check_objects(where: str, row: dict, min_pixels: int | None, labels: Check) -> None:
    from pycocotools import mask as mask_utils

    width, height = int(row["width"]), int(row["height"])
    for o in row["objects"]:
        labels.checked += 1
        at = f"{where} object {o['id']}"
        x1, y1, x2, y2 = o["bbox"]
        px, py = o["point"]
        if o["visible_pixels"] <= 0:
            if list(o["bbox"]) != [0, 0, 0, 0] or list(o["point"]) != [0, 0] or o["referable"]:
                labels.fail(at, "invisible but has a box, a point or is referable")
            continue
        if not (0 <= x1 < x2 <= width and 0 <= y1 < y2 <= height):
            labels.fail(at, f"box {list(o['bbox'])} is not a box inside the {width}x{height} image")
        elif not (x1 < px < x2 and y1 < py < y2):
            labels.fail(at, f"point {list(o['point'])} lies outside its box {list(o['bbox'])}")
        if min_pixels is not None and o["referable"] != (o["visible_pixels"] >= min_pixels):
            labels.fail(at, f"referable={o['referable']} with {o['visible_pixels']} visible pixels "
                            f"(render.min_visible_pixels = {min_pixels})")
        if o["mask"]:
            mask = mask_utils.decode({"size": [height, width], "counts": o["mask"].encode("ascii")}).astype(bool)
            rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
            box = [float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)] if len(rows) else None
            if int(mask.sum()) != o["visible_pixels"] or box != [float(v) for v in o["bbox"]]:
                labels.fail(at, f"mask ({int(mask.sum())} pixels, box {box}) disagrees with visible_pixels "
                                f"{o['visible_pixels']} and box {list(o['bbox'])}")
            elif 0 <= px < width and 0 <= py < height and not mask[int(py), int(px)]:
                labels.fail(at, f"point {list(o['point'])} is not on the mask")


def _check_coco(data_dir: Path, split: str, rows: dict[int, dict], labels: Check) -> None:
    try:  # read directly: the reader would refuse the whole folder when a shard is missing
        coco = read_json(data_dir / "annotations" / f"{split}.json", "annotation file")
    except GcmpError as exc:
        labels.fail("", str(exc))
        return
    labels.checked += 1
    anns = {a["id"]: a for a in coco.get("annotations", [])}
    images = {im["id"] for im in coco.get("images", [])}
    if images != {index + 1 for index in rows}:
        labels.fail(f"annotations/{split}.json", f"{len(images)} images for {len(rows)} rows")
    referable = sum(o["referable"] for row in rows.values() for o in row["objects"])
    if len(anns) != referable:
        labels.fail(f"annotations/{split}.json", f"{len(anns)} annotations for {referable} referable objects")
    for ref in coco.get("refs", []):
        row = rows.get(ref["image_id"] - 1)
        if row is None or ref["expression_index"] >= len(row["expressions"]):
            labels.fail(f"annotations/{split}.json ref {ref['ref_id']}", "refers to no expression of the rows")
            continue
        expr = row["expressions"][ref["expression_index"]]
        ids = [ref["image_id"] * 1000 + t for t in expr["target_ids"]]
        boxes = [row["objects"][t]["bbox"] for t in expr["target_ids"] if t < len(row["objects"])]
        coco_boxes = [anns[a]["bbox"] for a in ids if a in anns]
        boxes_ok = len(coco_boxes) == len(boxes) and all(
            [x, y, x + w, y + h] == list(b) for (x, y, w, h), b in zip(coco_boxes, boxes))
        if ref["text"] != expr["text"] or ref["ann_ids"] != ids or not boxes_ok:
            labels.fail(f"annotations/{split}.json ref {ref['ref_id']}",
                        f"text, targets or boxes differ from row {row['scene_id']} expression {ref['expression_index']}")


def audit(data_dir: str | Path) -> AuditReport:
    """Run every check on a dataset folder (see the module docstring)."""
    data_dir = Path(data_dir)
    checks = {name: Check(name, what) for name, what in [
        ("integrity", "every split's shards present, row counts as the card says"),
        ("schema", "config.yaml, columns and types, unique scene ids, splits, image sizes, object ids"),
        ("labels", "boxes, points, masks and referable agree; COCO file equals the rows"),
        ("programs", "stored programs re-run on SceneGraph.from_row give the stored targets"),
        ("read-back", "texts read back with the dataset's templates give the stored targets"),
        ("lexicon", "no word names two concepts (shape / category / fact)"),
        ("wording", "number agreement, 'same X as' an object with X, no implied color, no 'every thing'"),
    ]}
    if not (data_dir / "data").is_dir():
        raise GcmpError(f"{data_dir} is not a gcmp dataset folder (no data/ folder)")
    try:
        check_integrity(data_dir)
    except GcmpError as exc:
        checks["integrity"].fail("", str(exc))
    engine, min_pixels = _engine(data_dir, checks)
    seen_ids: set[str] = set()
    shapes: dict[str, str] = {}
    categories: dict[str, str] = {}
    splits = sorted({p.name.rsplit("-", 3)[0] for p in (data_dir / "data").glob("*-*-of-*.parquet")})
    checks["integrity"].checked = len(splits)
    for split in splits:
        rows: dict[int, dict] = {}
        for path in split_files(data_dir, split):
            try:
                parquet = pq.ParquetFile(path)
            except (pa.ArrowException, OSError) as exc:
                checks["schema"].fail(path.name, f"unreadable ({exc})")
                continue
            if parquet.schema_arrow.remove_metadata() != SCHEMA.remove_metadata():
                checks["schema"].fail(path.name, "columns or types differ from docs/dataset_format.md")
                continue
            for batch in parquet.iter_batches(batch_size=64, columns=[*LABEL_COLUMNS, "image"]):
                for row in batch.to_pylist():
                    _check_row(row, split, path.name, engine, min_pixels, seen_ids, shapes, categories, checks)
                    row.pop("image")
                    rows[int(row["scene_index"])] = row
        _check_coco(data_dir, split, rows, checks["labels"])
    for key in sorted(set(shapes) & set(categories)):
        checks["lexicon"].fail(f"scenes {shapes[key]} and {categories[key]}",
                               f"'{key}' is a shape in one and a category in the other")
    return AuditReport(str(data_dir), list(checks.values()))


def _check_row(row: dict, split: str, file: str, engine, min_pixels: int | None, seen_ids: set[str],
               shapes: dict[str, str], categories: dict[str, str], checks: dict[str, Check]) -> None:
    where = f"{file} scene {row['scene_id']}"
    schema = checks["schema"]
    schema.checked += 1
    if row["scene_id"] in seen_ids:
        schema.fail(where, "scene id appears twice")
    seen_ids.add(row["scene_id"])
    if row["split"] != split:
        schema.fail(where, f"row of split '{row['split']}' in a file of split '{split}'")
    if _png_size(row["image"]["bytes"] or b"") != (row["width"], row["height"]):
        schema.fail(where, f"image is not a {row['width']}x{row['height']} PNG")
    if [o["id"] for o in row["objects"]] != list(range(len(row["objects"]))):
        schema.fail(where, "object ids are not 0..n-1")
        return
    _check_objects(where, row, min_pixels, checks["labels"])
    for o in row["objects"]:
        shapes.setdefault(default_word(o["shape"]).lower(), row["scene_id"])
        if o["category"] != "shape":
            categories.setdefault(default_word(o["category"]).lower(), row["scene_id"])
    graph = SceneGraph.from_row(row)
    for k, expr in enumerate(row["expressions"]):
        at = f"{where} expression {k} '{expr['text']}'"
        targets = list(expr["target_ids"])
        checks["programs"].checked += 1
        try:
            answer = run_program(expr["program"], graph) if expr["program"] else None
        except (GcmpError, KeyError, IndexError, TypeError, ValueError) as exc:
            answer, why = None, f"program does not run ({exc})"
        else:
            why = "no program stored"
        if answer is None:
            checks["programs"].fail(at, why)
        elif answer != targets or not all(graph.by_id(i).referable for i in answer):
            checks["programs"].fail(at, f"program gives {answer}, stored targets {targets}")
        if engine is None:
            continue
        checks["read-back"].checked += 1
        read = engine.resolve(expr["text"], graph)
        if read != targets:
            checks["read-back"].fail(at, f"reads back as {read}, stored targets {targets}")
        checks["wording"].checked += 1
        problem = engine.wording_problem(expr["text"], len(targets), graph)
        if problem is None and answer is not None:  # a program that runs
            problem = engine.program_problem(expr["program"], graph)
        if problem is not None:
            checks["wording"].fail(at, problem)

