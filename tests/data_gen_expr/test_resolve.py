"""resolve(): the templates' language read back into programs (ramp_lite's oracle perceptor)."""

import json

import pytest

from expr_scenes import graph, obj
from gcmp.data_gen.expressions import resolve

SCENE = graph(
    obj(0, "block", "red", -0.20, 0.00),
    obj(1, "block", "blue", 0.25, 0.00),
    obj(2, "cup", "blue", 0.05, 0.00),
    obj(3, "bowl", "green", 0.00, 0.15, texture="stripes"),
    obj(4, "apple", "red", -0.10, -0.15),
    obj(5, "banana", "yellow", 0.15, -0.15),
    obj(6, "screwdriver", "gray", 0.30, 0.15),
    obj(7, "letter_A", "purple", -0.30, 0.15, size="large"),
    obj(8, "letter_A", "purple", -0.30, -0.10),
)


@pytest.mark.parametrize("text, expected", [
    # the queries ramp_lite asks
    ("the red block", [0]),
    ("the bowl", [3]),
    ("all objects with the same color as the blue cube", [2]),
    ("the block left of the cup", [0]),
    ("something I can eat", [4, 5]),
    ("red block", [0]),  # VIMA-style, no article
    # synonyms, case, punctuation, optional parts
    ("The red cube.", [0]),
    ("the grey screwdriver", [6]),
    ("that mug", [2]),
    ("the striped bowl on the table", [3]),
    ("the bowl that you can see", [3]),
    ("the large letter A", [7]),
    ("the small one among the letter As", [8]),
    ("all the blue things", [1, 2]),
    ("every red object", [0, 4]),
    ("the two blue objects", [1, 2]),
    ("the tool that tightens screws", [6]),
    ("the object that can be eaten", [4, 5]),  # 'the' with two answers: the plain run returns both
    ("all of the fruits", [4, 5]),
    ("the fruit", [4, 5]),
    ("the block to the right of the cup", [1]),
    ("the second block from the left", [1]),
    ("the rightmost block", [1]),
    ("the cup between the red block and the blue block", [2]),
    ("the object nearest to the cup", [3]),
    ("the block in the middle of the purple objects", []),
    ("everything that has the same colour as the blue block", [2]),
    ("all objects with the same profile as the red block", [1]),  # square outline: block, square, pallet
    ("all things with the same profile as the cup", [3, 4, 5, 6, 7, 8]),  # round: the rest but the cup
    # no target: the words are known, nothing in the scene fits
    ("the purple star", []),
    ("something to drink from", [2]),
    ("something to read", []),
])
def test_resolve_known_answers(text, expected):
    assert resolve(text, SCENE) == expected


@pytest.mark.parametrize("text", ["", "pick up the red block", "the flying saucer", "red", "the the block"])
def test_text_outside_the_language_is_not_understood(text):
    assert resolve(text, SCENE) is None


def test_round_trip_of_generated_expressions(engine, generated):
    count = 0
    for g, exprs in generated:
        for e in exprs:
            assert engine.resolve(e.text, g) == e.target_ids, e
            assert json.dumps(engine.parse(e.text, g), sort_keys=True, separators=(",", ":")) == e.program, e
            count += 1
    assert count > 1000
