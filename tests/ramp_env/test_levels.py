"""VIMA-Bench's levels: what each changes in the scenes, the held-out objects, the codebase at L4,
`ramp-lite run --level` and its Table-1 layout, task-file errors before any model is loaded."""

from __future__ import annotations

import json
import re

import pytest

from gcmp.errors import run_cli
from ramp_lite import cli
from ramp_lite.codebase import load_codebase
from ramp_lite.runner import level_codebase

L4 = {"sweep_without_touching", "novel_adj_and_noun", "follow_motion", "same_texture"}


def test_levels_follow_vima_benchs_partitions(suite):
    assert suite.levels == ["L1", "L2", "L3", "L4"]
    assert set(suite.level_tasks("L4")) == L4
    seen = set(suite.level_tasks("L1"))
    assert not seen & L4 and set(suite.level_tasks("L2")) == seen
    assert set(suite.level_tasks("L3")) < seen and "sweep_without_exceeding" not in suite.level_tasks("L3")
    assert suite.held_out_assets == {"letter_R", "diamond", "hexagon", "star", "pallet", "pan"}


def test_each_level_changes_the_scenes_as_vima_does(suite):
    task = suite.task("visual_manipulation").scene
    held_out = suite.held_out_assets
    for seed in range(3):
        looks = {}
        for level in ("L1", "L2", "L3"):
            episode = suite.episode("visual_manipulation", seed, level)
            (target, box), = episode.goal.into.items()
            objects = episode.scene.spec.objects
            looks[level] = objects[target], objects[box]
            if level != "L3":
                assert not {o.asset for o in objects} & held_out  # never seen outside L3
        (t1, b1), (t2, b2), (t3, b3) = looks["L1"], looks["L2"], looks["L3"]
        assert t1.color in task.colors and b1.color in task.container_colors
        assert t2.color in task.container_colors and b2.color in task.colors  # L2: looks swapped
        assert t3.asset in held_out and b3.asset in held_out  # L3: held-out object and container


def test_the_codebase_at_l4_has_no_demonstration_of_its_tasks(suite):
    codebase = load_codebase()
    assert L4 <= set(codebase.tasks)
    at_l4 = level_codebase(suite, "L4", codebase)
    assert not L4 & set(at_l4.tasks) and len(at_l4) < len(codebase)
    assert level_codebase(suite, "L1", codebase) is codebase
    assert sum(p.distractor for p in at_l4) == sum(p.distractor for p in codebase)


def test_no_demonstration_shows_a_held_out_object(suite):
    words = {suite.catalogue.assets[a].shape.lower() for a in suite.held_out_assets}
    for program in load_codebase():
        text = " ".join(program.example.values()).lower()
        assert not any(re.search(rf"\b{re.escape(w)}\b", text) for w in words), program.id


def test_run_by_level_writes_the_table_1_layout(tmp_path):
    """L4 through the real CLI: same_texture is composed from the same_shape demonstration's slots and
    novel_adj_and_noun from novel_adj once its made-up names are put in."""
    out = tmp_path / "run"
    assert cli.main(["run", "--perceptor", "oracle", "--generator", "template", "--episodes", "1", "--level", "L4",
                     "--only", "same_texture,novel_adj_and_noun", "--variants", "plain", "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    summary = data["summary"]["plain"]
    assert list(summary["levels"]) == ["L4"] and summary["levels"]["L4"]["episodes"] == 2
    assert summary["levels"]["L4"]["average"] == 1.0, [e["error"] for e in data["episodes"]]
    assert {e["level"] for e in data["episodes"]} == {"L4"}
    assert not any(d.startswith(("same_texture", "novel_adj_and_noun")) for e in data["episodes"]
                   for d in e["demonstrations"])
    md = (out / "results.md").read_text()
    assert "| perceptor | planner | instructions | L4 | avg |" in md
    assert "| oracle | template | plain | 100.0 (n=2) | **100.0** |" in md


def test_oracle_policies_by_level(tmp_path):
    out = tmp_path / "oracle"
    assert cli.main(["run", "--policy", "oracle", "--episodes", "1", "--level", "L2,L3", "--only", "rotate",
                     "--out", str(out)]) == 0
    summary = json.loads((out / "results.json").read_text())["summary"]["plain"]
    assert {lv: v["average"] for lv, v in summary["levels"].items()} == {"L2": 1.0, "L3": 1.0}


@pytest.mark.parametrize("args, message", [(["--level", "L7"], "unknown level 'L7'"),
                                           (["--tasks", "BAD"], "tasks.t.primitives[0]': unknown primitive 'fly'")])
def test_bad_level_or_task_file_is_one_line_before_any_model(tmp_path, monkeypatch, capsys, args, message):
    bad = tmp_path / "bad.yaml"
    bad.write_text("tasks:\n  t: {description: x, generator: rotate, primitives: [fly], templates: [{plain: 'a {obj}'}]}\n")
    args = [str(bad) if a == "BAD" else a for a in args]

    def no_model(*a, **k):
        raise AssertionError("a model was loaded before the task file was checked")

    monkeypatch.setattr("ramp_lite.planner.load_encoder", no_model)
    monkeypatch.setattr("ramp_lite.perceptors.make_perceptor", no_model)
    code = run_cli(cli.main, ["run", "--episodes", "1", "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and len(err.splitlines()) == 1
