"""Dense auxiliary head: per-patch labels from object boxes, its loss, save/load, off by default."""

from __future__ import annotations

import math

import pytest
import torch

from gcmp.errors import ConfigError
from gcmp.model import GCMP, BoxCodec
from gcmp.model.aux_head import IGNORE, patch_labels, spoken_word, target_patch_labels

AUX = {"aux.enabled": True, "aux.colors": ["red", "blue"], "aux.shapes": ["block", "ball"]}


def _obj(color, shape, bbox, referable=True):
    return {"color": color, "shape": shape, "bbox": bbox, "referable": referable}


def test_patch_labels_rasterise_boxes_smallest_on_top():
    objects = [
        _obj("red", "block", [0, 0, 16, 16]),      # covers the whole 2x2 grid of a 16x16 image
        _obj("blue", "ball", [8, 8, 16, 16]),      # bottom-right patch, smaller: wins there
        _obj("blue", "block", [0, 0, 4, 4], referable=False),  # not referable: ignored
        _obj("green", "ball", [0, 8, 7, 16]),      # colour outside the vocabulary: ignored colour
    ]
    labels = patch_labels(objects, 16, 16, (2, 2), ["red", "blue"], ["block", "ball"])
    assert labels.tolist() == [[1, 1], [1, 1], [IGNORE, 2], [2, 2]]
    assert patch_labels([], 16, 16, (2, 2), ["red"], ["block"]).eq(0).all()
    for obj, texture in zip(objects, ["swirl", "plain", "plain", "stripes"]):
        obj["texture"] = texture
    labels = patch_labels(objects, 16, 16, (2, 2), ["red", "blue"], ["block", "ball"],
                          [("texture", ["plain", "swirl"])])
    assert labels[:, 2].tolist() == [2, 2, IGNORE, 1]


def test_centre_cells_label_an_object_smaller_than_a_cell():
    # a 3x5 px object in the top-right 8 px cell of a 16x16 image: its box holds no cell centre
    objects = [_obj("red", "block", [0, 0, 16, 16]), _obj("blue", "ball", [13, 1, 16, 6])]
    plain = patch_labels(objects, 16, 16, (2, 2), ["red", "blue"], ["block", "ball"])
    assert plain.tolist() == [[1, 1], [1, 1], [1, 1], [1, 1]]  # the ball is labelled nowhere
    labels = patch_labels(objects, 16, 16, (2, 2), ["red", "blue"], ["block", "ball"], centre_cells=True)
    assert labels.tolist() == [[1, 1], [2, 2], [1, 1], [1, 1]]  # its centre cell, the smaller object on top


def test_texture_and_category_classes_are_tied_to_the_templates_words(tiny_config, tokenizer, images):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**AUX, **{"aux.tie_words": True, "aux.texture": True, "aux.textures": ["plain", "swirl"],
                                             "aux.category": True, "aux.categories": ["fruit", "tool"]}), tokenizer)
    assert spoken_word("texture", "swirl") == "swirly" and spoken_word("texture", "polka_dot") == "polka-dot"
    assert spoken_word("category", "tool") == "tool" and spoken_word("shape", "letter_A") == "letter A"
    swirly = tokenizer(" swirly", add_special_tokens=False)["input_ids"]
    tool = tokenizer(" tool", add_special_tokens=False)["input_ids"]
    assert model.aux_head.extra["texture"].word_ids[1, : len(swirly)].tolist() == swirly
    assert model.aux_head.extra["category"].word_ids[1, : len(tool)].tolist() == tool
    n = model.vision.num_tokens
    enc = model.tokenize_prompts(["the swirly block"] * 3, "box")
    labels = model.tokenizer([BoxCodec.encode([[1, 2, 20, 30]], 60, 40)] * 3, return_tensors="pt")["input_ids"]
    batch = dict(input_ids=enc["input_ids"], attention_mask=enc["attention_mask"], labels=labels,
                 pixel_values=model.preprocess(images))
    losses = [model(**batch, aux_labels=torch.randint(0, 3, (3, n, c))).aux_loss for c in (2, 3, 4)]
    assert losses[0] < losses[1] < losses[2]  # each extra column adds its head's cross-entropy
    losses[2].backward()
    assert model.aux_head.extra["category"].background.grad.abs().sum() > 0


def test_aux_loss_trains_the_head_and_survives_save_load(tiny_config, tokenizer, images, tmp_path):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**AUX), tokenizer)
    n = model.vision.num_tokens
    assert model.vision.grid == (4, 4) and n == 16
    enc = model.tokenize_prompts(["the red block"] * 3, "box")
    labels = model.tokenizer([BoxCodec.encode([[1, 2, 20, 30]], 60, 40)] * 3, return_tensors="pt")["input_ids"]
    aux_labels = torch.randint(0, 3, (3, n, 2))
    batch = dict(input_ids=enc["input_ids"], attention_mask=enc["attention_mask"], labels=labels,
                 pixel_values=model.preprocess(images))
    assert "aux_loss" not in model(**batch)  # no labels given: no aux loss
    out = model(**batch, aux_labels=aux_labels)
    assert math.isfinite(out.aux_loss.item()) and out.aux_loss.item() > 0
    out.aux_loss.backward()
    assert model.aux_head.color.weight.grad.abs().sum() > 0
    assert model.vision.model.patch_embed.proj.weight.grad.abs().sum() > 0  # it reaches the encoder
    assert any(p is model.aux_head.color.weight for p in model.parameter_groups()["projector"])

    with torch.no_grad():
        model.aux_head.shape.bias.fill_(0.25)
    model.save_pretrained(tmp_path / "m")
    assert (tmp_path / "m" / "aux.safetensors").is_file()
    loaded = GCMP.from_pretrained(tmp_path / "m")
    assert loaded.config.aux.colors == ["red", "blue"]
    assert torch.equal(loaded.aux_head.shape.bias, model.aux_head.shape.bias)
    assert loaded.aux_head.color.out_features == 3 and loaded.aux_head.shape.out_features == 3


def test_aux_on_encoder_outputs(tiny_config, tokenizer, images):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**AUX, **{"aux.on": "encoder"}), tokenizer)
    enc = model.tokenize_prompts(["the red block"] * 3, "box")
    labels = model.tokenizer(["none"] * 3, return_tensors="pt")["input_ids"]
    out = model(input_ids=enc["input_ids"], attention_mask=enc["attention_mask"], labels=labels,
                pixel_values=model.preprocess(images), aux_labels=torch.ones(3, 16, 2, dtype=torch.long))
    out.aux_loss.backward()
    # the encoder-side head's gradient flows through the T5 encoder
    assert model.base_lm.encoder.block[0].layer[0].SelfAttention.q.weight.grad.abs().sum() > 0


def test_aux_is_off_by_default(tiny_model, tmp_path):
    assert tiny_model.aux_head is None
    tiny_model.save_pretrained(tmp_path / "m")
    assert not (tmp_path / "m" / "aux.safetensors").exists()
    assert GCMP.from_pretrained(tmp_path / "m").aux_head is None


def test_target_patch_labels_and_loss(tiny_config, tokenizer, images):
    assert target_patch_labels([[8, 0, 16, 8]], 16, 16, (2, 2)).tolist() == [0, 1, 0, 0]
    assert target_patch_labels([], 16, 16, (2, 2)).tolist() == [0, 0, 0, 0]
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**AUX, **{"aux.on": "encoder", "aux.target": True}), tokenizer)
    enc = model.tokenize_prompts(["the red block"] * 3, "box")
    labels = model.tokenizer(["none"] * 3, return_tensors="pt")["input_ids"]
    batch = dict(input_ids=enc["input_ids"], attention_mask=enc["attention_mask"], labels=labels,
                 pixel_values=model.preprocess(images))
    aux = torch.zeros(3, 16, 3, dtype=torch.long)
    base = model(**batch, aux_labels=aux[..., :2]).aux_loss
    aux[:, 5, 2] = 1
    with_target = model(**batch, aux_labels=aux).aux_loss
    with_target.backward()
    assert with_target > base and model.aux_head.target.weight.grad.abs().sum() > 0


def test_target_needs_encoder_tokens(tiny_config):
    with pytest.raises(ConfigError, match="model.aux.target"):
        tiny_config(**AUX, **{"aux.target": True})


def test_word_tied_aux_head_scores_patches_against_the_word_embeddings(tiny_config, tokenizer, images, tmp_path):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**AUX, **{"aux.tie_words": True}), tokenizer)
    head = model.aux_head.color
    emb = model.lm.get_input_embeddings()
    red = tokenizer(" red", add_special_tokens=False)["input_ids"]
    assert head.word_ids[0, : len(red)].tolist() == red
    # a token equal to the embedding of "red" scores "red" (class 1) above "blue"
    with torch.no_grad():
        emb.weight[red[0]] = 3.0 * torch.nn.functional.normalize(emb.weight[red[0]], dim=0)
    logits = head(emb.weight[red[0]][None, None].float())
    assert logits[0, 0, 1] > logits[0, 0, 2]
    n = model.vision.num_tokens
    enc = model.tokenize_prompts(["the red block"] * 3, "box")
    labels = model.tokenizer([BoxCodec.encode([[1, 2, 20, 30]], 60, 40)] * 3, return_tensors="pt")["input_ids"]
    out = model(input_ids=enc["input_ids"], attention_mask=enc["attention_mask"], labels=labels,
                pixel_values=model.preprocess(images), aux_labels=torch.randint(0, 3, (3, n, 2)))
    emb.weight.grad = None
    out.aux_loss.backward()
    assert emb.weight.grad[red[0]].abs().sum() > 0  # the aux loss trains the word embeddings too
    model.save_pretrained(tmp_path / "m")
    loaded = GCMP.from_pretrained(tmp_path / "m")
    x = torch.randn(1, 2, emb.weight.shape[1])
    assert torch.equal(loaded.aux_head.color(x), model.aux_head.color(x))
