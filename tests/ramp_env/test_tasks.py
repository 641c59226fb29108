"""The task suite: VIMA-Bench's tasks and levels, episodes, success checks (a success and a failure
per task), oracles, and task-file errors."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest
import yaml

from gcmp.errors import ConfigError
from ramp_lite.api import Point
from ramp_lite.tasks import DEFAULT_SUITE, load_suite, sweep_goals

SUITE_YAML = yaml.safe_load(DEFAULT_SUITE.read_text())
TASKS = SUITE_YAML["tasks"]
VIMA_TASKS = {"visual_manipulation", "scene_understanding", "rotate", "rearrange", "rearrange_then_restore",
              "novel_adj", "novel_noun", "novel_adj_and_noun", "twist", "follow_motion", "follow_order",
              "sweep_without_exceeding", "sweep_without_touching", "same_texture", "same_shape",
              "manipulate_old_neighbor", "pick_in_order_then_restore"}
OURS = {"same_color", "interfering_manipulation", "spatial", "knowledge"}


def _first_level(name: str) -> str:
    return next(level for level, spec in SUITE_YAML["levels"].items() if name in spec["tasks"])


def test_suite_has_vima_benchs_tasks_and_ours(suite):
    assert set(suite.names) == VIMA_TASKS | OURS
    for name in suite.names:
        task = suite.task(name)
        assert task.description and task.templates
        assert all(len(t.enriched) >= 3 for t in task.templates)
    # VIMA-Bench's own prompt templates come first
    assert suite.task("same_texture").templates[0].plain == "Put all objects with the same texture as {base} into it."
    assert suite.task("rotate").templates[0].plain == "Rotate the {obj} {angle} degrees."


def test_episodes_are_deterministic_and_fill_the_template(suite):
    a, b = suite.episode("spatial", 3), suite.episode("spatial", 3)
    assert a.plain == b.plain and a.enriched == b.enriched and a.scene == b.scene
    assert suite.episode("spatial", 4).scene != a.scene
    assert suite.episode("spatial", 3, "L2").scene != a.scene
    assert "{" not in a.plain and "{" not in a.enriched
    assert a.slots["relation"] in a.plain and a.slots["anchor"] in a.enriched


@pytest.mark.parametrize("name", sorted(TASKS))
def test_oracle_solves_and_doing_nothing_fails(suite, env, name):
    episode = suite.episode(name, 0, _first_level(name))
    env.reset(episode.scene)
    ok, reason = suite.check(env, episode)
    assert not ok and reason  # the scene does not start solved
    assert suite.run_oracle(env, episode) == (True, None), name


def test_oracle_grips_a_letter_whose_mask_point_misses_it(suite, env):
    """novel_noun, L1 seed 4: the letter A's mask point lies where a vertical ray meets the table
    (the camera sees a side wall), and its centre is the hole of the A; the oracle grips the nearest
    spot on the letter instead."""
    episode = suite.episode("novel_noun", 4, "L1")
    env.reset(episode.scene)
    (target,) = episode.goal.into
    obj = env.observe().graph.by_id(target)
    assert env.surface(env.pixel_to_world(Point(*obj.point))[:2])[1] is None
    assert env.surface(env.poses()[target][0][:2])[1] is None
    assert suite.run_oracle(env, episode) == (True, None)


def _container(goal):
    return next(iter(goal.containers))


def test_distractor_moved_into_the_goal_fails(suite, env):
    episode = suite.episode("visual_manipulation", 0)
    suite.run_oracle(env, episode)
    goal = episode.goal
    distractor = next(i for i in range(env.num_objects) if i not in goal.into and not env.is_container(i))
    env.pick_place_world(env.poses()[distractor][0][:2], env.poses()[_container(goal)][0][:2])
    assert suite.check(env, episode) == (False, "a distractor was moved into a goal container")


def test_object_off_the_table_fails(suite, env):
    episode = suite.episode("visual_manipulation", 0)
    suite.run_oracle(env, episode)
    target = next(iter(episode.goal.into))
    body = env.model.body(f"obj{target}")
    env.data.qpos[env.model.jnt_qposadr[body.jntadr[0]]] = 0.9  # x = 0.9 m: off the table
    mujoco.mj_forward(env.model, env.data)
    assert suite.check(env, episode) == (False, "an object left the workspace")


def test_rotation_by_the_wrong_angle_fails(suite, env):
    episode = suite.episode("rotate", 0)
    (target, degrees), = episode.goal.rotate.items()
    assert degrees == -float(episode.slots["angle"])  # VIMA turns clockwise
    env.reset(episode.scene)
    env.rotate_world(env.poses()[target][0][:2], math.radians(-degrees))  # counter-clockwise instead
    ok, reason = suite.check(env, episode)
    assert not ok and reason.startswith("rotated by")


def test_object_away_from_its_place_in_the_goal_scene_fails(suite, env):
    episode = suite.episode("rearrange", 0)
    (target, xy), *_ = episode.goal.place.items()
    env.reset(episode.scene)
    env.pick_place_world(env.poses()[target][0][:2], (xy[0] + 0.06, xy[1]))
    assert suite.check(env, episode) == (False, "an object is not where the goal scene has it")


def test_rearranging_without_restoring_fails(suite, env):
    episode = suite.episode("rearrange_then_restore", 0)
    env.reset(episode.scene)
    for i, (goal, start) in episode.goal.visit.items():
        env.pick_place_world(env.poses()[i][0][:2], goal)
    assert suite.check(env, episode) == (False, "an object did not go through the shown places in order")


def test_stacking_one_move_short_fails(suite, env):
    episode = suite.episode("follow_order", 0)
    (obj, support, xy), _ = episode.goal.moves
    env.reset(episode.scene)
    env.pick_place_world(env.poses()[obj][0][:2], xy if support is None else env.poses()[support][0][:2])
    assert suite.check(env, episode) == (False, "the objects were not moved in the shown order")


def test_sweeping_across_the_line_or_too_many_fails(suite, env):
    episode = next(e for e in (suite.episode("sweep_without_exceeding", k) for k in range(20))
                   if len(e.goal.sweep.objects) > e.goal.sweep.count)
    sweep = episode.goal.sweep
    cx, cy, hx, hy = sweep.zone
    env.reset(episode.scene)  # straight to the back wall, over the line
    env.sweep_world(env.poses()[sweep.objects[0]][0][:2], (cx, cy + 0.8 * hy))
    assert suite.check(env, episode) == (False, "a swept object touched the line")
    env.reset(episode.scene)  # one block more than asked, each short of the line
    n = sweep.count + 1
    for i, goal in zip(sweep.objects[:n], sweep_goals(sweep.zone, sweep.line, n)):
        env.sweep_world(env.poses()[i][0][:2], goal, avoid=sweep.line)
    assert suite.check(env, episode) == (False, f"{n} objects swept into the zone instead of {sweep.count}")


def test_restore_out_of_order_fails(suite, env):
    episode = suite.episode("pick_in_order_then_restore", 0)
    (target, (first, second, start)), = episode.goal.sequence.items()
    env.reset(episode.scene)
    for c in (second, first, start):
        env.pick_place_world(env.poses()[target][0][:2], env.poses()[c][0][:2])
    assert suite.check(env, episode) == (False, "the containers were not visited in the asked order")


def _bad_suite(tmp_path, task: dict, **top) -> str:
    data = {"tasks": {"t": {"description": "x", "generator": "rotate", "templates": [{"plain": "a {obj}"}], **task}},
            **top}
    path = tmp_path / "tasks.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("task, top, key, message", [
    ({"generator": "nope"}, {}, r"tasks\.t\.generator", "unknown generator 'nope'"),
    ({"primitives": ["pick_place", "fly"]}, {}, r"tasks\.t\.primitives\[1\]", "unknown primitive 'fly'"),
    ({"templates": [{"plain": "rotate the {thing}"}]}, {}, r"tasks\.t\.templates\[0\]\.plain", "unknown slot '{thing}'"),
    ({"templates": [{"plain": "rotate the {obj"}]}, {}, r"tasks\.t\.templates\[0\]\.plain", "malformed template"),
    ({"templates": [{"plain": "rotate the {obj!r}"}]}, {}, r"tasks\.t\.templates\[0\]\.plain", "malformed slot"),
    ({"templates": [{"plain": "a {obj}", "enriched": ["b {angle}"]}]}, {}, r"enriched\[0\]", "uses slots"),
    ({"scene": {"relations": ["beside"]}}, {}, r"tasks\.t\.scene\.relations", "'beside'"),
    ({"scene": {"distractors": [3, 1]}}, {}, r"tasks\.t\.scene\.distractors", "empty or negative"),
    ({"scene": {"objects": ["star"]}}, {"levels": {"L3": {"description": "x", "tasks": ["t"],
                                                          "held_out_objects": ["star"]}}},
     r"tasks\.t\.scene\.objects\[0\]", "held out for level L3"),
    ({}, {"levels": {"L5": {"description": "x", "tasks": ["t"]}}}, r"levels\.L5", "unknown level"),
    ({}, {"levels": {"L1": {"description": "x", "tasks": ["nope"]}}}, r"levels\.L1\.tasks\[0\]", "unknown task"),
])
def test_task_file_errors_name_the_task_and_field(tmp_path, task, top, key, message):
    with pytest.raises(ConfigError, match=rf"{key}.*{message}"):
        load_suite(_bad_suite(tmp_path, task, **top))


def test_prompt_pictures_show_their_own_scenes(suite, env):
    """VIMA's pictures (here rearrange's goal scene) are rendered by the episode's camera; the text form
    gives each object's pixel in that picture."""
    episode = suite.episode("rearrange", 1)
    pictures = suite.part_images(env, episode)
    assert list(pictures) == ["scene"] and pictures["scene"].shape == (224, 224, 3)
    env.reset(episode.scene)
    assert not np.array_equal(pictures["scene"], env.get_image())
    for i, xy in episode.goal.place.items():
        seen = [o for o in episode.parts["scene"].objects if (o.x, o.y) == xy]
        assert len(seen) == 1 and seen[0].asset == episode.scene.spec.objects[i].asset
    pixels = [tuple(map(int, m)) for m in re.findall(r"at \((\d+), (\d+)\)", episode.plain)]
    assert len(pixels) == len(episode.goal.place) and all(0 <= u < 224 and 0 <= v < 224 for u, v in pixels)
