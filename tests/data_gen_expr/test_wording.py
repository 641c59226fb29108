"""Labels the language agrees with: read-back filter, number agreement, attributes the anchor has, no redundant color."""

import collections
import dataclasses
import json

import numpy as np
import pytest
import yaml

from expr_scenes import graph, obj, random_graph
from gcmp.data_gen.catalogue import Catalogue
from gcmp.data_gen.expressions import ExpressionConfig, ExpressionEngine
from gcmp.data_gen.programs import run_program
from gcmp.data_gen.templates import DEFAULT_TEMPLATES, load_templates, splits_a_compound


def flat(generated):
    return [(g, e) for g, exprs in generated for e in exprs]


@pytest.mark.parametrize("text, number", [
    ("something I can read", "one"),
    ("anything that can be eaten", "one"),
    ("the thing that can be eaten", "one"),
    ("that mug", "one"),
    ("the small one among the blocks", "one"),
    ("the second red block from the left", "one"),
    ("the red block in the middle of the blue blocks", "one"),
    ("the orange", "one"),
    ("red block", "one"),
    ("the piece of fruit", "one"),
    ("the two red blocks", "many"),
    ("the orange blocks", "many"),
    ("red blocks", "many"),
    ("every red block", "any"),
    ("all of the fruits", "any"),
    ("everything that is edible", "any"),
    ("what I could drink water from", "any"),
])
def test_wording_number_reads_the_determiner_and_the_head_noun(text, number):
    vocab = load_templates().vocab.with_values("shape", ["orange"])
    assert vocab.wording_number(text) == number


def test_no_singular_wording_for_several_targets(generated, engine):
    several = [(g, e) for g, e in flat(generated) if len(e.target_ids) > 1]
    assert len(several) > 200
    for g, e in several:
        assert engine.vocabulary(g).wording_number(e.text) != "one", e
    # knowledge phrases still ask for several things, in words that say so
    facts = {e.text.split()[0] for _, e in several if e.relation == "affordance"}
    assert facts and facts <= {"everything", "what"}, facts


def test_compounds_are_written_as_one_word(generated):
    assert splits_a_compound("every thing left of the cup") and not splits_a_compound("everything left of the cup")
    texts = [e.text for _, e in flat(generated)]
    assert any(t.startswith(("every object", "everything")) for t in texts)
    assert not any(splits_a_compound(t) for t in texts)


def test_same_attribute_only_as_an_anchor_that_has_it(generated, engine):
    seen = collections.Counter()
    for g, e in flat(generated):
        node = json.loads(e.program)
        node = node["in"] if node["op"] == "unique" else node
        if node["op"] != "same":
            continue
        (anchor,) = run_program(node["anchor"], g)
        seen[node["attr"]] += 1
        if node["attr"] == "texture":
            assert g.by_id(anchor).texture != "plain", e
        assert engine.program_problem(e.program, g) is None
    assert min(seen[a] for a in ("color", "shape", "texture")) > 10, seen
    # most objects are round: "the same profile as" a round one often keeps every other object
    # (degenerate), so profile is asked less often, but it is asked
    assert seen["profile"] > 5, seen
    g = graph(obj(0, "block", "red", 0.0, 0.0), obj(1, "cup", "blue", 0.2, 0.0))
    plain = {"op": "same", "attr": "texture", "in": {"op": "scene"},
             "anchor": {"op": "unique", "in": {"op": "filter", "where": {"shape": "cup"}, "in": {"op": "scene"}}}}
    assert "same texture" in engine.program_problem(plain, g)


@pytest.fixture(scope="module")
def catalogue():
    return Catalogue.load()


def test_a_color_the_name_implies_is_never_said(catalogue):
    engine = ExpressionEngine(ExpressionConfig(per_scene=12), catalogue=catalogue)
    assert engine.implied_colors == {"orange": "orange"}  # the only asset of one color
    fruit = dataclasses.replace(obj(0, "apple", "orange", -0.1, 0.0), name="orange", shape="orange")
    g = graph(fruit, obj(1, "block", "orange", 0.1, 0.0), obj(2, "cup", "blue", 0.2, 0.1),
              obj(3, "apple", "red", -0.2, 0.1))
    programs = []
    for seed in range(40):
        for e in engine.generate(g, np.random.default_rng(seed)):
            assert "orange orange" not in e.text, e
            assert engine.program_problem(e.program, g) is None, e
            programs.append(e.program)
    assert any('"shape":"orange"' in p for p in programs)
    redundant = {"op": "unique", "in": {"op": "filter", "where": {"color": "orange", "shape": "orange"},
                                       "in": {"op": "scene"}}}
    assert "implied by the name" in engine.program_problem(redundant, g)


def _ambiguous_templates(tmp_path):
    """A templates file in which the category word of tools is also a shape word: "the cup" reads as the cup."""
    data = yaml.safe_load(DEFAULT_TEMPLATES.read_text())
    data["words"]["category"]["tool"] = ["cup"]
    path = tmp_path / "templates.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_texts_that_read_back_to_another_answer_are_dropped(tmp_path):
    engine = ExpressionEngine(ExpressionConfig(type_weights={"knowledge": 1.0}, per_scene=6),
                              templates_path=_ambiguous_templates(tmp_path))
    report = collections.Counter()
    kept = 0
    for index in range(40):
        g = random_graph(np.random.default_rng([11, index]))
        for e in engine.generate(g, np.random.default_rng([12, index]), report=report):
            assert engine.resolve(e.text, g) == e.target_ids, e
            kept += 1
    assert kept > 150 and report["readback_dropped"] > 10, (kept, report)
