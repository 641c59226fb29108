"""The offline tokenizer (digits split, save/load round trip) and the audit command."""

import json

from gcmp.model.box_codec import BoxCodec
from gcmp.model.cli import main as model_main
from gcmp.model.tokenizer import audit_tokenizer, build_tokenizer, load_tokenizer


def test_digits_are_single_tokens_and_words_whole(tokenizer):
    ids = tokenizer("123,45", add_special_tokens=False)["input_ids"]
    pieces = [p.lstrip("▁") for p in tokenizer.convert_ids_to_tokens(ids)]
    assert [p for p in pieces if p] == ["1", "2", "3", ",", "4", "5"]
    assert tokenizer.convert_ids_to_tokens(tokenizer("the block")["input_ids"]) == ["▁the", "▁block", "</s>"]


def test_unknown_words_are_spelled_not_unk(tokenizer):
    ids = tokenizer("the zebra", add_special_tokens=False)["input_ids"]
    assert tokenizer.unk_token_id not in ids
    assert tokenizer.decode(ids) == "the zebra"


def test_save_load_round_trip(tokenizer, tmp_path):
    tokenizer.save_pretrained(tmp_path / "tok")
    loaded = load_tokenizer(tmp_path / "tok")
    text = "box: the red block 12,34,56,78;none"
    assert loaded(text)["input_ids"] == tokenizer(text)["input_ids"]
    assert len(loaded) == len(tokenizer)


def test_audit_reports_clean_round_trip(tokenizer):
    targets = [("box", BoxCodec.encode([[1, 2, 30, 40], [5, 5, 9, 9]], 64, 64)), ("point", "12,34"), ("box", "none")]
    report = audit_tokenizer(tokenizer, ["the red block"], targets)
    assert report["unk_rate"] == 0.0
    assert report["target_roundtrip_errors"] == 0 and report["text_roundtrip_errors"] == 0
    assert report["tokens_per_box"] > 10  # digits split: at least one token per digit


def test_audit_counts_unknown_characters():
    tok = build_tokenizer(["red"])
    report = audit_tokenizer(tok, ["red ☃"], [])
    assert report["unk_rate"] > 0 and report["text_roundtrip_errors"] == 1


def test_audit_cli(tokenizer, synthetic_data, tmp_path, capsys):
    tokenizer.save_pretrained(tmp_path / "tok")
    assert model_main(["audit-tokenizer", "--tokenizer", str(tmp_path / "tok"), "--data", str(synthetic_data)]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["texts"] > 0 and report["target_roundtrip_errors"] == 0
    assert report["tokens_per_box"] > 0 and report["tokens_per_point"] > 0
