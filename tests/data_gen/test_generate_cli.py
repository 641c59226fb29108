"""End-to-end tests of `gcmp-data` through its real entry point: determinism, resume, shards, bad input."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import json
import shutil

import datasets
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO

from gcmp.data_gen import generate
from gcmp.data_gen.cli import main
from gcmp.data_gen.expressions import resolve
from gcmp.data_gen.programs import run_program
from gcmp.data_gen.reader import ARROW_DIR, load_split
from gcmp.data_gen.scene_graph import SceneGraph
from gcmp.data_gen.writer import SCHEMA, SPLITS, scene_row
from gcmp.errors import run_cli

REPO = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = REPO / "configs" / "data" / "default.yaml"
SLURM = REPO / "scripts" / "slurm"
SMALL = ["--num-scenes", "12", "--no-progress", "scenes_per_chunk=2", "render.width=96", "render.height=96",
         "expressions.per_scene=4"]


def _files(folder: Path) -> dict[str, bytes]:
    """Every file of a dataset folder, except the reader's Arrow copies (a cache, made when a split is read)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and ARROW_DIR not in p.relative_to(folder).parts}


def _generate(out: Path, *extra: str) -> int:
    return run_cli(main, ["generate", "--config", str(DEFAULT_CONFIG), "--out", str(out), "--seed", "5", *SMALL, *extra])


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "ds"
    assert _generate(out, "--workers", "1") == 0
    return out


def test_layout_loads_with_plain_libraries(reference):
    files = _files(reference)
    assert "README.md" in files and "preview.png" in files and "config.yaml" in files
    assert not (reference / ".work").exists()
    ds = datasets.load_dataset(str(reference))
    assert set(ds) == set(SPLITS)  # 12 scenes cover every split
    assert sum(len(ds[s]) for s in ds) == 12
    row = ds["train"][0]
    assert row["image"].size == (96, 96)
    referable = [o for o in row["objects"] if o["referable"]]
    assert referable and all(o["bbox"][2] > o["bbox"][0] for o in referable)
    for split in ds:
        coco = COCO(str(reference / "annotations" / f"{split}.json"))
        assert len(coco.getImgIds()) == len(ds[split])
    saved = yaml.safe_load((reference / "config.yaml").read_text())
    assert saved["seed"] == 5 and saved["render"]["width"] == 96


def test_workers_give_identical_bytes(reference, tmp_path, monkeypatch):
    updates = []

    class Recorded(generate.tqdm):
        def update(self, n=1):
            updates.append(n)
            return super().update(n)

    monkeypatch.setattr(generate, "tqdm", Recorded)
    out = tmp_path / "w2"
    args = ["generate", "--config", str(DEFAULT_CONFIG), "--out", str(out), "--seed", "5", "--workers", "2"]
    assert run_cli(main, args + [a for a in SMALL if a != "--no-progress"]) == 0
    assert _files(out) == _files(reference)
    assert updates == [1] * 12  # the bar moves once per scene, not per 2-scene chunk, with worker processes


def test_slurm_array_shards_then_merge_equal_single_run(reference, tmp_path):
    """scripts/slurm/*.sbatch as a 3-task SLURM array would run them, then the merge job: one run's bytes."""
    env = {**os.environ, "GCMP_DATA": f"{sys.executable} -m gcmp.data_gen.cli", "SLURM_ARRAY_TASK_COUNT": "3",
           "SLURM_ARRAY_TASK_MIN": "4"}
    run = tmp_path / "run"
    for task in (4, 5, 6):  # an array submitted as --array=4-6
        subprocess.run(["bash", str(SLURM / "generate_shard.sbatch"), str(run), "--config", str(DEFAULT_CONFIG),
                        "--seed", "5", *SMALL], env={**env, "SLURM_ARRAY_TASK_ID": str(task)}, check=True,
                       capture_output=True)
    parts = sorted(run.glob("part-*"))
    assert [p.name for p in parts] == ["part-0", "part-1", "part-2"]
    assert all(not (p / "data").exists() and len(list((p / ".work").glob("chunk-*"))) == 2 for p in parts)
    # A merge with a shard missing names the missing chunks.
    assert run_cli(main, ["merge", str(parts[0]), str(parts[2]), "--out", str(tmp_path / "partial")]) == 2
    subprocess.run(["bash", str(SLURM / "merge_shards.sbatch"), str(run)], env=env, check=True, capture_output=True)
    assert _files(run / "dataset") == _files(reference)


def test_resume_after_kill(reference, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "gcmp.data_gen.cli", "generate", "--config", str(DEFAULT_CONFIG), "--out", str(out),
           "--seed", "5", *SMALL, "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ})
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / ".work").glob("chunk-*.parquet"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = list((out / ".work").glob("chunk-*.parquet"))
    assert 2 <= len(done) < 6, "the kill should land in the middle of the run"
    assert _generate(out, "--workers", "1") == 2  # without --resume the folder is refused
    assert _generate(out, "--workers", "1", "--resume", "expressions.per_scene=3") == 2  # another config
    assert _generate(out, "--workers", "1", "--resume") == 0
    assert _files(out) == _files(reference)
    assert _generate(out, "--workers", "1", "--resume") == 0  # already complete: nothing changes
    assert _files(out) == _files(reference)
    saved = out / "config.yaml"  # a run made before a config key existed resumes with its default
    kept = saved.read_text()
    assert "size_twins: 0.0" in kept
    saved.write_text("".join(line for line in kept.splitlines(keepends=True) if "size_twins" not in line))
    assert _generate(out, "--workers", "1", "--resume") == 0
    saved.write_text(kept)
    assert _generate(out, "--workers", "1", "--resume", "render.width=64") == 2


def test_a_worker_that_dies_loses_nothing(reference, tmp_path):
    """A worker process killed mid-run (as a crash in native code would end it): new workers render
    the chunks not yet written, and the run ends with the bytes of an undisturbed one (not a hang)."""
    import psutil

    out = tmp_path / "crash"
    cmd = [sys.executable, "-m", "gcmp.data_gen.cli", "generate", "--config", str(DEFAULT_CONFIG), "--out", str(out),
           "--seed", "5", *SMALL, "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ})
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / ".work").glob("chunk-*.parquet")):
        time.sleep(0.05)
    try:
        workers = [c for c in psutil.Process(proc.pid).children() if "spawn_main" in " ".join(c.cmdline())]
        assert len(workers) == 2
        workers[0].send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=120)  # a lost chunk used to hang the run for ever
    finally:
        for p in [proc, *psutil.Process(proc.pid).children(recursive=True)] if proc.poll() is None else []:
            p.kill()
    assert proc.returncode == 0, err
    assert "a worker process died; starting new workers" in err
    assert _files(out) == _files(reference)


def test_preview_and_stats_commands(reference, tmp_path, capsys):
    png = tmp_path / "p.png"
    assert run_cli(main, ["preview", str(reference), "--out", str(png), "--num-scenes", "4"]) == 0
    assert png.stat().st_size > 1000
    capsys.readouterr()
    assert run_cli(main, ["stats", str(reference), "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["train"]["types"] and stats["train"]["readback_dropped"] >= 0
    # the dropped counts are the rows' meta summed, and the card says the same totals
    metas = [json.loads(m) for split in stats for m in load_split(reference, split, ["meta"])["meta"]]
    for key in ("readback_dropped", "wording_dropped"):
        assert sum(s[key] for s in stats.values()) == sum(m[key] for m in metas)
    card = (reference / "README.md").read_text()
    assert f"{sum(s['readback_dropped'] for s in stats.values())} rendered text(s) that read back" in card


def test_scene_graph_from_row_inverts_scene_row(reference):
    for row in load_split(reference, "train"):
        graph = SceneGraph.from_row(row)
        masks = [mask_utils.decode({"size": [row["height"], row["width"]], "counts": o["mask"].encode()}).astype(bool)
                 for o in row["objects"]]
        again = scene_row(scene_id=row["scene_id"], scene_index=row["scene_index"], split=row["split"],
                          image=np.asarray(row["image"]), graph=graph, expressions=row["expressions"], masks=masks)
        assert {k: v for k, v in again.items() if k != "image"} == {k: v for k, v in row.items() if k != "image"}
        assert SceneGraph.from_row(again) == graph
        for expr in row["expressions"]:  # stored programs and the engine's reading give the stored answer
            assert run_program(expr["program"], graph) == expr["target_ids"]
            assert resolve(expr["text"], graph) == expr["target_ids"]


def _audit(folder, capsys) -> tuple[int, dict]:
    capsys.readouterr()
    code = run_cli(main, ["audit", str(folder), "--json"])
    report = json.loads(capsys.readouterr().out)
    return code, {c["name"]: c for c in report["checks"]}


def _edit_rows(folder, edit):
    """Apply `edit(rows)` to the first shard that has an expression with several targets; rewrite it."""
    for shard in sorted((folder / "data").glob("*.parquet")):
        rows = pq.read_table(shard).to_pylist()
        if any(len(e["target_ids"]) > 1 for r in rows for e in r["expressions"]):
            edit(rows)
            pq.write_table(pa.Table.from_pylist(rows, schema=SCHEMA), shard)
            return
    raise AssertionError("no expression with several targets")


def _first_multi(rows):
    return next(e for r in rows for e in r["expressions"] if len(e["target_ids"]) > 1)


def _move_a_box(rows):
    obj = next(o for r in rows for o in r["objects"] if o["referable"])
    obj["bbox"] = [obj["bbox"][0] + 3, *obj["bbox"][1:]]


@pytest.mark.parametrize("damage, failing", [
    (lambda d: _edit_rows(d, lambda rows: _first_multi(rows)["target_ids"].pop()), {"programs", "read-back", "labels"}),
    (lambda d: _edit_rows(d, _move_a_box), {"labels"}),
    (lambda d: _edit_rows(d, lambda rows: _first_multi(rows).update(text="something I can read")),
     {"read-back", "wording", "labels"}),  # labels: the COCO file's ref has the old text
    (lambda d: next((d / "data").glob("val-*")).unlink(), {"integrity"}),
])
def test_audit_passes_a_generated_dataset_and_finds_each_damage(reference, tmp_path, capsys, damage, failing):
    code, checks = _audit(reference, capsys)
    assert code == 0 and all(c["problems"] == 0 for c in checks.values()), checks
    assert all(c["checked"] > 0 for c in checks.values())
    assert run_cli(main, ["audit", str(reference)]) == 0 and "OK: no problems" in capsys.readouterr().out
    folder = tmp_path / "damaged"
    shutil.copytree(reference, folder)
    damage(folder)
    code, checks = _audit(folder, capsys)
    assert code == 1
    assert {name for name, c in checks.items() if c["problems"]} == failing, checks
    assert all(c["examples"] for name, c in checks.items() if name in failing)


def test_a_clashing_user_asset_is_one_line_and_writes_nothing(tmp_path, capsys):
    extra = tmp_path / "crates.yaml"
    extra.write_text(yaml.safe_dump({"assets": {"crate": {
        "kind": "shape", "shape": "container", "parts": [{"box": [0.02, 0.02, 0.02]}]}}}))
    assert _generate(tmp_path / "o", f"catalogue_extra=[{extra}]") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "crates.yaml: asset 'crate': shape 'container' is already the category" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "extra, message",
    [
        (["bogus_key=1"], "config key 'bogus_key': unknown key"),
        (["scene.min_objects=9", "scene.max_objects=4"], "scene.min_objects"),
        (["scene.max_objects=400"], "scene"),
        (["splits.heldout_objects=[no_such_asset]"], "splits.heldout_objects[0]"),
        (["expressions.template_weights={spatial_on_tpo: 3}"], "'expressions.template_weights.spatial_on_tpo': unknown template"),
        (["expressions.template_weights={spatial_on_top: -3}"], "'expressions.template_weights.spatial_on_top': must be a number >= 0"),
    ],
)
def test_bad_config_is_one_line_and_writes_nothing(tmp_path, capsys, extra, message):
    out = tmp_path / "bad"
    assert _generate(out, *extra) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and len(err.splitlines()) == 1
    assert not out.exists() or not any(out.rglob("*.parquet"))


@pytest.mark.parametrize("extra, message", [
    (["--render-threads", "-3"], "--render-threads must be >= 1, got -3"),
    (["--num-shards", "0"], "--num-shards must be >= 1, got 0"),
    (["scene.max_objects=40"], "scene.max_objects': 40 objects cannot fit"),
])
def test_bad_flags_are_one_line_and_write_nothing(tmp_path, capsys, extra, message):
    out = tmp_path / "bad"
    assert _generate(out, *extra) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_an_output_path_that_is_not_a_writable_folder(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert _generate(a_file) == 2
    assert f"--out {a_file} is a file, not a folder" in capsys.readouterr().err
    assert _generate(a_file / "below") == 2  # a folder cannot be made under a file
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: cannot write to the output folder {a_file / 'below'}") and "\n" not in err


def test_a_failed_run_leaves_nothing_that_blocks_the_rerun(tmp_path, capsys, monkeypatch):
    from gcmp.data_gen.generate import SceneGenerator
    from gcmp.errors import GcmpError

    def fail(self, chunk, on_scene=None):
        raise GcmpError("scene 0: the renderer failed")

    out = tmp_path / "ds"
    with monkeypatch.context() as patch:
        patch.setattr(SceneGenerator, "chunk", fail)
        assert _generate(out, "--workers", "1") == 2
    assert "the renderer failed" in capsys.readouterr().err
    assert not out.exists()
    assert _generate(out, "--workers", "1", "--num-scenes", "2") == 0


def test_bad_user_asset_names_the_file(tmp_path, capsys):
    missing = tmp_path / "missing.yaml"
    missing.write_text(yaml.safe_dump({"assets": {"my_vase": {
        "kind": "object", "shape": "vase", "category": "container", "facts": ["holds_liquid"], "colors": ["blue"],
        "parts": [{"file": "vase.obj"}]}}}))
    assert _generate(tmp_path / "o1", f"catalogue_extra=[{missing}]") == 2
    assert "vase.obj" in capsys.readouterr().err
    (tmp_path / "vase.obj").write_text("this is not a mesh\n")
    assert _generate(tmp_path / "o2", f"catalogue_extra=[{missing}]") == 2
    assert "vase.obj" in capsys.readouterr().err
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o2").exists()


def test_empty_color_list_names_the_entry(tmp_path, capsys):
    extra = tmp_path / "colorless.yaml"
    extra.write_text(yaml.safe_dump({"assets": {"my_block": {
        "kind": "shape", "shape": "block", "colors": [], "parts": [{"box": [0.02, 0.02, 0.02]}]}}}))
    assert _generate(tmp_path / "o", f"catalogue_extra=[{extra}]") == 2
    err = capsys.readouterr().err
    assert "colorless.yaml" in err and "my_block" in err and "colors" in err
    assert not (tmp_path / "o").exists()


def test_built_in_defaults_generate_without_a_config_file(tmp_path):
    out = tmp_path / "defaults"
    assert run_cli(main, ["generate", "--out", str(out), "--num-scenes", "6", "--no-progress",
                          "render.width=64", "render.height=64", "expressions.per_scene=2"]) == 0
    assert len(datasets.load_dataset(str(out))) == 6
