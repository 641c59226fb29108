"""The demonstration codebase: coverage of the suite, slot kinds, filling templates with the grammar, the index."""

from __future__ import annotations

import pytest

from gcmp.errors import GcmpError
from ramp_lite.codebase import NoFit, load_codebase
from ramp_lite.grammar import default_grammar
from ramp_lite.rewriter import load_rule_rewriter
from ramp_lite.sandbox import check_program

SUITE = ("visual_manipulation", "scene_understanding", "rotate", "rearrange", "rearrange_then_restore", "novel_adj",
         "novel_noun", "novel_adj_and_noun", "twist", "follow_motion", "follow_order", "sweep_without_exceeding",
         "sweep_without_touching", "same_texture", "same_shape", "manipulate_old_neighbor",
         "pick_in_order_then_restore", "same_color", "interfering_manipulation", "spatial", "knowledge")
SEVERAL = ("visual_manipulation", "rotate", "same_texture", "same_shape", "manipulate_old_neighbor",
           "pick_in_order_then_restore", "same_color", "interfering_manipulation", "spatial", "knowledge")


@pytest.fixture(scope="module")
def grammar():
    return default_grammar()


def _fill(program, text, grammar):
    return program.fill(text, grammar, load_rule_rewriter().rewrite)


def test_covers_the_suite_and_has_distractors(codebase):
    assert set(SUITE) <= set(codebase.tasks)
    for task in SUITE:  # the tasks of the earlier suite have several wordings, each VIMA task its own
        assert sum(p.task == task for p in codebase) >= (2 if task in SEVERAL else 1), task
    distractors = [p for p in codebase if p.distractor]
    assert len(distractors) >= 15
    assert len({p.task for p in distractors}) >= 10


def test_task_demonstrations_pass_the_sandbox_check(codebase):
    for program in codebase:
        if not program.distractor:
            check_program(program.example_code)


def test_every_demonstration_reads_back_its_own_filled_templates(codebase, grammar):
    """Each template filled with the example or a fill is read back by the grammar into those values."""
    for program in codebase:
        if program.distractor:
            continue
        for values in (program.example, *program.fills):
            for template in program.templates:
                assert _fill(program, template.format(**values), grammar) == program.code_values(values), \
                    (program.id, template)


def test_fill_and_instantiate(codebase, grammar):
    program = codebase.by_id("rotate_by_degrees")
    slots = _fill(program, "Rotate the orange star by -30.5 degrees.", grammar)
    assert slots == {"obj": "orange star", "angle": "-30.5"}
    assert "rotate(obj, -(-30.5))" in program.instantiate(slots)  # VIMA turns clockwise
    with pytest.raises(NoFit, match="slot 'angle' 'many' is not a number"):
        _fill(program, "rotate the orange star by many degrees", grammar)


def test_vima_wording_without_articles(codebase, grammar):
    """VIMA-Bench drops articles ("Put red block into green bowl then blue bowl.")."""
    program = codebase.by_id("pick_in_order_then_restore")
    slots = _fill(program, "Put red block into green bowl then blue bowl. Finally restore it into its original "
                           "container.", grammar)
    assert slots == {"obj": "red block", "first": "green bowl", "second": "blue bowl"}
    neighbor = codebase.by_id("manipulate_old_neighbor")
    assert _fill(neighbor, "First put the polka-dot star into white plate then put the object that was previously at "
                           "its left into the same white plate.", grammar)["obj"] == "polka-dot star"


def test_repeated_slot_must_repeat_the_same_words(codebase, grammar):
    program = codebase.by_id("manipulate_old_neighbor")
    text = "first put the red block into the green bowl then put the object that was previously at its {} into the same {}"
    assert _fill(program, text.format("left", "green bowl"), grammar)["direction"] == "left"
    with pytest.raises(NoFit, match="does not follow its templates"):
        _fill(program, text.format("left", "blue bowl"), grammar)
    with pytest.raises(NoFit, match="slot 'direction' 'upwards' is not a direction word"):
        _fill(program, text.format("upwards", "green bowl"), grammar)


def test_conjunctions_are_never_swallowed_by_a_slot(codebase, grammar):
    """The issue's wrong programs: a one-object slot refuses a list and a sequence; a list slot splits it."""
    box = codebase.by_id("visual_manipulation_box")
    with pytest.raises(NoFit, match="names 2 objects .red block; green star.; this slot takes one"):
        _fill(box, "put the red block and the green star into the white bowl", grammar)
    with pytest.raises(NoFit, match="'stripe' is not a word of the expression grammar"):
        _fill(box, "put the red and green stripe cross and the magma triangle into the bowl", grammar)
    many = codebase.by_id("visual_manipulation_many")
    code = many.instantiate(_fill(many, "Put the red block, the green star and blue heart into the white bowl.", grammar))
    assert "for name in ['red block', 'green star', 'blue heart']:" in code
    check_program(code)
    restore = codebase.by_id("pick_in_order_then_restore")
    with pytest.raises(NoFit):
        _fill(restore, "put the purple pallet then the tiger pan and finally restore it into its original container",
              grammar)


def test_into_it_names_the_reference(codebase, grammar):
    program = codebase.by_id("same_texture_into_it")
    code = program.instantiate(_fill(program, "Put all objects with the same texture as striped bowl into it.", grammar))
    assert 'base = detect("the striped bowl")[0]' in code and 'detect_same("texture", "the striped bowl")' in code
    with pytest.raises(NoFit):  # "it" is no container of the other demonstration
        _fill(codebase.by_id("same_texture_all"), "put all objects with the same texture as the striped bowl into it",
              grammar)


def test_slot_values_cannot_break_out_of_the_string(codebase, grammar):
    program = codebase.by_id("visual_manipulation_box")
    with pytest.raises(NoFit):
        _fill(program, 'put the x"); import os; ("y into the bowl', grammar)
    with pytest.raises(NoFit):
        _fill(program, "put the x\\ into the bowl", grammar)


def test_index_uses_shared_fills_and_the_annotation(codebase):
    """Demonstrations are indexed by real instructions with the shared fills, not their own example words."""
    program = codebase.by_id("visual_manipulation_box")
    texts = program.index_texts
    assert "put the red block into the green bowl" in texts and program.annotation in texts
    assert "yellow" not in " ".join(texts)  # its example's words are not indexed
    same = codebase.by_id("same_shape_profile").index_texts
    assert "hexagon" not in " ".join(same) and any("red block" in t for t in same)
    assert codebase.by_id("spatial_relation").generic_texts[0] == "put the object left of the object into the object"


def test_a_programs_own_fills_replace_the_pool(codebase):
    """Made-up-name slots are indexed with made-up words, not the word pool's colors; the sweep
    demonstration is indexed with its own rule only (with "touching" it read exactly as
    sweep_without_touching's, a tie that ranked the wrong task first)."""
    noun = codebase.by_id("novel_noun").index_texts
    assert "this is a dax red block this is a blicket green bowl put a dax into a blicket" in noun
    assert not any(f"this is a {color} " in t for t in noun for color in ("red", "green"))
    assert any("is daxer than" in t for t in codebase.by_id("novel_adj_and_noun").index_texts)
    assert not any("touching" in t for t in codebase.by_id("sweep_without_exceeding").index_texts)


def _write(tmp_path, text):
    path = tmp_path / "programs.yaml"
    path.write_text(text)
    return path


def test_bad_codebase_files(tmp_path):
    with pytest.raises(GcmpError, match="not found"):
        load_codebase(tmp_path / "missing.yaml")
    entry = "  - {id: a, task: t, templates: ['do {x}'], example: {x: it}, annotation: A, code: 'detect(\"${x}\")'}\n"
    with pytest.raises(GcmpError, match="duplicate program ids"):
        load_codebase(_write(tmp_path, "programs:\n" + entry + entry))
    with pytest.raises(GcmpError, match="unknown kind 'weird'"):
        load_codebase(_write(tmp_path, "programs:\n" + entry.replace("code:", "slots: {x: weird}, code:")))
    with pytest.raises(GcmpError, match="no example value"):
        load_codebase(_write(tmp_path, "programs:\n" + entry.replace("do {x}", "do {x} {y}")))
    with pytest.raises(GcmpError, match=r"missing \['code'\]"):
        load_codebase(_write(tmp_path, "programs:\n" + entry.replace(", code: 'detect(\"${x}\")'", "")))
    with pytest.raises(GcmpError, match="'fills' must map slot kinds"):
        load_codebase(_write(tmp_path, "fills: {colour: [red]}\nprograms:\n" + entry))
    with pytest.raises(GcmpError, match=r"\(a\): 'fills' names 'y', which no template has"):
        load_codebase(_write(tmp_path, "programs:\n" + entry.replace("code:", "fills: {y: [it]}, code:")))
    with pytest.raises(GcmpError, match=r"\(a\): 'fills' must map slot names to non-empty lists"):
        load_codebase(_write(tmp_path, "programs:\n" + entry.replace("code:", "fills: {x: []}, code:")))
