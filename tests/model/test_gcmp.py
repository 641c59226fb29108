"""GCMP: vision tokens, forward/backward, predict with scores, save/load round trips, clear errors."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import timm
import torch
from transformers import T5Config, T5ForConditionalGeneration

from gcmp.errors import GcmpError
from gcmp.model import GCMP, BoxCodec, Prediction
from gcmp.model.vision import VisionConfig, VisionEncoder


def _batch(model, images, texts, mode="box"):
    enc = model.tokenize_prompts(texts, mode)
    labels = model.tokenizer([BoxCodec.encode([[1, 2, 20, 30]], 60, 40)] * len(texts), return_tensors="pt")["input_ids"]
    return dict(input_ids=enc["input_ids"], attention_mask=enc["attention_mask"], labels=labels,
                pixel_values=model.preprocess(images))


def test_vision_tokens_come_from_second_to_last_block():
    cfg = VisionConfig(name="vit_tiny_patch16_224", model_kwargs=dict(img_size=32, patch_size=8, depth=3, embed_dim=32, num_heads=2))
    full = timm.create_model(cfg.name, num_classes=0, **cfg.model_kwargs).eval()
    enc = VisionEncoder(cfg, copy.deepcopy(full))
    assert len(enc.model.blocks) == 2  # the last block is pruned
    seen = {}
    full.blocks[-2].register_forward_hook(lambda m, i, o: seen.setdefault("out", o))
    x = torch.randn(2, 3, 32, 32)
    tokens = enc(x)
    full(x)
    assert tokens.shape == (2, 16, 32) and enc.num_tokens == 16 and enc.width == 32
    assert torch.allclose(tokens, seen["out"][:, full.num_prefix_tokens :], atol=1e-6)


def test_frozen_encoder_stays_in_eval_without_grads():
    enc = VisionEncoder(VisionConfig(model_kwargs=dict(img_size=32, patch_size=8, depth=2, embed_dim=32, num_heads=2)))
    enc.train()
    assert not enc.model.training
    assert not enc(torch.randn(1, 3, 32, 32)).requires_grad


def test_convolutional_encoder_map_is_flattened_to_tokens():
    enc = VisionEncoder(VisionConfig(name="resnet18", layer=-2))
    tokens = enc(torch.randn(1, 3, 64, 64))
    assert tokens.shape == (1, 16, 256) and enc.width == 256


def test_forward_loss_and_gradients_reach_every_part(tiny_config, tokenizer, images):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**{"lm.lora.enabled": True, "lm.lora.r": 2}), tokenizer)
    loss = model(**_batch(model, images, ["the red block"] * 3)).loss
    assert math.isfinite(loss.item())
    loss.backward()
    groups = model.parameter_groups()
    assert set(groups) == {"vision", "projector", "lora", "lm"}
    for name, params in groups.items():
        assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in params), name


def test_predict_returns_pixels_and_scores(tiny_model, images):
    preds = tiny_model.predict(images, ["the red block", "the leftmost object", "x"], num_beams=2, max_new_tokens=12)
    assert len(preds) == 3 and all(isinstance(p, Prediction) for p in preds)
    for p in preds:
        assert isinstance(p.raw_text, str) and p.points == []
        assert len(p.scores) == len(p.boxes)
        assert all(0.0 <= s <= 1.0 for s in p.scores)
        assert all(0 <= v <= 60 for b in p.boxes for v in b[0::2])
    points = tiny_model.predict(images[:1], ["the red block"], mode="point", num_beams=1, max_new_tokens=8)
    assert points[0].boxes == [] and len(points[0].scores) == len(points[0].points)
    with pytest.raises(GcmpError, match="mode"):
        tiny_model.predict(images[:1], ["x"], mode="mask")


def test_box_score_is_mean_probability_of_its_tokens(tiny_model):
    """A box's score is the geometric mean probability of the tokens that spell it (not ';', '▁' or '</s>')."""
    tok = tiny_model.tokenizer
    ids = tok("1,2,3,4;5,6,7,8", add_special_tokens=False)["input_ids"] + [tok.eos_token_id]
    assert tok.convert_ids_to_tokens(ids)[:9] == ["▁", "1", ",", "2", ",", "3", ",", "4", ";"]
    logp = np.log(np.linspace(0.5, 0.9, len(ids)))
    text, scored = tiny_model._scored_targets(ids, logp, "box")
    assert text == "1,2,3,4;5,6,7,8"
    assert [g for g, _ in scored] == [(1, 2, 3, 4), (5, 6, 7, 8)]
    assert scored[0][1] == pytest.approx(float(np.exp(logp[1:8].mean())))
    assert scored[1][1] == pytest.approx(float(np.exp(logp[9:16].mean())))


def test_save_load_reproduces_outputs_exactly(tiny_model, images, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    loaded = GCMP.from_pretrained(tmp_path / "m")
    batch = _batch(tiny_model, images, ["the red block"] * 3)
    with torch.no_grad():
        assert torch.equal(tiny_model(**batch).logits, loaded(**batch).logits)
    kwargs = dict(num_beams=3, max_new_tokens=10)
    texts = ["the red block", "every yellow object", "the leftmost object"]
    assert tiny_model.predict(images, texts, **kwargs) == loaded.predict(images, texts, **kwargs)


def test_checkpoint_has_a_model_card(tiny_model, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    card = (tmp_path / "m" / "README.md").read_text()
    assert card.startswith("---\nlibrary_name: gcmp")
    total = sum(p.numel() for p in tiny_model.projector.parameters())
    assert f"| projector | {total:,} |" in card and "GCMP.from_pretrained" in card


def test_reference_parts_are_not_copied(tiny_config, tokenizer, images, tmp_path):
    """Frozen encoder from a checkpoint_path and a frozen LM by name: only projector + LoRA adapter saved."""
    torch.manual_seed(1)
    vit_kwargs = dict(img_size=32, patch_size=8, depth=2, embed_dim=32, num_heads=2)  # with its 1000-class head
    vit_file = tmp_path / "vit.pth"
    torch.save(timm.create_model("vit_tiny_patch16_224", **vit_kwargs).state_dict(), vit_file)
    lm_dir = tmp_path / "t5"
    T5ForConditionalGeneration(T5Config(vocab_size=len(tokenizer), d_model=32, d_ff=64, d_kv=8, num_heads=4,
                                        num_layers=1, decoder_start_token_id=0)).save_pretrained(lm_dir)
    tokenizer.save_pretrained(lm_dir)
    cfg = tiny_config(**{"vision.checkpoint_path": str(vit_file), "vision.freeze": True, "lm.t5_config": {},
                         "lm.name": str(lm_dir), "lm.freeze": True, "lm.lora.enabled": True, "lm.lora.r": 2})
    model = GCMP.build(cfg).eval()
    assert set(model.parameter_groups()) == {"projector", "lora"}
    with torch.no_grad():  # make the adapter non-trivial (peft initialises lora_B to zero)
        for name, p in model.lm.named_parameters():
            if "lora_B" in name:
                p.normal_()
    model.save_pretrained(tmp_path / "m")
    files = {p.name for p in (tmp_path / "m").iterdir()}
    assert files == {"config.json", "projector.safetensors", "lm_adapter", "tokenizer", "README.md"}
    loaded = GCMP.from_pretrained(tmp_path / "m")
    batch = _batch(model, images, ["the red block"] * 3)
    with torch.no_grad():
        assert torch.equal(model(**batch).logits, loaded(**batch).logits)
    texts = ["the red block", "every yellow object", "x"]
    assert model.predict(images, texts, max_new_tokens=8) == loaded.predict(images, texts, max_new_tokens=8)


def test_incomplete_or_corrupt_checkpoint_names_the_file(tiny_model, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    (tmp_path / "m" / "lm.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(GcmpError, match="lm.safetensors"):
        GCMP.from_pretrained(tmp_path / "m")
    (tmp_path / "m" / "projector.safetensors").unlink()
    tiny_model.save_pretrained(tmp_path / "n")
    (tmp_path / "n" / "projector.safetensors").unlink()
    with pytest.raises(GcmpError, match="missing .*projector.safetensors"):
        GCMP.from_pretrained(tmp_path / "n")
    (tmp_path / "n" / "config.json").unlink()
    with pytest.raises(GcmpError, match="config.json"):
        GCMP.from_pretrained(tmp_path / "n")
    with pytest.raises(GcmpError, match="not found"):
        GCMP.from_pretrained(tmp_path / "nowhere")


def test_models_that_cannot_be_loaded_are_clear_errors(tiny_config, tokenizer, tmp_path):
    with pytest.raises(GcmpError, match="not_a_model"):
        GCMP.build(tiny_config(**{"vision.name": "not_a_model"}), tokenizer)
    missing = str(tmp_path / "no-such-t5")
    with pytest.raises(GcmpError, match="no-such-t5"):
        GCMP.build(tiny_config(**{"lm.t5_config": {}, "lm.name": missing}), tokenizer)
    with pytest.raises(GcmpError, match="checkpoint_path"):
        GCMP.build(tiny_config(**{"vision.checkpoint_path": str(tmp_path / "none.pth")}), tokenizer)


def test_save_from_a_full_state_dict(tiny_model, images, tmp_path):
    """The FSDP path: saving from a gathered state dict gives the same folder contents."""
    state = {k: v.clone() for k, v in tiny_model.state_dict().items()}
    tiny_model.save_pretrained(tmp_path / "m", state_dict=state)
    loaded = GCMP.from_pretrained(tmp_path / "m")
    batch = _batch(tiny_model, images, ["the red block"] * 3)
    with torch.no_grad():
        assert torch.equal(tiny_model(**batch).logits, loaded(**batch).logits)


def test_predict_keeps_best_beam_boxes_with_max_score_over_beams(tiny_model, images, monkeypatch):
    beams = iter([
        ("1,2,3,4", [((1, 2, 3, 4), 0.3)]),
        ("1,2,3,4;5,6,7,8", [((1, 2, 3, 4), 0.6), ((5, 6, 7, 8), 0.9)]),
        ("none", []),
    ])
    monkeypatch.setattr(tiny_model, "_scored_targets", lambda ids, logp, mode: next(beams))
    (pred,) = tiny_model.predict(images[:1], ["the red block"], num_beams=3, max_new_tokens=4)
    assert pred.raw_text == "1,2,3,4"
    assert pred.boxes == [BoxCodec.grid_to_pixels((1, 2, 3, 4), 60, 40)]
    assert pred.scores == [0.6]


def test_image_index_encodes_shared_images_once_with_the_same_result(tiny_model, images):
    model = tiny_model
    enc = model.tokenize_prompts(["the red block", "every yellow object", "the leftmost object"], "box")
    labels = model.tokenizer([BoxCodec.encode([[1, 2, 20, 30]], 60, 40)] * 3, return_tensors="pt")["input_ids"]
    pixels = model.preprocess(images[:2])
    with torch.no_grad():
        shared = model(**enc, labels=labels, pixel_values=pixels, image_index=torch.tensor([0, 1, 0]))
        full = model(**enc, labels=labels, pixel_values=pixels[[0, 1, 0]])
    assert torch.allclose(shared.logits, full.logits, atol=1e-5)


def test_conv_stem_replaces_the_patch_embedding_and_round_trips(tiny_config, tokenizer, images, tmp_path):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**{"vision.conv_stem": [8, 16, 16]}), tokenizer).eval()
    proj = model.vision.model.patch_embed.proj
    assert [m.stride for m in proj if isinstance(m, torch.nn.Conv2d)] == [(2, 2)] * 3 + [(1, 1)]
    assert model.vision(model.preprocess(images)).shape == (3, 16, 32)  # the 4x4 grid of 8 px patches, as before
    batch = _batch(model, images, ["the red block"] * 3)
    model(**batch).loss.backward()
    assert proj[0].weight.grad.abs().sum() > 0  # the stem trains with the encoder
    model.zero_grad()
    model.save_pretrained(tmp_path / "m")
    loaded = GCMP.from_pretrained(tmp_path / "m")
    assert isinstance(loaded.vision.model.patch_embed.proj, torch.nn.Sequential)
    with torch.no_grad():
        assert torch.equal(model(**batch).logits, loaded(**batch).logits)


@pytest.mark.parametrize("vision, message", [
    ({"conv_stem": [8, 16]}, "one width per halving of the patch size 8"),
    ({"conv_stem": [8, 0, 16]}, "widths must be positive"),
    ({"conv_stem": [8, 16, 16], "pretrained": True}, "only for an encoder trained from scratch"),
])
def test_bad_conv_stem_is_an_error_naming_the_key(tiny_config, tokenizer, vision, message):
    from gcmp.config import ConfigError

    with pytest.raises(ConfigError, match=message) as err:
        GCMP.build(tiny_config(**{f"vision.{k}": v for k, v in vision.items()}), tokenizer)
    assert "model.vision.conv_stem" in str(err.value)
