"""Training with the dense auxiliary loss: vocabularies from the data, loss logged, head saved."""

from __future__ import annotations

import json

from gcmp.model import GCMP
from gcmp.train.cli import main


def test_train_with_aux_loss(tiny_args, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(tiny_args(out, "model.aux.enabled=true", "model.aux.weight=1.0", "flush_denormal=true",
                          "num_threads=1")) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["aux_loss"] > 0
    lines = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert all("aux_loss" in m for m in lines if "loss" in m)
    model = GCMP.from_pretrained(out / "final")
    assert model.aux_head is not None and model.config.aux.colors and model.config.aux.shapes


def test_text_coordinates_without_aux_or_pointer(tiny_args, tmp_path, capsys):
    """The plain GCMP (boxes spelled as BoxCodec digits, no extra heads) still trains and saves."""
    out = tmp_path / "run"
    assert main(tiny_args(out, "model.aux.enabled=false", "model.pointer.enabled=false")) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert "aux_loss" not in summary and "pointer_loss" not in summary
    assert not (out / "final" / "aux.safetensors").exists()
    assert not (out / "final" / "pointer.safetensors").exists()
    assert type(GCMP.from_pretrained(out / "final")) is GCMP  # the paper's model class, not PointerGCMP


def test_train_with_target_aux_loss(tiny_args, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(tiny_args(out, "model.aux.enabled=true", "model.aux.on=encoder", "model.aux.target=true")) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["aux_loss"] > 0
    assert GCMP.from_pretrained(out / "final").aux_head.target is not None
