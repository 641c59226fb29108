"""The demonstration codebase: coverage of the suite, slots, template matching."""

from __future__ import annotations

import pytest

from gcmp.errors import GcmpError
from ramp_lite.codebase import load_codebase
from ramp_lite.rewriter import load_rule_rewriter
from ramp_lite.sandbox import check_program

SUITE = ("visual_manipulation", "scene_understanding", "rotate", "rearrange", "rearrange_then_restore", "novel_adj",
         "novel_noun", "novel_adj_and_noun", "twist", "follow_motion", "follow_order", "sweep_without_exceeding",
         "sweep_without_touching", "same_texture", "same_shape", "manipulate_old_neighbor",
         "pick_in_order_then_restore", "same_color", "interfering_manipulation", "spatial", "knowledge")


def test_covers_the_suite_and_has_distractors(codebase):
    assert set(codebase.tasks) == set(SUITE)
    distractors = [p for p in codebase if p.distractor]
    assert len(distractors) >= 15
    assert len({p.task for p in distractors}) >= 10


def test_task_demonstrations_pass_the_sandbox_check(codebase):
    for program in codebase:
        if not program.distractor:
            check_program(program.example_code)


def test_match_and_instantiate(codebase):
    program = codebase.by_id("rotate_by_degrees")
    slots = program.match("Rotate the orange star by -30.5 degrees.")
    assert slots == {"obj": "orange star", "angle": "-30.5"}
    assert "rotate(obj, -(-30.5))" in program.instantiate(slots)  # VIMA turns clockwise
    assert program.match("rotate the orange star by many degrees") is None  # angle must be a number


def test_repeated_slot_must_repeat_the_same_words(codebase):
    program = codebase.by_id("manipulate_old_neighbor")
    text = "first put the red block into the green bowl then put the object that was previously at its {} into the same {}"
    assert program.match(text.format("left", "green bowl"))["direction"] == "left"
    assert program.match(text.format("left", "blue bowl")) is None
    assert program.match(text.format("upwards", "green bowl")) is None  # not a direction


def test_slot_values_cannot_break_out_of_the_string(codebase):
    program = codebase.by_id("visual_manipulation_box")
    assert program.match('put the x"); import os; ("y into the bowl') is None
    assert program.match("put the x\\ into the bowl") is None


def test_match_through_the_rewriter(codebase):
    rewriter = load_rule_rewriter()
    program = codebase.by_id("visual_manipulation_point")
    slots = program.match(rewriter.rewrite("Hey robot, please drop the blue heart inside the yellow pan!"),
                          canonicalize=rewriter.rewrite)
    assert slots == {"obj": "blue heart", "container": "yellow pan"}


def test_documents_leave_out_example_values(codebase):
    program = codebase.by_id("visual_manipulation_box")
    assert "red block" in program.instruction and "red block" not in program.document
    assert program.document.startswith("put the object into the container")
    spatial = codebase.by_id("spatial_relation").document
    assert "in front of" in spatial and "behind" in spatial  # one phrasing per relation word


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
