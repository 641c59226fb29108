"""The instruction rewriters."""

from __future__ import annotations

import pytest

from gcmp.errors import GcmpError
from ramp_lite.rewriter import LLMRewriter, load_rule_rewriter


@pytest.mark.parametrize("raw, core", [
    ("Could you please, if it's not too much trouble, put the red block into the green bowl",
     "put the red block into the green bowl"),
    ("Hey robot, place the striped star in the wooden pan.", "put the striped star into the wooden pan"),
    ("Would you mind turning the blue heart by 90°?", "rotate the blue heart by 90 degrees"),
    ("Please spin the polka dot block -30.5 degrees, thanks!", "rotate the polka dot block -30.5 degrees"),
    ("Kindly move every object having the same colour as the red star inside the bowl.",
     "put all objects with the same color as the red star into the bowl"),
    ("I'd like you to put the block that is in front of the cup in the box.",
     "put the block that is in front of the cup into the box"),
    ("Put the yellow block in the middle of the blue blocks in the bowl.",
     "put the yellow block in the middle of the blue blocks into the bowl"),
    ("First, put the x in the y, and then put the z into the same y.", "first put the x into the y then put the z into the same y"),
])
def test_rule_rewriter_keeps_action_and_objects(raw, core):
    assert load_rule_rewriter().rewrite(raw) == core


def test_rule_rewriter_keeps_template_slots():
    assert load_rule_rewriter().rewrite("Place the {obj} in the {container}, please.") == "put the {obj} into the {container}"


def test_rule_rewriter_from_file(tmp_path):
    rules = tmp_path / "rules.yaml"
    rules.write_text("replace: {shove: put}\ndrop: [oi]\n")
    assert load_rule_rewriter(rules).rewrite("Oi, shove the cup in the sink") == "put the cup in the sink"
    with pytest.raises(GcmpError, match="not found"):
        load_rule_rewriter(tmp_path / "missing.yaml")
    rules.write_text("replace: [a, b]\n")
    with pytest.raises(GcmpError, match="expected 'replace'"):
        load_rule_rewriter(rules)


class _Chat:
    def __init__(self, answer):
        self.answer, self.messages = answer, None

    def chat(self, messages):
        self.messages = messages
        return self.answer


def test_llm_rewriter_uses_the_soft_template():
    chat = _Chat('"Put the red block into the green bowl."\nextra line')
    out = LLMRewriter(chat).rewrite("Could you maybe put the red block in the green bowl?")
    assert out == "put the red block into the green bowl"
    prompt = chat.messages[0]["content"]
    for part in ("Scene:", "Description:", "Example:", "Instruction:", "Could you maybe put the red block"):
        assert part in prompt


def test_llm_rewriter_falls_back_on_an_empty_answer():
    assert LLMRewriter(_Chat("  \n")).rewrite("Please put the cup in the bowl") == "put the cup into the bowl"
