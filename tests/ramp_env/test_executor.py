"""The executor: generated programs end to end, and failures with their reasons."""

from __future__ import annotations

import numpy as np
import pytest

from ramp_lite.executor import EnvAPI, execute
from ramp_lite.generators import TemplateGenerator
from ramp_lite.perceptors import OraclePerceptor
from ramp_lite.planner import Planner, PlannerConfig
from ramp_lite.prompt import Prompt


@pytest.fixture(scope="module")
def planner():
    # TF-IDF without the reranker: no SentenceBERT needed for these tests
    return Planner(PlannerConfig(rerank=False), generator=TemplateGenerator())


@pytest.mark.parametrize("name,variant", [("visual_manipulation", "plain"), ("same_color", "enriched"),
                                          ("interfering_manipulation", "plain")])
def test_generated_program_succeeds(suite, env, planner, name, variant):
    episode = suite.episode(name, 0)
    template = suite.task(name).templates[episode.template]
    # the first paraphrase is one the rule rewriter covers (the enriched set also has some it does not)
    instruction = episode.plain if variant == "plain" else template.enriched[0].format(**episode.slots)
    plan = planner.plan(instruction)
    result = execute(suite, env, OraclePerceptor(), episode, plan.code, variant)
    assert result.success, result.error
    assert result.api_calls >= 3 and result.steps > 0 and result.reason is None


def test_wrong_program_fails_with_the_checks_reason(suite, env):
    episode = suite.episode("interfering_manipulation", 0)
    # ignores the object lying on the target: the suction takes the blocker instead
    code = f'pick_place(detect("the {episode.slots["obj"]}")[0], detect("the {episode.slots["container"]}")[0])\n'
    result = execute(suite, env, OraclePerceptor(), episode, code)
    assert not result.success
    assert result.reason == "a distractor was moved into a goal container"


def test_sandbox_violation_fails_and_leaves_the_scene_untouched(suite, env):
    episode = suite.episode("visual_manipulation", 0)
    code = 'pick_place(detect("the bowl")[0], free_spot())\nimport os\nos.system("true")\n'
    result = execute(suite, env, OraclePerceptor(), episode, code)
    assert not result.success and result.reason == "sandbox: program rejected"
    assert "line 2" in result.error and "import" in result.error
    assert env.steps == 0 and env.events == [] and result.api_calls == 0
    assert all(np.allclose(a[0], b[0]) for a, b in zip(env.poses(), env.start_poses()))


@pytest.mark.parametrize("code,reason", [
    ('detect("something edible that does not exist here")[0]\n', "program raised"),
    ('pick_place(locate("the purple unicorn"), free_spot())\n', "program raised"),
    ('while True:\n    x = 1\n', "sandbox: limit exceeded"),
    ('().__class__.__mro__\n', "sandbox: program rejected"),
])
def test_failing_programs_are_failures_with_reasons(suite, env, code, reason):
    result = execute(suite, env, OraclePerceptor(), suite.episode("knowledge", 0), code)
    assert not result.success and result.reason.startswith(reason), result.error


def test_failed_actions_are_reported(suite, env):
    """The environment's report of an action that did nothing comes back with the result."""
    episode = suite.episode("visual_manipulation", 0)
    code = "spot = free_spot()\npick_place(spot, spot)\nrotate(spot, 30)\n"
    result = execute(suite, env, OraclePerceptor(), episode, code)
    assert not result.success and len(result.api_failures) == 2
    assert result.api_failures[0].startswith("pick_place: nothing to pick at pixel (")
    assert result.api_failures[1].startswith("rotate: nothing to turn at pixel (")


def test_execute_without_reset_goes_on_from_the_scene(suite, env):
    episode = suite.episode("visual_manipulation", 0)
    obj, container = episode.slots["obj"], episode.slots["container"]
    assert execute(suite, env, OraclePerceptor(), episode, f'pick_place(locate("the {obj}"), locate("the {container}"))\n').success
    again = execute(suite, env, OraclePerceptor(), episode, "x = 1\n", reset=False)
    assert again.success and env.steps > 0  # the target is still where the first program put it
    assert not execute(suite, env, OraclePerceptor(), episode, "x = 1\n").success


@pytest.mark.parametrize("name, slot, attribute", [("same_color", "ref", "color"), ("same_shape", "base", "profile"),
                                                    ("same_texture", "base", "texture")])
def test_detect_same_excludes_the_reference(suite, env, name, slot, attribute):
    episode = suite.episode(name, 0)
    env.reset(episode.scene)
    api = EnvAPI(env, OraclePerceptor())
    same = api.detect_same(attribute, episode.slots[slot])
    graph = env.observe().graph
    expected = sorted(tuple(graph.by_id(i).bbox) for i in episode.goal.into)
    assert sorted((b.x1, b.y1, b.x2, b.y2) for b in same) == expected
    with pytest.raises(Exception, match="attribute"):
        api.detect_same("smell", episode.slots[slot])


def test_prompt_demonstrations_make_runnable_code(suite, env, planner):
    episode = suite.episode("rotate", 1)
    demos = planner.retrieve(episode.plain).demonstrations
    code = TemplateGenerator().generate(Prompt(instruction=episode.plain, demonstrations=demos))
    assert execute(suite, env, OraclePerceptor(), episode, code).success


class _Answers:
    """A perceptor that answers `detect_same`'s query with `boxes(oracle answer)`, the rest as the oracle."""

    name = "answers"

    def __init__(self, boxes):
        self.boxes = boxes

    def detect(self, query, obs):
        truth = OraclePerceptor().detect(query, obs)
        return self.boxes(truth) if query.startswith("all objects with the same") else truth


def test_every_perception_call_is_scored_against_the_oracle_as_it_is_made(suite, env):
    """`EpisodeResult.queries`: each detect / locate / detect_same call, with the query the program
    built at run time, its top box and its whole answer against the oracle on that frame."""
    from ramp_lite.api import Box

    episode = suite.episode("same_color", 0)
    ref, container = episode.slots["ref"], episode.slots["container"]
    code = (f'c = locate("the " + "{container}")\nfor obj in detect_same("color", "{ref}"):\n'
            f'    pick_place(obj, c)\n')
    result = execute(suite, env, OraclePerceptor(), episode, code)
    calls = [(q["call"], q["query"]) for q in result.queries]
    assert calls == [("locate", f"the {container}"), ("detect_same", f"all objects with the same color as the {ref}")]
    assert [(q["top_hit"], q["complete"]) for q in result.queries] == [(True, True), (True, True)]
    assert result.queries[1]["wanted"] == len(episode.goal.into) == result.queries[1]["got"]
    assert result.to_dict()["queries"] == result.queries

    far = Box(0.0, 0.0, 2.0, 2.0)
    for answer, expected in [(lambda t: [], (False, False)),  # no answer
                             (lambda t: t + [far], (True, False)),  # every wanted object and one more
                             (lambda t: t[1:] + t[:1], (True, True)),  # the same set in another order
                             (lambda t: [far] + t, (False, False))]:  # the top box on nothing
        got = execute(suite, env, _Answers(answer), episode, f'x = detect_same("color", "{ref}")\n').queries
        assert (got[0]["top_hit"], got[0]["complete"]) == expected


def test_run_summary_counts_the_scored_calls():
    from ramp_lite.api import Box, Point
    from ramp_lite.executor import score_query
    from ramp_lite.runner import query_rates

    box = Box(10.0, 10.0, 20.0, 20.0)
    assert score_query("detect", "q", [box], None)["top_hit"] is None  # the oracle did not understand it
    assert score_query("detect", "q", [box], [])["complete"] is None  # nothing to find
    assert score_query("locate", "q", Point(15.0, 12.0), [box])["complete"] is True
    assert score_query("locate", "q", Point(25.0, 12.0), [box])["top_hit"] is False
    assert score_query("locate", "q", None, [box])["top_hit"] is False

    records = [{"top_hit": True, "complete": False}, {"top_hit": True, "complete": True},
               {"top_hit": False, "complete": False}, {"top_hit": None, "complete": None}]
    assert query_rates(records) == {"asked": 4, "answerable": 3, "top_hit": 2 / 3, "complete": 1 / 3}
    assert query_rates([]) == {"asked": 0, "answerable": 0, "top_hit": None, "complete": None}
