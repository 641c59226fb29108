"""The noun-phrase grammar of slots: object descriptions of the data engine's expression grammar."""

from __future__ import annotations

import pytest

from ramp_lite.grammar import SlotRefused, default_grammar


@pytest.fixture(scope="module")
def grammar():
    return default_grammar()


@pytest.mark.parametrize("value, expected", [
    ("red block", "red block"), ("the red block", "red block"), ("a small polka-dot star", "small polka-dot star"),
    ("block left of the cup", "block left of the cup"), ("letter a", "letter a"), ("orange", "orange"),
    ("white plate", "white plate"), ("zigzag pan", "zigzag pan"),
])
def test_one_object(grammar, value, expected):
    assert grammar.check("object", value) == expected


@pytest.mark.parametrize("value, reason", [
    ("red block and the green star", "names 2 objects"),
    ("purple pallet then the tiger pan", "'then' is not a word"),  # a sequence; VIMA's pallet is a word
    ("red blocks", "not a description of one object"),  # plural
    ("two red blocks", "not a description of one object"),  # several objects
    ("", "is empty"),
])
def test_not_one_object(grammar, value, reason):
    with pytest.raises(SlotRefused, match=reason):
        grammar.check("object", value)


def test_lists_take_the_reading_with_fewest_objects(grammar):
    assert grammar.check("objects", "red block, green star and the blue heart") == "['red block', 'green star', 'blue heart']"
    assert grammar.check("objects", "block between the cup and the bowl") == "['block between the cup and the bowl']"
    assert grammar.check("objects", "orange star and red block") == "['orange star', 'red block']"
    with pytest.raises(SlotRefused):
        grammar.check("objects", "red block and")


def test_closed_word_kinds(grammar):
    assert grammar.check("relation", "to the left of") == "to the left of"
    assert grammar.check("fact_np", "i can eat") == "i can eat"
    assert grammar.check("fact_vp", "tightens screws") == "tightens screws"
    assert grammar.check("number", "-12.5") == "-12.5"
    assert grammar.check("direction", "north") == "north"  # VIMA-Bench's compass sides
    for kind, value in (("direction", "upwards"), ("number", "ten"), ("relation", "next to"), ("text", 'a"b')):
        with pytest.raises(SlotRefused):
            grammar.check(kind, value)


def test_generic_wording_drops_object_names(grammar):
    assert grammar.generic("put the pink pentagon into the bowl") == "put the object into the object"
    assert grammar.generic("Put all the striped stars left of the red cup") == "put all the objects left of the object"
    assert grammar.generic("put something edible into the bowl") == "put something edible into the object"


def test_pattern_kinds_of_vima_bench(grammar):
    """Picture text forms, made-up words, an adverb that may be empty; nothing that leaves a string literal."""
    scene = "scene with the red letter e at 70 112 and the l-block at 150 90"
    assert grammar.check("placements", scene) == scene
    assert grammar.check("turn", "the pink letter e turned 228 degrees") == "the pink letter e turned 228 degrees"
    assert grammar.check("word", "daxer") == "daxer" and grammar.check("adverb", "") == ""
    assert grammar.check("quantity", "two") == "two" and grammar.check("sweep_rule", "touching") == "touching"
    for kind, value in (("placements", 'scene with the red" at 1 2'), ("placements", "scene with the cup"),
                        ("turn", "the cup turned many degrees"), ("word", "two words"), ("adverb", "more"),
                        ("quantity", "seven"), ("word", "")):
        with pytest.raises(SlotRefused):
            grammar.check(kind, value)
