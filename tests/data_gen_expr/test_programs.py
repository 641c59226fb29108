"""Program ops on hand-built scenes: known answers, near-ties and degenerate relations rejected."""

import json

import pytest

from gcmp.data_gen.programs import Checks, Rejected, anchor_ids, execute_checked, run_program
from gcmp.errors import GcmpError
from expr_scenes import graph, obj

CHECKS = Checks(margin=0.03, nearest_ratio=1.3)
SCENE = {"op": "scene"}


def f(inner=SCENE, **where):
    return {"op": "filter", "where": where, "in": inner}


def the(**where):
    return {"op": "unique", "in": f(**where)}


def both(program, g):
    """The plain answer, which the checked run must agree with."""
    plain = run_program(program, g)
    assert execute_checked(program, g, CHECKS) == plain
    return plain


def rejected(program, g):
    with pytest.raises(Rejected):
        execute_checked(program, g, CHECKS)


# A row of three blocks and a cup; the sphere is behind, the apple in front.
ROW = graph(
    obj(0, "block", "red", -0.20, 0.0),
    obj(1, "block", "blue", 0.00, 0.0),
    obj(2, "block", "green", 0.20, 0.0),
    obj(3, "cup", "white", 0.10, 0.0),
    obj(4, "sphere", "red", 0.0, 0.15),
    obj(5, "apple", "red", 0.0, -0.15, texture="stripes"),
)


def test_filter_and_unique():
    assert both(f(color="red"), ROW) == [0, 4, 5]
    assert both(the(color="red", shape="block"), ROW) == [0]
    assert both(the(color="purple", shape="star"), ROW) == []
    assert both(f(texture="stripes"), ROW) == [5]
    rejected(the(shape="block"), ROW)  # "the block" with three blocks
    assert run_program(the(shape="block"), ROW) == [0, 1, 2]  # the plain run passes them through


@pytest.mark.parametrize("rel, expected", [
    ("left_of", [0, 1]), ("right_of", [2])])
def test_left_right_of_the_cup(rel, expected):
    program = {"op": "relate", "rel": rel, "anchor": the(shape="cup"), "in": f(shape="block")}
    assert both(program, ROW) == expected


@pytest.mark.parametrize("rel, expected", [("behind", [1]), ("in_front_of", [2])])
def test_front_behind(rel, expected):
    objects = [obj(0, "block", "blue", 0.0, 0.0), obj(1, "sphere", "red", 0.05, 0.15),
               obj(2, "apple", "red", -0.05, -0.15)]
    program = {"op": "relate", "rel": rel, "anchor": the(shape="block"), "in": f(color="red")}
    assert both(program, graph(*objects)) == expected
    # a red star level with the block (1 cm deeper, under the margin) makes it a near-tie
    rejected(program, graph(*objects, obj(3, "star", "red", 0.1, 0.01)))


def test_near_tie_left_of_is_rejected():
    g = graph(obj(0, "block", "red", 0.00, 0.0), obj(1, "block", "blue", 0.02, 0.1),
              obj(2, "block", "green", -0.2, 0.0), obj(3, "cup", "white", 0.01, -0.1))
    program = {"op": "relate", "rel": "left_of", "anchor": the(shape="cup"), "in": f(shape="block")}
    rejected(program, g)
    assert run_program(program, g) == [0, 2]


def test_degenerate_relation_is_rejected():
    # one block only: "the block left of the cup" says no more than "the block"
    g = graph(obj(0, "block", "red", -0.2, 0.0), obj(1, "cup", "white", 0.1, 0.0), obj(2, "star", "red", 0.2, 0.0))
    program = {"op": "unique", "in": {"op": "relate", "rel": "left_of", "anchor": the(shape="cup"),
                                      "in": f(shape="block")}}
    rejected(program, g)
    assert run_program(program, g) == [0]


def test_anchor_must_be_one_referable_object():
    two_cups = graph(obj(0, "block", "red", -0.2, 0.0), obj(1, "block", "blue", 0.3, 0.0),
                     obj(2, "cup", "white", 0.1, 0.0), obj(3, "cup", "white", -0.1, 0.1))
    program = {"op": "relate", "rel": "left_of", "anchor": the(shape="cup"), "in": f(shape="block")}
    rejected(program, two_cups)
    assert run_program(program, two_cups) == []
    hidden = graph(obj(0, "block", "red", -0.2, 0.0), obj(1, "block", "blue", 0.3, 0.0),
                   obj(2, "cup", "white", 0.1, 0.0, referable=False))
    rejected(program, hidden)


def test_nearest_and_its_ratio():
    g = graph(obj(0, "cup", "white", 0.0, 0.0), obj(1, "block", "red", 0.05, 0.0),
              obj(2, "block", "blue", -0.2, 0.0), obj(3, "block", "green", 0.0, 0.3))
    program = {"op": "nearest", "anchor": the(shape="cup"), "in": f(shape="block")}
    assert both(program, g) == [1]
    tie = graph(obj(0, "cup", "white", 0.0, 0.0), obj(1, "block", "red", 0.10, 0.0),
                obj(2, "block", "blue", -0.11, 0.0))
    rejected(program, tie)  # 0.11 / 0.10 < 1.3
    assert run_program(program, tie) == [1]


def test_same_attribute_excludes_the_anchor():
    program = {"op": "same", "attr": "color", "anchor": the(color="blue", shape="block"), "in": SCENE}
    g = graph(obj(0, "block", "blue", 0.0, 0.0), obj(1, "sphere", "blue", 0.1, 0.0),
              obj(2, "star", "red", 0.2, 0.0), obj(3, "cup", "blue", 0.3, 0.0, texture="stripes"))
    assert both(program, g) == [1, 3]
    texture = {"op": "same", "attr": "texture", "anchor": the(shape="cup"), "in": SCENE}
    assert both(texture, g) == []  # no other striped object: a no-target answer
    shape = {"op": "same", "attr": "shape", "anchor": the(color="red"), "in": SCENE}
    assert both(shape, g) == []
    profile = {"op": "same", "attr": "profile", "anchor": the(shape="sphere"), "in": SCENE}
    assert both(profile, g) == [2, 3]  # round like the sphere: the star and the cup, not the block
    assert [o.profile for o in g.objects] == ["square", "round", "round", "round"]


def test_ordinal_from_left_and_right():
    assert both({"op": "ordinal", "k": 2, "side": "left", "in": f(shape="block")}, ROW) == [1]
    assert both({"op": "ordinal", "k": 1, "side": "right", "in": f(shape="block")}, ROW) == [2]
    assert both({"op": "ordinal", "k": 3, "side": "right", "in": f(shape="block")}, ROW) == [0]
    close = graph(obj(0, "block", "red", 0.0, 0.0), obj(1, "block", "blue", 0.01, 0.1),
                  obj(2, "block", "green", 0.3, 0.0))
    rejected({"op": "ordinal", "k": 1, "side": "left", "in": f(shape="block")}, close)
    # the right-most is clear even though the other two are tied
    assert both({"op": "ordinal", "k": 1, "side": "right", "in": f(shape="block")}, close) == [2]
    one = graph(obj(0, "block", "red", 0.0, 0.0), obj(1, "cup", "blue", 0.2, 0.0))
    rejected({"op": "ordinal", "k": 1, "side": "left", "in": f(shape="block")}, one)


def test_ordinal_over_a_hidden_member_is_rejected():
    g = graph(obj(0, "block", "red", 0.0, 0.0), obj(1, "block", "blue", 0.1, 0.0),
              obj(2, "block", "green", -0.2, 0.0, referable=False))
    rejected({"op": "ordinal", "k": 1, "side": "left", "in": f(shape="block")}, g)


def test_between():
    g = graph(obj(0, "cup", "white", -0.2, 0.0), obj(1, "bowl", "white", 0.2, 0.0),
              obj(2, "block", "red", 0.0, 0.02), obj(3, "block", "blue", 0.3, 0.0),
              obj(4, "block", "green", 0.0, 0.35))
    program = {"op": "unique", "in": {"op": "between", "anchors": [the(shape="cup"), the(shape="bowl")],
                                      "width": 0.5, "in": f(shape="block")}}
    assert both(program, g) == [2]
    edge = graph(*g.objects[:2], obj(2, "block", "red", 0.0, 0.02),
                 obj(3, "block", "blue", 0.21, 0.0))  # 1 cm past the bowl: too close to call
    rejected(program, edge)


def test_middle_and_middle_of():
    assert both({"op": "middle", "in": f(shape="block")}, ROW) == [1]
    two = graph(obj(0, "block", "red", 0.0, 0.0), obj(1, "block", "blue", 0.2, 0.0))
    rejected({"op": "middle", "in": f(shape="block")}, two)
    g = graph(obj(0, "block", "blue", -0.2, 0.0), obj(1, "block", "blue", 0.2, 0.0),
              obj(2, "block", "yellow", 0.0, 0.1), obj(3, "block", "yellow", 0.3, 0.0))
    program = {"op": "unique", "in": {"op": "middle_of", "anchors": f(color="blue"),
                                      "in": f(color="yellow", shape="block")}}
    assert both(program, g) == [2]
    close = graph(obj(0, "block", "red", 0.0, 0.0), obj(1, "block", "blue", 0.01, 0.1),
                  obj(2, "block", "green", 0.2, 0.0))
    rejected({"op": "middle", "in": f(shape="block")}, close)


def test_same_attribute_that_removes_nothing_is_degenerate():
    g = graph(obj(0, "block", "blue", 0.0, 0.0), obj(1, "sphere", "blue", 0.1, 0.0), obj(2, "cup", "blue", 0.2, 0.0))
    rejected({"op": "same", "attr": "color", "anchor": the(shape="block"), "in": SCENE}, g)


def test_knowledge_and_count():
    g = graph(obj(0, "apple", "red", 0.0, 0.0), obj(1, "banana", "yellow", 0.1, 0.0),
              obj(2, "hammer", "brown", 0.2, 0.0), obj(3, "screwdriver", "red", 0.3, 0.0),
              obj(4, "block", "green", -0.2, 0.0), obj(5, "block", "green", -0.3, 0.0))
    assert both({"op": "knowledge", "fact": "edible", "in": SCENE}, g) == [0, 1]
    tool = {"op": "unique", "in": {"op": "knowledge", "fact": "fixes_screws", "in": f(category="tool")}}
    assert both(tool, g) == [3]
    assert both({"op": "knowledge", "fact": "holds_liquid", "in": SCENE}, g) == []
    assert both({"op": "count", "n": 2, "in": f(color="green")}, g) == [4, 5]
    rejected({"op": "count", "n": 3, "in": f(color="green")}, g)


def test_run_program_reads_json_and_names_bad_ops():
    assert run_program(json.dumps(the(shape="cup")), ROW) == [3]
    with pytest.raises(GcmpError, match="unknown program op 'teleport'"):
        run_program({"op": "teleport"}, ROW)
    with pytest.raises(GcmpError, match="not valid JSON"):
        run_program("{nope", ROW)
    with pytest.raises(GcmpError, match="unknown attribute 'weight'"):
        run_program(f(weight="heavy"), ROW)


def test_anchor_ids_read_the_anchors_from_the_stored_object_records():
    records = [{"id": o.id, "shape": o.shape, "color": o.color, "texture": o.texture, "size": o.size,
                "name": o.name, "category": o.category, "facts": list(o.facts), "referable": o.referable}
               for o in ROW.objects]
    left_of_cup = {"op": "relate", "rel": "left_of", "anchor": the(shape="cup"), "in": f(shape="block")}
    assert anchor_ids(left_of_cup, records) == [3]
    between = {"op": "between", "anchors": [the(color="green", shape="block"), the(shape="cup")], "in": SCENE}
    assert anchor_ids(json.dumps(between), records) == [2, 3]
    same = {"op": "same", "attr": "color", "anchor": the(shape="sphere"), "in": SCENE}
    assert anchor_ids({"op": "unique", "in": same}, records) == [4]
    assert anchor_ids(the(color="red", shape="block"), records) == []  # no relation, no anchor



def _stacked():
    import dataclasses

    top = dataclasses.replace(obj(2, "star", "pink", 0.101, 0.001), position=(0.101, 0.001, 0.05))
    edge = dataclasses.replace(obj(3, "heart", "pink", -0.135, 0.0), position=(-0.135, 0.0, 0.05))
    return graph(obj(0, "block", "red", 0.10, 0.00), obj(1, "block", "blue", -0.10, 0.00), top, edge)


def test_on_top_finds_the_object_stacked_on_the_anchor():
    red = {"op": "unique", "in": {"op": "filter", "where": {"color": "red", "shape": "block"}, "in": {"op": "scene"}}}
    prog = {"op": "on_top", "anchor": red, "in": {"op": "scene"}}
    g = _stacked()
    assert run_program(prog, g) == [2]
    assert execute_checked(prog, g, Checks(0.03, 1.3)) == [2]
    # an object near the edge of the anchor's top is too close to call
    blue = {"op": "unique", "in": {"op": "filter", "where": {"color": "blue", "shape": "block"}, "in": {"op": "scene"}}}
    near_edge = {"op": "on_top", "anchor": blue, "in": {"op": "scene"}}
    assert run_program(near_edge, g) == []
    with pytest.raises(Rejected):
        execute_checked(near_edge, g, Checks(0.03, 1.3))


def test_on_top_is_read_from_the_planners_phrasing():
    from gcmp.data_gen.expressions import resolve

    g = _stacked()
    assert resolve("the object on top of the red block", g) == [2]
    assert resolve("the star lying on top of the red cube", g) == [2]
    assert resolve("the heart stacked on the red block", g) == []
