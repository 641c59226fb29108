"""Reading a gcmp dataset folder: splits as `datasets.Dataset`, COCO files, flat expression records.

Training, evaluation and ramp_lite read datasets only through this module, so a
missing folder, a missing split, a missing shard, a row count that differs from the
dataset card or a file without the required columns is one clear error that names
the path (`check_integrity` runs before anything is read).

Splits are memory-mapped, so memory does not grow with the dataset: the first read
of a parquet shard copies it, one batch at a time, into an uncompressed Arrow file
(the format `datasets` keeps its own cache in), and every later read maps that file.
A row is read from disk only when it is accessed and its image decoded only then.
The copies live in `DIR/.arrow/` (or under `$GCMP_ARROW_CACHE`, for a read-only
dataset folder), named by a fingerprint of the shard's size and parquet footer, so a
shard rewritten in place gets a new copy, and copies of older or deleted shards are removed.
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import datasets
import pyarrow as pa
import pyarrow.parquet as pq
from datasets.table import MemoryMappedTable, concat_tables

from gcmp.data_gen.writer import CARD, FEATURES, LABEL_COLUMNS, card_split_rows, shard_name, split_files
from gcmp.errors import GcmpError
from gcmp.io import atomic_path, read_json

REQUIRED_COLUMNS = ("scene_id", "scene_index", "split", "image", "width", "height", "objects", "expressions")
ARROW_DIR = ".arrow"
ARROW_CACHE_ENV = "GCMP_ARROW_CACHE"
_ARROW_FORMAT = b"gcmp-arrow-1"  # bump when the copy's layout changes
_BATCH_ROWS = 64

@dataclass(frozen=True)
class RefRecord:
    """One referring expression with its ground truth, flattened out of its scene row."""

    scene_id: str
    scene_index: int
    split: str
    expression_index: int
    text: str
    type: str
    relation: str
    template: str
    target_ids: tuple[int, ...]
    target_boxes: tuple[tuple[float, float, float, float], ...]
    target_points: tuple[tuple[float, float], ...]
    width: int
    height: int

    @property
    def key(self) -> tuple[str, int]:
        """(scene_id, expression_index): how predictions are matched to expressions."""
        return (self.scene_id, self.expression_index)


_SHARD = re.compile(r"(?P<split>.+)-(?P<index>\d{5})-of-(?P<count>\d{5})\.parquet")
_CHECKED: dict[Path, tuple] = {}  # folder -> the file state it last passed check_integrity in


def check_integrity(data_dir: str | Path) -> None:
    """Refuse a damaged dataset folder with a GcmpError that names what is missing or wrong.

    Every split must have all its shards `<split>-<i>-of-<n>.parquet` (i = 0..n-1, one n),
    and, where the dataset card (README.md) lists the splits' row counts, as many rows as
    the card says, and no split the card does not list. Every load path of this module runs
    it; a folder whose files have not changed since it last passed is not checked again.
    """
    data_dir = Path(data_dir)
    state = tuple((p.name, p.stat().st_mtime_ns, p.stat().st_size)
                  for p in sorted([*(data_dir / "data").glob("*.parquet"), *data_dir.glob(CARD)]))
    if _CHECKED.get(data_dir) == state:
        return
    shards: dict[str, dict[int, Path]] = {}
    counts: dict[str, set[int]] = {}
    for path in sorted((data_dir / "data").glob("*-of-*.parquet")):
        m = _SHARD.fullmatch(path.name)
        if m is None:
            continue
        shards.setdefault(m["split"], {})[int(m["index"])] = path
        counts.setdefault(m["split"], set()).add(int(m["count"]))
    for split, have in shards.items():
        if len(counts[split]) > 1:
            found = ", ".join(f"-of-{n:05d}" for n in sorted(counts[split]))
            raise GcmpError(f"{data_dir}/data: the shards of split '{split}' disagree on their count ({found}): "
                            "files of two different runs are mixed; regenerate the dataset")
        (n,) = counts[split]
        missing = [i for i in range(n) if i not in have]
        if missing:
            raise GcmpError(f"{data_dir}/data/{shard_name(split, missing[0], n)} is missing: split '{split}' has "
                            f"{len(have)} of its {n} shards; restore the file or regenerate the dataset")
        extra = [p.name for i, p in sorted(have.items()) if i >= n]
        if extra:
            raise GcmpError(f"{data_dir}/data/{extra[0]} does not belong: split '{split}' has {n} shards")
    expected = card_split_rows(data_dir)
    if expected is not None:
        for split in sorted(set(expected) | set(shards)):
            if split not in shards:
                raise GcmpError(f"{data_dir}/data has no shards of split '{split}', which the dataset card "
                                f"({CARD}) lists with {expected[split]} rows; restore them or regenerate the dataset")
            if split not in expected:
                raise GcmpError(f"{data_dir}/data has shards of split '{split}', which the dataset card ({CARD}) "
                                "does not list: files of another run?")
            rows = 0
            for path in shards[split].values():
                try:
                    rows += pq.ParquetFile(path).metadata.num_rows
                except (pa.ArrowException, OSError) as exc:
                    raise GcmpError(f"cannot read parquet file {path}: {exc}") from None
            if rows != expected[split]:
                raise GcmpError(f"{data_dir}: split '{split}' has {rows} rows in its {len(shards[split])} shard(s) "
                                f"but the dataset card ({CARD}) says {expected[split]}; regenerate the dataset")
    _CHECKED[data_dir] = state


def _check_dir(data_dir: str | Path) -> Path:
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise GcmpError(f"dataset folder not found: {data_dir}")
    if not (data_dir / "data").is_dir():
        raise GcmpError(f"{data_dir} is not a gcmp dataset: no data/ folder (run gcmp-data generate --out {data_dir})")
    check_integrity(data_dir)
    return data_dir


def available_splits(data_dir: str | Path) -> list[str]:
    """Split names present in a dataset folder, in canonical order."""
    from gcmp.data_gen.writer import SPLITS

    data_dir = _check_dir(data_dir)
    names = {p.name.rsplit("-", 3)[0] for p in (data_dir / "data").glob("*-*-of-*.parquet")}
    return [s for s in SPLITS if s in names] + sorted(names - set(SPLITS))


def _split_paths(data_dir: str | Path, split: str) -> list[Path]:
    data_dir = _check_dir(data_dir)
    files = split_files(data_dir, split)
    if not files:
        raise GcmpError(
            f"split '{split}' not found in {data_dir}/data (available: {', '.join(available_splits(data_dir)) or 'none'})"
        )
    return files


def _check_columns(path: Path, columns: Sequence[str] | None) -> pa.Schema:
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowException, OSError) as exc:
        raise GcmpError(f"cannot read parquet file {path}: {exc}") from None
    missing = [c for c in (columns or REQUIRED_COLUMNS) if c not in schema.names]
    if missing:
        raise GcmpError(f"{path} lacks required column(s) {', '.join(missing)}")
    return schema


def arrow_cache_dir(data_dir: str | Path) -> Path:
    """Where the memory-mapped Arrow copies of a dataset's shards live (see the module docstring)."""
    data_dir = Path(data_dir)
    root = os.environ.get(ARROW_CACHE_ENV)
    if not root:
        return data_dir / ARROW_DIR
    return Path(root) / hashlib.sha256(str(data_dir.resolve()).encode("utf-8")).hexdigest()[:16]


def _fingerprint(path: Path, schema: pa.Schema) -> str:
    """A key of a parquet file's content read from its size and footer (row groups, column sizes)."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            fh.seek(max(0, size - 8))
            tail = fh.read(8)
            footer_size = int.from_bytes(tail[:4], "little")
            if size < 12 or tail[4:] != b"PAR1" or footer_size > size - 12:
                raise GcmpError(f"corrupt parquet file {path}: no parquet footer")
            fh.seek(size - 8 - footer_size)
            footer = fh.read(footer_size)
    except OSError as exc:
        raise GcmpError(f"cannot read parquet file {path}: {exc}") from None
    digest = hashlib.sha256(_ARROW_FORMAT)
    for part in (str(size).encode(), footer, schema.to_string().encode("utf-8")):
        digest.update(part)
    return digest.hexdigest()[:20]


def _arrow_schema(schema: pa.Schema) -> pa.Schema:
    """The schema a shard is read with: gcmp's features (images decode to PIL) when it has only known columns."""
    if all(name in FEATURES for name in schema.names):
        return datasets.Features({name: FEATURES[name] for name in schema.names}).arrow_schema
    return schema


def _arrow_copy(path: Path, cache: Path) -> Path:
    """The Arrow copy of parquet shard `path` in `cache`, written on first use (batch by batch)."""
    schema = _arrow_schema(pq.read_schema(path))
    target = cache / f"{path.stem}.{_fingerprint(path, schema)}.arrow"
    if target.is_file():
        return target
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GcmpError(f"cannot write the Arrow copy of {path} into {cache} ({exc.strerror}); "
                        f"set {ARROW_CACHE_ENV} to a writable folder") from None
    try:
        with atomic_path(target) as tmp:
            parquet = pq.ParquetFile(path)
            with pa.OSFile(str(tmp), "wb") as sink, pa.ipc.new_stream(sink, schema) as writer:
                for batch in parquet.iter_batches(batch_size=_BATCH_ROWS):
                    writer.write_batch(batch.cast(schema))
    except (pa.ArrowException, OSError) as exc:
        raise GcmpError(f"corrupt parquet file {path}: {exc}") from None
    for old in cache.glob("*.arrow"):  # older copies of this shard, copies of shards no longer there
        if old != target and (old.name.startswith(path.stem + ".")
                              or not (path.parent / (old.name.split(".")[0] + ".parquet")).is_file()):
            old.unlink(missing_ok=True)
    return target


def load_split(data_dir: str | Path, split: str, columns: Sequence[str] | None = None) -> datasets.Dataset:
    """A split as a memory-mapped `datasets.Dataset` (rows read on access, images decode to PIL on access).

    `columns` limits what is returned (e.g. `LABEL_COLUMNS` to skip the images).
    """
    files = _split_paths(data_dir, split)
    for path in files:
        _check_columns(path, columns)
    cache = arrow_cache_dir(data_dir)
    table = concat_tables([MemoryMappedTable.from_file(str(_arrow_copy(path, cache))) for path in files])
    ds = datasets.Dataset(table, split=split)
    return ds.select_columns(list(columns)) if columns else ds


def load_coco(data_dir: str | Path, split: str) -> dict[str, Any]:
    """The COCO annotation dict (with `refs`) of a split."""
    return read_json(_check_dir(data_dir) / "annotations" / f"{split}.json", "annotation file")


def refs_from_row(row: dict[str, Any]) -> Iterator[RefRecord]:
    """The expressions of one scene row (with its `objects`) as `RefRecord`s."""
    objects = {o["id"]: o for o in row["objects"]}
    for k, expr in enumerate(row["expressions"]):
        ids = tuple(int(i) for i in expr["target_ids"])
        try:
            targets = [objects[i] for i in ids]
        except KeyError as exc:
            raise GcmpError(f"scene {row['scene_id']}: expression {k} targets unknown object id {exc}") from None
        yield RefRecord(
            scene_id=row["scene_id"],
            scene_index=int(row["scene_index"]),
            split=row["split"],
            expression_index=k,
            text=expr["text"],
            type=expr["type"],
            relation=expr["relation"],
            template=expr["template"],
            target_ids=ids,
            target_boxes=tuple(tuple(float(v) for v in t["bbox"]) for t in targets),
            target_points=tuple(tuple(float(v) for v in t["point"]) for t in targets),
            width=int(row["width"]),
            height=int(row["height"]),
        )


def iter_refs(source: datasets.Dataset | str | Path, split: str | None = None) -> Iterator[RefRecord]:
    """Every expression of a split, from a loaded split or from (data_dir, split)."""
    if isinstance(source, (str, Path)):
        if split is None:
            raise GcmpError("iter_refs(data_dir, split): the split name is required")
        source = load_split(source, split, columns=LABEL_COLUMNS)
    elif "image" in source.column_names:
        source = source.select_columns([c for c in source.column_names if c != "image"])
    for row in source:
        yield from refs_from_row(row)
