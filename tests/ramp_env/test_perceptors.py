"""Perceptors on the environment's scene graph: oracle (expression engine) and name-only."""

from __future__ import annotations

import pytest

from ramp_lite.perceptors import NameOnlyPerceptor, OraclePerceptor, PerceptionError, make_perceptor


def _box_of(graph, i):
    return tuple(graph.by_id(i).bbox)


def test_oracle_reads_relations_and_knowledge(suite, env):
    oracle = OraclePerceptor()
    episode = suite.episode("spatial", 0)
    env.reset(episode.scene)
    obs = env.observe()
    (target,) = episode.goal.into
    s = episode.slots
    boxes = oracle.detect(f"the {s['obj']} {s['relation']} the {s['anchor']}", obs)
    assert [(b.x1, b.y1, b.x2, b.y2) for b in boxes] == [_box_of(obs.graph, target)]
    point = oracle.locate(f"the {s['obj']} {s['relation']} the {s['anchor']}", obs)
    assert tuple(obs.graph.by_id(target).point) == (point.x, point.y)

    episode = suite.episode("knowledge", 0)
    env.reset(episode.scene)
    obs = env.observe()
    (target,) = episode.goal.into
    boxes = oracle.detect(f"something {episode.slots['fact_np']}", obs)
    assert [(b.x1, b.y1, b.x2, b.y2) for b in boxes] == [_box_of(obs.graph, target)]
    with pytest.raises(PerceptionError, match="not understood"):
        oracle.detect("the frobnicator that glows", obs)


def test_oracle_finds_the_object_on_top(suite, env):
    episode = suite.episode("interfering_manipulation", 0)
    env.reset(episode.scene)
    obs = env.observe()
    (blocker,) = episode.goal.clear
    boxes = OraclePerceptor().detect(f"the object on top of the {episode.slots['obj']}", obs)
    assert [(b.x1, b.y1, b.x2, b.y2) for b in boxes] == [_box_of(obs.graph, blocker)]


def test_name_only_knows_words_but_no_knowledge(suite, env):
    episode = suite.episode("knowledge", 0)
    env.reset(episode.scene)
    obs = env.observe()
    name_only = NameOnlyPerceptor()
    assert name_only.detect(f"something {episode.slots['fact_np']}", obs) == []
    box = name_only.detect(f"the {episode.slots['container']}", obs)[0]
    (container,) = set(episode.goal.into.values())
    assert (box.x1, box.y1, box.x2, box.y2) == _box_of(obs.graph, container)


def test_name_only_of_a_training_vocabulary_cannot_name_a_held_out_object(suite, env):
    """Level L3's novel object: name-only knows its word; name-only:DATA, of a dataset without it,
    does not, and finds the container (here known) by its name as before."""
    from gcmp.eval.baselines import KnownWords

    episode = suite.episode("visual_manipulation", 0, level="L3")
    env.reset(episode.scene)
    obs = env.observe()
    (target, container), = episode.goal.into.items()
    novel = obs.graph.by_id(target)
    assert novel.name in suite.config.levels["L3"].held_out_objects
    query = f"the {episode.slots['obj']}"
    assert [(b.x1, b.y1, b.x2, b.y2) for b in NameOnlyPerceptor().detect(query, obs)] == [_box_of(obs.graph, target)]
    others = [o for o in obs.graph.objects if o.id != target]
    known = KnownWords(color=frozenset(o.color for o in obs.graph.objects), texture=frozenset({"plain"}),
                       shape=frozenset(o.shape for o in others), category=frozenset(o.category for o in others))
    trained = NameOnlyPerceptor(known, name="name-only:DATA")
    assert query == "the hexagon" and trained.detect(query, obs) == []
    box = trained.detect(f"the {episode.slots['container']}", obs)[0]
    assert (box.x1, box.y1, box.x2, box.y2) == _box_of(obs.graph, container)


def test_make_perceptor_names(tmp_path):
    from gcmp.data_gen.synthetic import make_synthetic_dataset
    from gcmp.errors import GcmpError

    assert make_perceptor("oracle").name == "oracle"
    assert make_perceptor("name-only").name == "name-only"
    data = make_synthetic_dataset(tmp_path / "data", num_scenes=4, seed=0, image_size=32, splits=("train",))
    trained = make_perceptor(f"name-only:{data}")
    assert trained.name == f"name-only:{data}" and trained.known.shape <= {"block", "cylinder"}
    with pytest.raises(Exception, match="unknown perceptor"):
        make_perceptor("sam-clip")
    with pytest.raises(GcmpError, match="perceptor 'name-only:/no/such/data'.*not found"):
        make_perceptor("name-only:/no/such/data")


def test_every_query_the_planner_asks_is_in_the_engines_language(suite, env):
    """The object queries of the planned programs are templates with programs: the data engine
    writes such expressions with computed answers, and the oracle reads them the same way."""
    from gcmp.data_gen.expressions import resolve
    from ramp_lite.perception_check import program_queries
    from ramp_lite.planner import Planner, PlannerConfig

    planner = Planner(PlannerConfig())
    asked = 0
    for name in suite.names:
        episode = suite.episode(name, 0)
        env.reset(episode.scene)
        graph = env.observe().graph
        for variant in ("plain", "enriched"):
            for query in program_queries(planner.plan(episode.instruction(variant), None).code):
                asked += 1
                assert resolve(query, graph), (name, query)  # understood, and names an object here
    assert asked >= 2 * len(suite.names)


def test_model_query_is_the_engines_written_form(suite):
    from ramp_lite.perceptors import model_query, written_forms

    assert model_query("The red block.") == "the red block"
    assert model_query("  the   bowl ") == "the bowl"
    assert model_query('"something I can eat"') == "something I can eat"
    assert model_query("the L-block") == "the L-block"
    # the rewriter lowers instructions; the engine writes (and the model's tokenizer was built from)
    # "letter V", "L-block", "I": the written forms are put back, whole words only
    assert model_query("the letter v left of the l-block") == "the letter V left of the L-block"
    assert model_query("every letter ts") == "every letter Ts"
    assert model_query("something i can eat") == "something I can eat"
    assert model_query("the letter vase") == "the letter vase"
    assert model_query("the letter r") == "the letter r"  # not a built-in shape
    assert model_query("the letter r", written_forms(suite.catalogue)) == "the letter R"  # the suite's asset
