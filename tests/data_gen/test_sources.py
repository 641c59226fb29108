"""Scene sources: the ramp_lite task suite's scenes as a dataset source, mixed with random scenes."""

from __future__ import annotations

import io
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from PIL import Image

from gcmp.config import from_dict
from gcmp.data_gen.cli import main
from gcmp.data_gen.config import DataConfig
from gcmp.data_gen.generate import source_plan, split_plan, split_rules
from gcmp.errors import ConfigError, run_cli

REPO = Path(__file__).resolve().parents[2]
SUITE_CONFIG = REPO / "configs" / "data" / "ramp_suite.yaml"
DEFAULT_CONFIG = REPO / "configs" / "data" / "default.yaml"
MIX_CONFIG = REPO / "configs" / "data" / "mix.yaml"


def _rows(folder: Path) -> list[dict]:
    return [r for f in sorted((folder / "data").glob("*.parquet")) for r in pq.read_table(f).to_pylist()]


@pytest.fixture(scope="module")
def mixed(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("mix") / "ds"
    code = run_cli(main, ["generate", "--config", str(MIX_CONFIG), "--out", str(out), "--num-scenes", "8",
                          "--seed", "2", "--no-progress", "scenes_per_chunk=4", "render.width=64", "render.height=64",
                          "expressions.per_scene=3", "sources={random: 0.5, ramp_suite: 0.5}"])
    assert code == 0
    return out


def test_suite_scenes_are_the_environments_first_frames(mixed):
    from ramp_lite.env import TabletopEnv
    from ramp_lite.tasks import load_suite

    rows = _rows(mixed)
    suite_rows = [r for r in rows if json.loads(r["meta"]).get("source") == "ramp_suite"]
    assert len(suite_rows) == 4 and len(rows) == 8
    assert {r["split"] for r in suite_rows} <= {"train", "val", "test_suite"}
    suite = load_suite()
    assert {json.loads(r["meta"])["task"] for r in suite_rows} <= set(suite.level_tasks("L1"))
    with TabletopEnv(suite.config.env, suite.catalogue) as env:
        for row in suite_rows[:2]:
            meta = json.loads(row["meta"])
            episode = suite.episode(meta["task"], meta["episode_seed"])
            env.reset(episode.scene)
            obs = env.observe()
            stored = np.asarray(Image.open(io.BytesIO(row["image"]["bytes"])))
            # the env's image size and pixels, not the data config's render settings (64 px)
            assert stored.shape == obs.image.shape == (224, 224, 3)
            assert (stored == obs.image).all()
            assert [o["bbox"] for o in row["objects"]] == [list(o.bbox) if o.bbox else [0.0] * 4
                                                            for o in obs.graph.objects]
            assert meta["episode_seed"] >= 2**63  # never an episode `ramp-lite run` plays
    random_rows = [r for r in rows if "source" not in json.loads(r["meta"])]
    assert all(r["width"] == 64 for r in random_rows)
    from gcmp.data_gen.catalogue import Catalogue

    builtin = set(Catalogue.load().assets)  # random scenes keep to the config's own catalogue
    assert {o["name"] for r in random_rows for o in r["objects"]} <= builtin
    # the suite's own assets are categories of the dataset; its L3 objects appear in no training scene
    categories = {c["name"] for c in json.loads((mixed / "annotations" / "train.json").read_text())["categories"]}
    assert {"square", "pallet", "three_sided_rectangle", "line", "letter_R"} <= categories
    train = [o["name"] for r in rows if r["split"] in ("train", "val") for o in r["objects"]]
    assert not set(train) & suite.held_out_assets


def test_mix_shares_are_exact_and_random_plans_unchanged():
    cfg = from_dict(DataConfig, {"num_scenes": 40, "seed": 3, "sources": {"random": 0.7, "ramp_suite": 0.3}})
    assert Counter(source_plan(cfg)) == {"random": 28, "ramp_suite": 12}
    plan = split_plan(cfg)
    assert {s for s, src in zip(plan, source_plan(cfg)) if src == "ramp_suite"} <= {"train", "val", "test_suite"}
    # A config with random scenes only keeps the split order it had before sources existed.
    legacy = ["train", "train", "train", "train", "test_l3_objects", "val", "train", "train", "train", "train",
              "test_l2_combos", "train", "train", "train", "train", "test", "test", "train", "train", "train",
              "test_l4_templates", "train", "train", "train", "train", "train", "train", "val", "train", "train",
              "test_l2_combos", "train", "train", "train", "train", "train", "train", "train", "train", "train"]
    assert split_plan(from_dict(DataConfig, {"num_scenes": 40, "seed": 3})) == legacy


def test_suite_scenes_avoid_held_out_objects_and_combos():
    from gcmp.data_gen.expressions import ExpressionEngine
    from gcmp.data_gen.sources import dataset_catalogue
    from ramp_lite.scene_source import SuiteScenes

    cfg = from_dict(DataConfig, {"sources": {"ramp_suite": 1.0}, "ramp_suite": {"tasks": ["visual_manipulation"]},
                                 "splits": {"heldout_objects": ["block", "star"], "heldout_combos": [["heart", "red"]]}})
    catalogue = dataset_catalogue(cfg)
    rules = split_rules(cfg, catalogue, ExpressionEngine().template_ids())["train"]
    source = SuiteScenes(cfg, catalogue)
    try:
        for k in range(4):
            graph = source.render(np.random.default_rng(k), rules).graph
            assert not {o.name for o in graph.objects} & {"block", "star"}
            assert ("heart", "red") not in {(o.name, o.color) for o in graph.objects}
    finally:
        source.close()


def test_task_weights_draw_the_suite_tasks_as_often_as_they_say():
    from gcmp.data_gen.expressions import ExpressionEngine
    from gcmp.data_gen.sources import dataset_catalogue
    from ramp_lite.scene_source import SuiteScenes, task_draws

    assert task_draws(["a", "b", "c"], {}) is None
    assert task_draws(["a", "b", "c"], {"b": 3}).tolist() == [1.0, 4.0, 5.0]
    with pytest.raises(ConfigError, match="'ramp_suite.task_weights'"):
        task_draws(["a", "b"], {"a": 0, "b": 0})
    cfg = from_dict(DataConfig, {"sources": {"ramp_suite": 1.0},
                                 "ramp_suite": {"tasks": ["visual_manipulation", "rotate"],
                                                "task_weights": {"visual_manipulation": 0}}})
    catalogue = dataset_catalogue(cfg)
    rules = split_rules(cfg, catalogue, ExpressionEngine().template_ids())["train"]
    source = SuiteScenes(cfg, catalogue)
    try:
        assert {source.render(np.random.default_rng(k), rules).meta["task"] for k in range(3)} == {"rotate"}
    finally:
        source.close()


def _suite_source(**suite):
    from gcmp.data_gen.expressions import ExpressionEngine
    from gcmp.data_gen.sources import dataset_catalogue
    from ramp_lite.scene_source import SuiteScenes

    cfg = from_dict(DataConfig, {"sources": {"ramp_suite": 1.0}, "ramp_suite": {"tasks": ["visual_manipulation"], **suite}})
    catalogue = dataset_catalogue(cfg)
    return SuiteScenes(cfg, catalogue), split_rules(cfg, catalogue, ExpressionEngine().template_ids())["train"]


def test_moved_scenes_show_objects_where_the_robot_put_them():
    from ramp_lite.env import TabletopEnv
    from ramp_lite.tasks import load_suite

    moved, rules = _suite_source(moved=1.0, max_moves=2)
    scenes, contained = [], 0
    try:
        for k in range(6):
            scenes.append(moved.render(np.random.default_rng(k), rules))
            env = moved.env  # left in the state the scene shows
            contained += sum(env.container_of(i) is not None for i in range(env.num_objects) if not env.is_container(i))
        again = moved.render(np.random.default_rng(0), rules)
    finally:
        moved.close()
    assert (again.image == scenes[0].image).all()  # same seed, same moves, same pixels
    assert sorted(s.meta["moves"] for s in scenes) == [1, 1, 1, 1, 1, 2]  # 1 to max_moves actions, each carrying
    assert contained >= 1  # some object was put into a container (none starts in one in this task)
    suite = load_suite()
    with TabletopEnv(suite.config.env, suite.catalogue) as env:
        for scene in scenes:
            env.reset(suite.episode("visual_manipulation", scene.meta["episode_seed"]).scene)
            first = env.observe()
            assert not (first.image == scene.image).all()  # not the episode's first frame
            # the boxes are those of the moved state
            assert [o.bbox for o in scene.graph.objects] != [o.bbox for o in first.graph.objects]
            assert sum(env.container_of(i) is not None for i in range(env.num_objects)) == 0
        first_only, rules = _suite_source(moved=0.0)
        try:
            plain = first_only.render(np.random.default_rng(0), rules)
        finally:
            first_only.close()
        # no moves: the same episode's first frame, and no `moves` in the meta
        assert "moves" not in plain.meta and plain.meta["episode_seed"] == scenes[0].meta["episode_seed"]
        env.reset(suite.episode("visual_manipulation", plain.meta["episode_seed"]).scene)
        assert (plain.image == env.observe().image).all()


def test_moved_share_and_most_moves_are_kept():
    half, rules = _suite_source(moved=0.5, max_moves=1)
    try:
        moves = [half.render(np.random.default_rng(k), rules).meta["moves"] for k in range(8)]
    finally:
        half.close()
    assert set(moves) == {0, 1}  # some scenes first frames, the others after exactly one action


def test_into_sends_every_move_into_a_container_or_none():
    """`ramp_suite.into`: at 1 each scene's carried object lies in a container afterwards (the task
    starts with none in one), at 0 no object does, with the same episodes drawn."""
    counts = {}
    for into in (1.0, 0.0):
        source, rules = _suite_source(moved=1.0, max_moves=1, into=into)
        try:
            counts[into] = []
            for k in range(5):
                scene = source.render(np.random.default_rng(k), rules)
                env = source.env
                counts[into].append((scene.meta["episode_seed"], scene.meta["moves"],
                                     sum(env.container_of(i) is not None for i in range(env.num_objects)
                                         if not env.is_container(i))))
        finally:
            source.close()
    assert [c[:2] for c in counts[1.0]] == [c[:2] for c in counts[0.0]]  # the same episodes and actions
    assert [c[2] for c in counts[1.0]] == [c[1] for c in counts[1.0]] and sum(c[1] for c in counts[1.0]) >= 3
    assert [c[2] for c in counts[0.0]] == [0] * 5


@pytest.mark.parametrize("override, key", [
    ("ramp_suite.tasks_file=no/such/tasks.yaml", "ramp_suite.tasks_file"),
    ("sources.ramp_suite=-0.5", "sources.ramp_suite"),
    ("sources.fancy=1", "sources.fancy"),
    ("ramp_suite.tasks=[spatial, juggling]", "ramp_suite.tasks[1]"),
    ("ramp_suite.task_weights={spatial: -1}", "ramp_suite.task_weights.spatial"),
    ("ramp_suite.task_weights={juggling: 2}", "ramp_suite.task_weights.juggling"),  # not a task drawn
    ("ramp_suite.fractions={train: 0.5, test: 0.5}", "ramp_suite.fractions.test"),
    ("ramp_suite.moved=1.5", "ramp_suite.moved"),
    ("ramp_suite.max_moves=0", "ramp_suite.max_moves"),
    ("ramp_suite.into=-0.1", "ramp_suite.into"),
    ("splits.heldout_objects=[pentagon, orange]", "splits.heldout_objects"),  # the suite's L3 objects missing
    # an object or a combination the suite's L1-L4 episodes show: the planner would ask for it
    ("splits.heldout_objects=[letter_R, diamond, hexagon, star, pallet, pan, pentagon]", "splits.heldout_objects[6]"),
    ("splits.heldout_combos=[[arch, red], [block, green]]", "splits.heldout_combos[1]"),
])
def test_bad_source_config_is_one_line_error_and_writes_nothing(tmp_path, capsys, override, key):
    out = tmp_path / "ds"
    code = run_cli(main, ["generate", "--config", str(SUITE_CONFIG), "--out", str(out), "--num-scenes", "4",
                          "--no-progress", override])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and f"'{key}'" in err, err
    assert not out.exists()
