"""The dataset writer and reader, on a synthetic dataset written through the real writer."""

import json
import shutil
from pathlib import Path

import datasets
import pyarrow.parquet as pq
import pytest
from pycocotools.coco import COCO

from gcmp.data_gen import cli as data_cli
from gcmp.data_gen.reader import ARROW_CACHE_ENV, ARROW_DIR, available_splits, iter_refs, load_coco, load_split
from gcmp.data_gen.synthetic import make_synthetic_dataset
from gcmp.data_gen.writer import SPLITS
from gcmp.errors import GcmpError, run_cli
from gcmp.eval import cli as eval_cli
from gcmp.train import cli as train_cli

TINY_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "train" / "tiny_cpu.yaml"


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    return make_synthetic_dataset(tmp_path_factory.mktemp("synth"), num_scenes=18, seed=3, rows_per_file=2)


def test_plain_datasets_loads_every_split(synth):
    ds = datasets.load_dataset(str(synth))
    assert sorted(ds) == sorted(SPLITS)
    row = ds["train"][0]
    assert row["image"].size == (row["width"], row["height"])
    assert isinstance(row["objects"][0]["bbox"], list) and len(row["objects"][0]["bbox"]) == 4
    # rows_per_file=2 over 3 scenes per split: 2 shards named i-of-n
    assert sorted(p.name for p in (synth / "data").glob("train-*")) == [
        "train-00000-of-00002.parquet", "train-00001-of-00002.parquet"]


def test_coco_file_loads_and_matches_rows(synth):
    coco = COCO(str(synth / "annotations" / "test.json"))
    data = load_coco(synth, "test")
    rows = load_split(synth, "test")
    assert len(coco.getImgIds()) == len(rows)
    for ref in data["refs"]:
        row = next(r for r in rows if r["scene_index"] + 1 == ref["image_id"])
        expr = row["expressions"][ref["expression_index"]]
        assert expr["text"] == ref["text"]
        boxes = [coco.anns[a]["bbox"] for a in ref["ann_ids"]]
        objs = {o["id"]: o for o in row["objects"]}
        for (x, y, w, h), oid in zip(boxes, expr["target_ids"]):
            assert [x, y, x + w, y + h] == pytest.approx(objs[oid]["bbox"])


def test_iter_refs_flattens_targets(synth):
    refs = list(iter_refs(synth, "train"))
    assert refs and all(r.split == "train" for r in refs)
    assert any(not r.target_ids for r in refs)  # synthetic data has no-target expressions
    for r in refs:
        assert len(r.target_boxes) == len(r.target_ids)


def test_dataset_card_and_preview(synth):
    card = (synth / "README.md").read_text()
    assert card.startswith("---\ndataset_info:\n  splits:\n  - name: train\n") and "| train | 3 |" in card
    assert "configs:" not in card.split("\n---\n")[0]  # see test_plain_datasets_serves_each_folders_own_rows
    assert (synth / "preview.png").stat().st_size > 1000


def test_reader_errors_name_the_path(tmp_path, synth):
    with pytest.raises(GcmpError, match="dataset folder not found"):
        load_split(tmp_path / "nope", "train")
    with pytest.raises(GcmpError, match="split 'bogus' not found"):
        load_split(synth, "bogus")
    bad = tmp_path / "bad"
    (bad / "data").mkdir(parents=True)
    table = pq.read_table(next((synth / "data").glob("val-*")), columns=["scene_id", "split"])
    pq.write_table(table, bad / "data" / "val-00000-of-00001.parquet")
    assert available_splits(bad) == ["val"]
    with pytest.raises(GcmpError, match=r"lacks required column\(s\) scene_index"):
        load_split(bad, "val")
    (bad / "annotations").mkdir()
    (bad / "annotations" / "val.json").write_text("{broken")
    with pytest.raises(GcmpError, match="corrupt annotation file"):
        load_coco(bad, "val")


def test_expression_program_is_json_string(synth):
    row = load_split(synth, "val")[0]
    assert all(isinstance(e["program"], str) for e in row["expressions"])
    assert json.loads(row["meta"]) == {"synthetic": True}


def test_plain_datasets_serves_each_folders_own_rows(tmp_path):
    # every quick start writes .../data: two datasets in folders of that name, then one regenerated in
    # place, all loaded in one process with one cache
    cache = str(tmp_path / "cache")
    first, second = tmp_path / "run1" / "data", tmp_path / "run2" / "data"
    make_synthetic_dataset(first, num_scenes=6, seed=1)
    make_synthetic_dataset(second, num_scenes=6, seed=2)

    def scene_ids(folder):
        return datasets.load_dataset(str(folder), cache_dir=cache)["train"]["scene_id"]

    assert scene_ids(first) == ["1-000000"]
    assert scene_ids(second) == ["2-000000"]
    shutil.rmtree(first)
    make_synthetic_dataset(first, num_scenes=12, seed=3)
    assert scene_ids(first) == ["3-000000", "3-000006"]
    assert scene_ids(second) == ["2-000000"]
    # the card's row counts make plain datasets refuse a split with a shard gone, too
    make_synthetic_dataset(tmp_path / "run3" / "data", num_scenes=12, seed=4, rows_per_file=1)
    (tmp_path / "run3" / "data" / "data" / "train-00001-of-00002.parquet").unlink()
    with pytest.raises(datasets.exceptions.NonMatchingSplitsSizesError):
        scene_ids(tmp_path / "run3" / "data")


def _drop_last_row(path):
    table = pq.read_table(path)
    pq.write_table(table.slice(0, table.num_rows - 1), path)


def _retitle(card, split, new):
    card.write_text(card.read_text().replace(f"- name: {split}\n", f"- name: {new}\n", 1))


@pytest.mark.parametrize("damage, message", [
    (lambda d: (d / "data" / "train-00001-of-00002.parquet").unlink(),
     r"data/train-00001-of-00002.parquet is missing: split 'train' has 1 of its 2 shards"),
    (lambda d: shutil.copy(d / "data" / "val-00000-of-00002.parquet", d / "data" / "val-00002-of-00002.parquet"),
     r"data/val-00002-of-00002.parquet does not belong: split 'val' has 2 shards"),
    (lambda d: shutil.copy(d / "data" / "val-00000-of-00002.parquet", d / "data" / "val-00000-of-00003.parquet"),
     r"shards of split 'val' disagree on their count \(-of-00002, -of-00003\)"),
    (lambda d: _drop_last_row(d / "data" / "test-00001-of-00002.parquet"),
     r"split 'test' has 2 rows in its 2 shard\(s\) but the dataset card \(README.md\) says 3"),
    (lambda d: [p.unlink() for p in (d / "data").glob("test_l3_objects-*")],
     r"no shards of split 'test_l3_objects', which the dataset card \(README.md\) lists with 3 rows"),
    (lambda d: _retitle(d / "README.md", "val", "validation"),
     r"shards of split 'val', which the dataset card \(README.md\) does not list"),
])
def test_a_damaged_dataset_is_refused(tmp_path, synth, damage, message):
    folder = tmp_path / "ds"
    shutil.copytree(synth, folder)
    load_split(folder, "train")  # intact: loads
    damage(folder)
    with pytest.raises(GcmpError, match=message):
        load_split(folder, "val" if "train" in message else "train")
    with pytest.raises(GcmpError, match=message):
        load_coco(folder, "test")


def test_every_cli_refuses_a_dataset_with_a_missing_shard(tmp_path, synth, capsys):
    folder = tmp_path / "ds"
    shutil.copytree(synth, folder)
    predictions = tmp_path / "random.jsonl"
    assert run_cli(eval_cli.main, ["baseline", "--kind", "random", "--data", str(folder), "--out", str(predictions)]) == 0
    (folder / "data" / "train-00001-of-00002.parquet").unlink()
    capsys.readouterr()
    commands = [
        (data_cli.main, ["stats", str(folder)]),
        (eval_cli.main, ["baseline", "--kind", "random", "--data", str(folder), "--out", str(tmp_path / "b.jsonl")]),
        (eval_cli.main, ["score", "--predictions", str(predictions), "--data", str(folder),
                         "--out", str(tmp_path / "m.json")]),
        (train_cli.main, ["--config", str(TINY_CONFIG), f"data_dir={folder}", f"output_dir={tmp_path / 'run'}"]),
    ]
    for main, argv in commands:
        assert run_cli(main, argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "train-00001-of-00002.parquet is missing" in err, (argv, err)
    assert not (tmp_path / "run").exists()
def test_splits_are_memory_mapped_from_arrow_copies(tmp_path, monkeypatch):
    data = make_synthetic_dataset(tmp_path / "ds", num_scenes=6, seed=1, splits=("train",))
    monkeypatch.delenv(ARROW_CACHE_ENV, raising=False)
    ds = load_split(data, "train")
    copies = sorted((data / ARROW_DIR).glob("*.arrow"))
    assert [p.name.split(".")[0] for p in copies] == ["train-00000-of-00001"]
    assert [f["filename"] for f in ds.cache_files] == [str(copies[0])]  # rows come from the mapped file
    first = (ds[0]["scene_id"], ds[0]["expressions"][0]["text"], ds[0]["image"].size)
    assert load_split(data, "train", columns=["scene_id"]).column_names == ["scene_id"]
    assert sorted((data / ARROW_DIR).glob("*.arrow")) == copies  # read again: the same copy
    # the folder regenerated in place with other content: the new rows, the stale copy gone
    make_synthetic_dataset(tmp_path / "ds", num_scenes=6, seed=2, splits=("train",))
    again = load_split(data, "train")
    assert (again[0]["scene_id"], again[0]["expressions"][0]["text"]) != first[:2]
    assert again[0]["scene_id"] == datasets.load_dataset("parquet", data_files=str(data / "data" / "*.parquet"),
                                                         split="train")[0]["scene_id"]
    assert len(list((data / ARROW_DIR).glob("*.arrow"))) == 1 and not copies[0].exists()
    # elsewhere, for a read-only dataset folder; a location that cannot be made is a one-line error
    monkeypatch.setenv(ARROW_CACHE_ENV, str(tmp_path / "cache"))
    assert load_split(data, "train")[0]["scene_id"] == again[0]["scene_id"]
    assert len(list((tmp_path / "cache").rglob("*.arrow"))) == 1
    (tmp_path / "file").write_text("x")
    monkeypatch.setenv(ARROW_CACHE_ENV, str(tmp_path / "file"))
    with pytest.raises(GcmpError, match=ARROW_CACHE_ENV):
        load_split(data, "train")
