"""The task suite: loading, episodes, success checks (a success and a failure per task), oracles."""

from __future__ import annotations

import math

import mujoco
import pytest
import yaml

from gcmp.errors import ConfigError
from ramp_lite.tasks import DEFAULT_SUITE, load_suite

TASKS = yaml.safe_load(DEFAULT_SUITE.read_text())["tasks"]
REQUIRED = {"visual_manipulation", "rotate", "same_shape", "same_color", "same_texture", "manipulate_old_neighbor",
            "pick_in_order_then_restore", "interfering_manipulation", "spatial", "knowledge"}


def test_suite_has_every_task_with_paraphrases(suite):
    assert REQUIRED <= set(suite.names)
    for name in suite.names:
        task = suite.task(name)
        assert task.description and task.templates
        assert all(len(t.enriched) >= 3 for t in task.templates)


def test_episodes_are_deterministic_and_fill_the_template(suite):
    a, b = suite.episode("spatial", 3), suite.episode("spatial", 3)
    assert a.plain == b.plain and a.enriched == b.enriched and a.scene == b.scene
    assert suite.episode("spatial", 4).scene != a.scene
    assert "{" not in a.plain and "{" not in a.enriched
    assert a.slots["relation"] in a.plain and a.slots["anchor"] in a.enriched


@pytest.mark.parametrize("name", sorted(TASKS))
def test_oracle_solves_and_doing_nothing_fails(suite, env, name):
    for seed in (0, 1):
        episode = suite.episode(name, seed)
        env.reset(episode.scene)
        ok, reason = suite.check(env, episode)
        assert not ok and reason  # the scene does not start solved
        assert suite.run_oracle(env, episode) == (True, None), f"{name} seed {seed}"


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
    env.reset(episode.scene)
    env.rotate_world(env.poses()[target][0][:2], math.radians(degrees + 40))
    ok, reason = suite.check(env, episode)
    assert not ok and reason.startswith("rotated by")


def test_restore_out_of_order_fails(suite, env):
    episode = suite.episode("pick_in_order_then_restore", 0)
    (target, (first, second, start)), = episode.goal.sequence.items()
    env.reset(episode.scene)
    for c in (second, first, start):
        env.pick_place_world(env.poses()[target][0][:2], env.poses()[c][0][:2])
    assert suite.check(env, episode) == (False, "the containers were not visited in the asked order")


def test_suite_errors_name_the_key(tmp_path):
    bad = {"tasks": {"t": {"description": "x", "generator": "nope", "templates": [{"plain": "a {obj}"}]}}}
    path = tmp_path / "tasks.yaml"
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(ConfigError, match=r"tasks\.t\.generator"):
        load_suite(path)
    bad["tasks"]["t"].update(generator="rotate", templates=[{"plain": "a {obj}", "enriched": ["b {thing}"]}])
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(ConfigError, match=r"enriched\[0\]"):
        load_suite(path)
    bad["tasks"]["t"].update(templates=[{"plain": "a {obj}"}], scene={"relations": ["beside"]})
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(ConfigError, match=r"tasks\.t\.scene\.relations.*'beside'"):
        load_suite(path)


@pytest.mark.parametrize("change, key, says", [
    ({"templates": [{"plain": "put the {obj into the {container}"}]}, r"templates\[0\]\.plain", "not a valid template"),
    ({"templates": [{"plain": "put it", "enriched": ["{obj"]}]}, r"templates\[0\]\.enriched\[0\]", "not a valid"),
    ({"scene": {"distractors": [4, -2]}}, r"scene\.distractors", r"0 <= low <= high, got \[4, -2\]"),
    ({"scene": {"num_containers": [-1, 2]}}, r"scene\.num_containers", "0 <= low"),
    ({"scene": {"texture_prob": 1.5}}, r"scene\.texture_prob", r"\[0, 1\]"),
])
def test_bad_task_entries_name_the_key(tmp_path, change, key, says):
    suite = yaml.safe_load(DEFAULT_SUITE.read_text())
    suite["tasks"]["visual_manipulation"].update(change)
    path = tmp_path / "tasks.yaml"
    path.write_text(yaml.safe_dump(suite))
    with pytest.raises(ConfigError, match=rf"tasks\.visual_manipulation\.{key}'.*{says}"):
        load_suite(path)


def test_a_slot_the_generator_does_not_fill_names_the_template(tmp_path):
    suite = yaml.safe_load(DEFAULT_SUITE.read_text())
    suite["tasks"]["visual_manipulation"]["templates"] = [{"plain": "put the {colour} thing into the {container}"}]
    path = tmp_path / "tasks.yaml"
    path.write_text(yaml.safe_dump(suite))
    loaded = load_suite(path)
    with pytest.raises(ConfigError, match=r"templates\[0\]\.plain': unknown slot '\{colour\}' .*fills: container, obj"):
        loaded.episode("visual_manipulation", 0)
