"""templates.yaml: loading errors, words from object fields, rendering variants."""

import dataclasses

import numpy as np
import pytest
import yaml

from expr_scenes import graph, obj
from gcmp.data_gen.expressions import ExpressionConfig, ExpressionEngine
from gcmp.data_gen.templates import DEFAULT_TEMPLATES, desc_of, load_templates
from gcmp.errors import GcmpError


def write_variant(tmp_path, edit):
    data = yaml.safe_load(DEFAULT_TEMPLATES.read_text())
    edit(data)
    path = tmp_path / "templates.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["templates"].append(dict(d["templates"][0])), "duplicate template id 'simple_the'"),
    (lambda d: d["templates"][0].update(text="the {thing}"), "unknown slot {thing}"),
    (lambda d: d["templates"][0].update(text="the [{target}"), "missing ']'"),
    (lambda d: d["templates"][0].update(text="the {target} [that] you can see"), "put the space inside"),
    (lambda d: d["templates"][0].update(type="fancy"), "type must be one of"),
    (lambda d: d["templates"][0].update(builder="magic"), "unknown builder 'magic'"),
    (lambda d: d["templates"][0].update(text="the {target} near the {anchor}"), "builder unique_desc needs the slots"),
    (lambda d: d["words"]["shape"].update(sphere=["ball", "cube"]), "word 'cube' names both"),
    (lambda d: d["words"].pop("rel"), "words.rel must be"),
    (lambda d: d["facts"]["edible"].pop("vp"), "facts.edible.vp"),
])
def test_bad_templates_file_names_what_is_wrong(tmp_path, edit, message):
    path = write_variant(tmp_path, edit)
    with pytest.raises(GcmpError, match=message.replace("{", r"\{").replace("[", r"\[")):
        ExpressionEngine(ExpressionConfig(), templates_path=path)


def test_missing_templates_file(tmp_path):
    with pytest.raises(GcmpError, match="templates file not found"):
        load_templates(tmp_path / "none.yaml")


def test_a_user_template_is_used_and_understood(tmp_path):
    path = write_variant(tmp_path, lambda d: d["templates"].append(
        {"id": "simple_please", "type": "simple", "builder": "unique_desc", "text": "(the|this) {target}, please"}))
    engine = ExpressionEngine(ExpressionConfig(per_scene=3), templates_path=path)
    g = graph(obj(0, "block", "red", 0.0, 0.0), obj(1, "cup", "blue", 0.2, 0.0), obj(2, "star", "green", -0.2, 0.1))
    exprs = engine.generate(g, np.random.default_rng(0), allowed_templates=["simple_please"])
    assert exprs and all(e.text.endswith(", please") for e in exprs)
    assert engine.resolve("this red cube, please", g) == [0]


def test_words_come_from_the_objects_fields():
    templates = load_templates()
    engine = ExpressionEngine()
    g = graph(obj(0, "letter_A", "red", 0.0, 0.0), obj(1, "cup", "blue", 0.2, 0.0), obj(2, "pen", "gray", 0.3, 0.0))
    vocab = engine.vocabulary(g)
    rng = np.random.default_rng(0)
    assert vocab.say_desc(desc_of(color="red", shape="letter_A"), False, rng) == "red letter A"
    assert vocab.say_desc(desc_of(shape="letter_A"), True, rng) == "letter As"
    assert vocab.say_desc(desc_of(shape="pen"), True, rng) == "pens"
    assert {vocab.say_desc(desc_of(texture="polka_dot"), False, np.random.default_rng(s)) for s in range(20)} == {
        "polka-dot object", "polka-dot thing", "polka dot object", "polka dot thing", "dotted object", "dotted thing"}
    assert templates.vocab.plural("knife") == "knives"
    assert templates.vocab.plural("cross") == "crosses"
    assert templates.vocab.plural("piece of fruit") == "pieces of fruit"


def test_a_scene_value_keeps_its_own_name_as_a_word():
    # templates.yaml lets a cup be called a "mug"; a scene with a real mug asset must not
    engine = ExpressionEngine()
    mug = dataclasses.replace(obj(1, "cup", "blue", 0.2, 0.0), name="mug", shape="mug")
    g = graph(obj(0, "cup", "red", 0.0, 0.0), mug)
    vocab = engine.vocabulary(g)
    words = {vocab.say("shape", "cup", np.random.default_rng(s)) for s in range(20)}
    assert words == {"cup"}
    assert engine.resolve("the mug", g) == [1]
    assert engine.resolve("the cup", g) == [0]


def test_optional_parts_and_alternatives_all_appear():
    engine = ExpressionEngine(ExpressionConfig(per_scene=1, no_target_rate=0.0, multi_target_rate=0.0))
    g = graph(obj(0, "block", "red", 0.0, 0.0), obj(1, "cup", "blue", 0.2, 0.0), obj(2, "star", "green", -0.2, 0.1))
    texts = set()
    for seed in range(60):
        for e in engine.generate(g, np.random.default_rng(seed), allowed_templates=["simple_table", "simple_see"]):
            texts.add(e.text)
    assert any(t.endswith(" lying on the table") for t in texts)
    assert any(t.endswith(" on the table") and "lying" not in t for t in texts)
    assert any(t.endswith(" that you can see") for t in texts)
    assert any(t.endswith(" you can see") and "that" not in t for t in texts)
    assert any(" cube " in t for t in texts) and any(" block " in t for t in texts)
