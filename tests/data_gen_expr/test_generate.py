"""Expression generation: types, rules (referable, unique, non-degenerate, clear margins), rates, balance."""

import collections
import dataclasses
import hashlib
import json
import os
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from expr_scenes import graph, obj, random_graph
from gcmp.config import from_dict
from gcmp.data_gen.expressions import Balancer, ExpressionConfig, ExpressionEngine
from gcmp.data_gen.programs import run_program
from gcmp.data_gen.templates import TYPES
from gcmp.errors import ConfigError, GcmpError

def flat(generated):
    return [(g, e) for g, exprs in generated for e in exprs]


def anchors_of(node):
    """Every anchor node of a program tree."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "anchor":
                yield value
            elif key == "anchors":
                yield from value if isinstance(value, list) else [value]
            yield from anchors_of(value)
    elif isinstance(node, list):
        for value in node:
            yield from anchors_of(value)


def test_every_type_and_relation_is_produced(generated):
    exprs = [e for _, e in flat(generated)]
    assert sorted({e.type for e in exprs}) == sorted(TYPES)
    relations = {e.relation for e in exprs}
    for rel in ("name", "color_shape", "size", "same_color", "same_shape", "same_texture", "all_color",
                "count", "left_of", "right_of", "in_front_of", "behind", "nearest", "between",
                "middle_of", "ordinal_left", "ordinal_right", "affordance", "category", "on_top"):
        assert rel in relations, rel
    # spatial expressions are spatial relations, knowledge ones facts or categories
    for e in exprs:
        if e.type == "knowledge":
            assert e.relation in ("affordance", "category")
        if e.type == "spatial":
            assert e.relation in ("left_of", "right_of", "in_front_of", "behind", "nearest", "between",
                                  "middle_of", "ordinal_left", "ordinal_right", "on_top")


def test_answers_are_the_programs_output_and_only_referable(generated):
    for g, e in flat(generated):
        assert run_program(e.program, g) == e.target_ids
        assert all(g.by_id(i).referable for i in e.target_ids), e
        for anchor in anchors_of(json.loads(e.program)):
            ids = run_program(anchor, g)
            if anchor.get("op") == "unique":  # a single anchor: one referable object
                assert len(ids) == 1 and g.by_id(ids[0]).referable, e
            else:  # the anchor set of middle_of
                assert all(g.by_id(i).referable for i in ids), e


def test_the_implies_one_referent(generated):
    for _, e in flat(generated):
        if json.loads(e.program)["op"] in ("unique", "nearest", "ordinal", "middle"):
            assert len(e.target_ids) <= 1, e


def test_relations_are_not_degenerate_and_margins_are_clear(generated):
    margin = ExpressionConfig().spatial_margin
    seen = 0
    for g, e in flat(generated):
        program = json.loads(e.program)
        node = program["in"] if program["op"] == "unique" else program
        if node["op"] != "relate":
            continue
        seen += 1
        (anchor,) = run_program(node["anchor"], g)
        candidates = [i for i in run_program(node["in"], g) if i != anchor]
        visible = [i for i in candidates if g.by_id(i).referable]
        assert len(visible) > len(e.target_ids), f"degenerate: {e.text}"
        axis = 0 if node["rel"] in ("left_of", "right_of") else 2
        a = g.by_id(anchor).cam_position[axis]
        for i in candidates:
            assert abs(g.by_id(i).cam_position[axis] - a) >= margin, f"near-tie: {e.text}"
    assert seen > 50


def test_near_ties_are_not_asked():
    # every object within 1 cm of the others in x and depth: no spatial relation is clear
    objects = [obj(i, name, color, 0.005 * i, 0.004 * i) for i, (name, color) in
               enumerate([("block", "red"), ("block", "blue"), ("cup", "white"), ("sphere", "red"), ("star", "green")])]
    g = graph(*objects)
    cfg = ExpressionConfig(type_weights={"spatial": 1.0}, per_scene=10)
    for seed in range(10):
        for e in ExpressionEngine(cfg).generate(g, np.random.default_rng(seed)):
            # only "nearest" is judged by a distance ratio rather than a margin in metres
            assert e.relation == "nearest", e


def test_degenerate_relation_is_not_asked():
    # one block only: never "the block left of the cup"
    g = graph(obj(0, "block", "red", -0.2, 0.0), obj(1, "cup", "white", 0.1, 0.0), obj(2, "star", "blue", 0.25, 0.1))
    cfg = ExpressionConfig(type_weights={"spatial": 1.0}, per_scene=10, no_target_rate=0.0, multi_target_rate=0.0)
    for seed in range(20):
        for e in ExpressionEngine(cfg).generate(g, np.random.default_rng(seed)):
            assert '"where":{"shape":"block"}' not in e.program or e.relation not in ("left_of", "right_of"), e


def test_no_target_only_when_nothing_in_the_scene_matches():
    # the purple star is there but too occluded to refer to: "the purple star" is not a no-target question
    g = graph(obj(0, "star", "purple", 0.0, 0.0, referable=False), obj(1, "star", "red", 0.2, 0.0),
              obj(2, "block", "purple", -0.2, 0.0), obj(3, "cup", "white", 0.1, 0.1))
    cfg = ExpressionConfig(type_weights={"simple": 1.0}, per_scene=10, no_target_rate=1.0, multi_target_rate=0.0)
    texts = []
    for seed in range(20):
        for e in ExpressionEngine(cfg).generate(g, np.random.default_rng(seed)):
            assert e.target_ids == [] and run_program(e.program, g) == []
            assert '"color":"purple","shape":"star"' not in e.program, e
            texts.append(e.text)
    assert texts


def test_unknown_facts_are_not_asked(generated):
    # the synthetic pen has a fact "magnetic" that templates.yaml does not phrase
    for _, e in flat(generated):
        assert "magnetic" not in e.program


def _rates(engine, shared, scenes=120):
    exprs = []
    balancer = Balancer() if shared else None
    for index in range(scenes):
        g = random_graph(np.random.default_rng([1, index]))
        exprs += engine.generate(g, np.random.default_rng([2, index]), balancer=balancer)
    none = sum(not e.target_ids for e in exprs) / len(exprs)
    multi = sum(len(e.target_ids) > 1 for e in exprs) / len(exprs)
    return none, multi


@pytest.mark.parametrize("no_rate, multi_rate", [(0.1, 0.2), (0.3, 0.3), (0.0, 0.0)])
def test_no_and_multi_target_rates_follow_the_config(no_rate, multi_rate):
    engine = ExpressionEngine(ExpressionConfig(no_target_rate=no_rate, multi_target_rate=multi_rate))
    none, multi = _rates(engine, shared=False)
    assert abs(none - no_rate) < 0.04, none
    # some random scenes have no two objects that share anything: multi falls a little short
    assert multi_rate - 0.08 < multi <= multi_rate + 0.04, multi
    # a balancer shared across scenes makes that shortfall up in later scenes; 240 scenes (about
    # 1,900 draws) so that 0.03 is three standard deviations of a drawn rate of 0.2-0.3
    none, multi = _rates(engine, shared=True, scenes=240)
    assert abs(none - no_rate) < 0.03 and abs(multi - multi_rate) < 0.03, (none, multi)


def test_templates_and_answers_are_balanced(generated):
    exprs = [e for _, e in flat(generated)]
    counts = collections.Counter(e.template for e in exprs)
    assert set(counts) == set(ExpressionEngine().template_ids())
    # within a scene the balancer spreads templates: 9 in 10 expressions of a scene have
    # distinct templates (uniform draws give about 0.86), a template thrice is rare. The
    # wording rules leave few templates for several targets (singular "something ..." and
    # "the same pattern as" a plain object are not asked): 3.5-6.5% of scenes over four seeds.
    distinct = [len({e.template for e in exprs}) / len(exprs) for _, exprs in generated if exprs]
    assert np.mean(distinct) > 0.89
    thrice = [g for g, exprs in generated if max(collections.Counter(e.template for e in exprs).values()) >= 3]
    assert len(thrice) < 0.075 * len(generated)
    rel = collections.Counter(e.relation for e in exprs)
    assert 0.6 < rel["left_of"] / rel["right_of"] < 1.6
    assert 0.6 < rel["ordinal_left"] / rel["ordinal_right"] < 1.6


def test_balancer_prefers_what_was_used_least():
    balancer = Balancer()
    balancer.record(["template=a"] * 5)
    picks = collections.Counter(
        balancer.choose(np.random.default_rng(s), [["template=a"], ["template=b"]]) for s in range(200))
    assert picks[1] > 3 * picks[0]
    # answer balance on a chunk-level balancer: target colors even out across scenes
    engine = ExpressionEngine(ExpressionConfig(type_weights={"simple": 1.0}, no_target_rate=0.0))
    shared = Balancer()
    colors = collections.Counter()
    for index in range(60):
        g = random_graph(np.random.default_rng([3, index]))
        for e in engine.generate(g, np.random.default_rng([4, index]), balancer=shared):
            colors.update(g.by_id(i).color for i in e.target_ids)
    assert max(colors.values()) < 2 * min(colors.values())


def _dump(generated):
    return json.dumps([[asdict(e) for e in exprs] for _, exprs in generated], sort_keys=True)


def test_same_seed_same_output(engine):
    def run(seed):
        out = []
        for index in range(30):
            g = random_graph(np.random.default_rng([7, index]))
            out.append((g, engine.generate(g, np.random.default_rng([seed, index]))))
        return _dump(out)

    assert run(8) == run(8)
    assert run(8) != run(9)


SUBPROCESS = """
import json, sys
from dataclasses import asdict
import numpy as np
sys.path.insert(0, {here!r})
from expr_scenes import random_graph
from gcmp.data_gen.expressions import ExpressionEngine
engine = ExpressionEngine()
out = []
for index in range(40):
    g = random_graph(np.random.default_rng([7, index]))
    out.append([asdict(e) for e in engine.generate(g, np.random.default_rng([8, index]))])
print(json.dumps(out, sort_keys=True))
"""


def test_output_does_not_depend_on_the_hash_seed(generated):
    here = str(Path(__file__).parent)
    expected = _dump(generated[:40])
    for hash_seed in ("0", "4242"):
        env = dict(os.environ, PYTHONHASHSEED=hash_seed)
        result = subprocess.run([sys.executable, "-c", SUBPROCESS.format(here=here)], env=env,
                                capture_output=True, text=True, check=True)
        assert result.stdout.strip() == expected


def test_allowed_templates_hold_templates_out(engine):
    held_out = ["simple_that", "attr_same_one", "spatial_rel_that", "know_that"]
    allowed = [t for t in engine.template_ids() if t not in held_out]
    used = set()
    for index in range(40):
        g = random_graph(np.random.default_rng([5, index]))
        used |= {e.template for e in engine.generate(g, np.random.default_rng(index), allowed_templates=allowed)}
        test = engine.generate(g, np.random.default_rng(index), allowed_templates=held_out)
        assert {e.template for e in test} <= set(held_out)
    assert not used & set(held_out)
    with pytest.raises(GcmpError, match="unknown template id 'simple_nope'"):
        engine.generate(random_graph(np.random.default_rng(0)), np.random.default_rng(0), ["simple_nope"])


def test_every_type_has_several_templates(engine):
    ids = engine.template_ids()
    assert len(ids) == len(set(ids))
    for ty in TYPES:
        assert len(engine.templates_of_type(ty)) >= 4, ty


@pytest.mark.parametrize("data, key", [
    ({"no_target_rate": 1.5}, "expressions.no_target_rate"),
    ({"multi_target_rate": -0.1}, "expressions.multi_target_rate"),
    ({"no_target_rate": 0.6, "multi_target_rate": 0.6}, "expressions.multi_target_rate"),
    ({"type_weights": {}}, "expressions.type_weights"),
    ({"type_weights": {"spatial": 1.0, "vibes": 1.0}}, "expressions.type_weights.vibes"),
    ({"type_weights": {"spatial": 0.0}}, "expressions.type_weights"),
    ({"nearest_ratio": 0.5}, "expressions.nearest_ratio"),
    ({"spatial_margin": -1.0}, "expressions.spatial_margin"),
    ({"max_tries": 0}, "expressions.max_tries"),
    ({"template_weights": {"spatial_on_top": -1.0}}, "expressions.template_weights.spatial_on_top"),
    ({"template_weights": {"spatial_on_top": float("inf")}}, "expressions.template_weights.spatial_on_top"),
    ({"template_weights": {"spatial_on_top": float("nan")}}, "expressions.template_weights.spatial_on_top"),
    ({"template_weights": {"spatial_on_top": True}}, "template_weights.spatial_on_top"),
    ({"template_weights": {"spatial_on_top": "often"}}, "template_weights.spatial_on_top"),
])
def test_config_errors_name_the_key(data, key):
    with pytest.raises(ConfigError, match=f"'{key}'"):
        from_dict(ExpressionConfig, data)


def test_a_scene_with_nothing_to_say_gives_few_expressions():
    g = graph(obj(0, "block", "red", 0.0, 0.0, referable=False), obj(1, "cup", "red", 0.1, 0.0, referable=False),
              obj(2, "star", "red", 0.2, 0.0, referable=False))
    exprs = ExpressionEngine(ExpressionConfig(no_target_rate=0.0)).generate(g, np.random.default_rng(0))
    assert exprs == []


def _stack_scenes(cfg):
    """Templates and texts of the spatial expressions of 30 random scenes, each with a stack."""
    engine, out = ExpressionEngine(cfg), []
    for index in range(30):
        g = random_graph(np.random.default_rng([11, index]))
        below = g.objects[0]
        top = dataclasses.replace(g.objects[-1], position=(below.position[0], below.position[1], below.position[2] + 0.04),
                                  cam_position=below.cam_position)
        g = graph(*g.objects[:-1], top)
        out += [(e.template, e.text) for e in engine.generate(g, np.random.default_rng([12, index]))]
    return out


def test_template_weights_draw_a_template_more_often_or_never():
    spatial = {"spatial": 1.0}
    plain = _stack_scenes(ExpressionConfig(type_weights=spatial))
    # the default draws what the engine drew before the key existed (digest computed at commit 70a35f1;
    # re-pin it only for a change to the engine's draws that is meant)
    digest = hashlib.sha256(json.dumps(plain).encode()).hexdigest()
    assert (len(plain), digest) == (238, "dc35eb9f7fa183cf50675f3ab4b03c468c1c76f6c52a8352cb88a38ce3687fa0")
    weighted = _stack_scenes(ExpressionConfig(type_weights=spatial, template_weights={"spatial_on_top": 30.0}))
    never = _stack_scenes(ExpressionConfig(type_weights=spatial, template_weights={"spatial_on_top": 0.0}))

    def on_top(pairs):
        return sum(t == "spatial_on_top" for t, _ in pairs)
    assert 0 < on_top(plain) < on_top(weighted)
    assert on_top(never) == 0 and len(never) > 0
    # a weight of 1 is the default's draws, expression for expression
    assert plain == _stack_scenes(ExpressionConfig(type_weights=spatial, template_weights={"spatial_on_top": 1.0}))


def test_template_weights_name_only_known_templates():
    with pytest.raises(ConfigError, match="'expressions.template_weights.spatial_on_tpo'.*unknown template"):
        ExpressionEngine(ExpressionConfig(template_weights={"spatial_on_tpo": 2.0}))


def test_a_heavy_template_no_scene_answers_leaves_the_types_shares():
    # no random_graph below holds a stack, so spatial_on_top fails wherever it is drawn; its weight must
    # not hand the spatial draws to the other types (the first version did: spatial 6,210 -> 4,831 of
    # the quick start's 26,555 training expressions). The draws differ, so the shares are compared:
    # within 3 points over 1,600 expressions (their binomial standard error is about 1 point).
    def spatial_share(cfg):
        engine, types = ExpressionEngine(cfg), []
        for index in range(200):
            g = random_graph(np.random.default_rng([13, index]))
            g = graph(*(dataclasses.replace(o, position=(*o.position[:2], 0.02)) for o in g.objects))
            types += [(e.type, e.template) for e in engine.generate(g, np.random.default_rng([14, index]))]
        assert len(types) > 1500 and not any(template == "spatial_on_top" for _, template in types)
        return sum(ty == "spatial" for ty, _ in types) / len(types)
    plain = spatial_share(ExpressionConfig())
    weighted = spatial_share(ExpressionConfig(template_weights={"spatial_on_top": 30.0}))
    assert abs(plain - weighted) < 0.03, (plain, weighted)
