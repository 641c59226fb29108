"""The real `gcmp-train` entry point on tiny data: training, outputs, trackers, bad input."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest
import torch

from gcmp.errors import run_cli
from gcmp.model import GCMP
from gcmp.train.cli import main


def _metrics(out):
    return [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]


def test_train_end_to_end(tiny_args, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(tiny_args(out, "checkpoint_every=2", "eval.every=2", "tracking.log_with=[tensorboard]")) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["steps"] == 4 and summary["final_dir"] == str(out / "final")

    rows = _metrics(out)
    losses = [r["loss"] for r in rows if "loss" in r]
    assert len(losses) == 4 and all(l > 0 for l in losses)
    evals = [r for r in rows if "val_loss" in r]
    assert [r["step"] for r in evals] == [2, 4] and all(0 <= r["val_acc50"] <= 1 for r in evals)
    lr = [r["lr_projector"] for r in rows if "lr_projector" in r]
    assert lr[0] > lr[-1]  # cosine decay after one warmup step

    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["step-2", "step-4"]
    assert (out / "config.yaml").is_file()
    assert list(out.rglob("events.out.tfevents*")), "tensorboard tracker wrote no events"

    model = GCMP.from_pretrained(out / "final")
    pred = model.predict([torch.zeros(48, 48, 3, dtype=torch.uint8).numpy()], ["the red block"], num_beams=2,
                         max_new_tokens=8)
    assert len(pred) == 1 and isinstance(pred[0].raw_text, str)


def test_overrides_and_unknown_keys(tiny_args, tmp_path, capsys):
    assert run_cli(main, tiny_args(tmp_path / "r", "optim.not_a_key=1")) == 2
    assert "optim.not_a_key" in capsys.readouterr().err
    assert run_cli(main, tiny_args(tmp_path / "r", "effective_batch_size=3")) == 2
    assert "effective_batch_size" in capsys.readouterr().err


def test_missing_dataset_folder_is_one_line_error(tiny_args, tmp_path, capsys):
    args = tiny_args(tmp_path / "r") + [f"data_dir={tmp_path / 'missing'}"]
    assert run_cli(main, args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(tmp_path / "missing") in err


def test_dataset_without_required_columns(data_dir, tiny_args, tmp_path, capsys):
    bad = tmp_path / "bad"
    (bad / "data").mkdir(parents=True)
    for f in (data_dir / "data").glob("train-*.parquet"):
        table = pq.read_table(f)
        pq.write_table(table.drop(["expressions"]), bad / "data" / f.name)
    assert run_cli(main, tiny_args(tmp_path / "r") + [f"data_dir={bad}"]) == 2
    assert "expressions" in capsys.readouterr().err


def test_wandb_tracker_offline(tiny_args, tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    out = tmp_path / "run"
    assert main(tiny_args(out, "max_steps=2", "eval.val_samples=0", "tracking.log_with=[wandb]")) == 0
    runs = list((out / "wandb").glob("offline-run-*"))
    assert runs and list(runs[0].glob("*.wandb")), "wandb wrote no offline run"


def test_lora_with_gradient_checkpointing(tiny_args, tmp_path):
    """Frozen base LM + LoRA + frozen encoder: only projector and adapters train, with their own LRs."""
    out = tmp_path / "run"
    args = tiny_args(out, "max_steps=2", "eval.val_samples=0", "gradient_checkpointing=true",
                     "model.vision.freeze=true", "model.lm.freeze=true", "model.lm.lora.enabled=true",
                     "model.lm.lora.r=2", "optim.lr_lora=5.0e-3", "optim.lr_projector=1.0e-3", "optim.warmup_steps=0")
    assert main(args) == 0
    row = _metrics(out)[0]
    assert {k for k in row if k.startswith("lr_")} == {"lr_lora", "lr_projector"}
    assert row["lr_lora"] == pytest.approx(5 * row["lr_projector"])  # same schedule, own base LRs
    model = GCMP.from_pretrained(out / "final")
    assert set(model.parameter_groups()) == {"projector", "lora"}


def test_model_that_cannot_be_loaded_offline(tiny_args, tmp_path, capsys):
    missing = tmp_path / "no-such-t5"
    assert run_cli(main, tiny_args(tmp_path / "r", f"model.lm.name={missing}")) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(missing) in err
