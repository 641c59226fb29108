"""Re-planning: a failed attempt's program and error go back to the planner, which moves to the next demonstration."""

from __future__ import annotations

import pytest

from ramp_lite.codebase import parse_codebase
from ramp_lite.generators import TemplateGenerator
from ramp_lite.perceptors import OraclePerceptor
from ramp_lite.planner import Planner, PlannerConfig
from ramp_lite.runner import ABLATION_REPLAN, EpisodeRunner, ablation_configs, replan_error

# The most relevant demonstration asks for an object that is not there (IndexError); the next one works.
CODEBASE = {"programs": [
    {"id": "asks_wrong", "task": "visual_manipulation", "templates": ["put the {obj} into the {container}"],
     "example": {"obj": "red block", "container": "green bowl"}, "annotation": "Put an object into a container.",
     "code": 'pick_place(detect("the ${obj} left of the ${container}")[0], detect("the ${container}")[0])\n'},
    {"id": "works", "task": "visual_manipulation", "templates": ["put the {obj} in the {container}"],
     "example": {"obj": "red block", "container": "green bowl"}, "annotation": "Put an object in a container.",
     "code": 'pick_place(locate("the ${obj}"), locate("the ${container}"))\n'},
    # finishes without an error but turns too far: the robot cannot know, so it is not re-planned
    {"id": "rotate_too_far", "task": "rotate", "templates": ["rotate the {obj} by {angle} degrees"],
     "slots": {"angle": "number"}, "example": {"obj": "red block", "angle": "30"}, "annotation": "Rotate an object.",
     "code": 'rotate(locate("the ${obj}"), ${angle} + 90)\n'},
    {"id": "rotate", "task": "rotate", "templates": ["rotate the {obj} {angle} degrees"], "slots": {"angle": "number"},
     "example": {"obj": "red block", "angle": "30"}, "annotation": "Rotate an object.",
     "code": 'rotate(locate("the ${obj}"), ${angle})\n'},
]}


@pytest.fixture(scope="module")
def planner():
    codebase = parse_codebase(CODEBASE, "test codebase")
    return Planner(PlannerConfig(rerank=False, K=2, k=1), codebase=codebase, generator=TemplateGenerator())


def _seed(suite, env):
    """A visual manipulation episode with no object of the target's kind left of the container."""
    for seed in range(20):
        episode = suite.episode("visual_manipulation", seed)
        env.reset(episode.scene)
        query = f"the {episode.slots['obj']} left of the {episode.slots['container']}"
        if not OraclePerceptor().ids(query, env.observe().graph):
            return seed
    raise AssertionError("no episode without the wrong object")


def test_replanning_recovers_from_a_raised_error(suite, env, planner):
    seed = _seed(suite, env)
    runner = EpisodeRunner(suite, env, OraclePerceptor())
    paper = runner.play(planner, "visual_manipulation", seed, "plain", replan=0)
    assert not paper.result.success and paper.result.reason == "program raised IndexError" and paper.attempts == 1
    replanned = runner.play(planner, "visual_manipulation", seed, "plain", replan=2)
    assert replanned.result.success and replanned.attempts == 2
    assert 'locate("the ' in replanned.result.code and replanned.top1 is True


def test_no_replanning_without_an_error_the_robot_sees(suite, env, planner):
    runner = EpisodeRunner(suite, env, OraclePerceptor())
    played = runner.play(planner, "rotate", 0, "plain", replan=2)
    assert not played.result.success and played.result.reason.startswith("rotated by")
    assert played.attempts == 1 and played.result.api_failures == [] and replan_error(played.result) is None


def test_ablation_has_a_replanning_row():
    rows = [(name, replan) for table, name, _, replan in ablation_configs(PlannerConfig()) if table == "components"]
    assert rows[0] == ("RAMP (full)", 0) and rows[-1] == (f"RAMP + re-planning ({ABLATION_REPLAN})", ABLATION_REPLAN)
