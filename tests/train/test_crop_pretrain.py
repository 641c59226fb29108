"""Crop pretraining (`crop_pretrain`, `gcmp.train.crop_pretrain`) through the real `gcmp-train`: it
trains the crops' CNN and classes and nothing else, lowers their loss, is logged at step 0, runs
once (a resumed run does not run it again) and refuses bad values with the key."""

from __future__ import annotations

import json

import torch
from safetensors.torch import load_file

from gcmp.data_gen.reader import load_split
from gcmp.errors import run_cli
from gcmp.model import GCMP
from gcmp.train.config import CropPretrainConfig
from gcmp.train.cli import main
from gcmp.train.crop_pretrain import crop_parameters, crop_pools

CROPS = ("model.pointer.enabled=true", "model.pointer.refine=true", "model.pointer.word_match=true",
         "model.pointer.crops=true", "model.aux.enabled=true", "model.aux.tie_words=true",
         "model.aux.centre_cells=true", "eval.val_samples=0", "data.max_train_pairs=16")
# the main loop's steps change nothing: what differs between two runs is what pretraining did
FROZEN_LOOP = ("max_steps=1", "optim.lr_projector=0.0", "optim.lr_lm=0.0", "optim.lr_vision=0.0",
               "optim.weight_decay=0.0")
PRETRAIN = ("crop_pretrain.steps=12", "crop_pretrain.batch=16", "crop_pretrain.chunk=3", "crop_pretrain.epochs=2")


def _state(final) -> dict[str, torch.Tensor]:
    return {f"{f}:{k}": v for f in ("pointer.safetensors", "lm.safetensors", "vision.safetensors",
                                    "projector.safetensors") for k, v in load_file(final / f).items()}


def _crop_loss(model, data_dir) -> float:
    """The crop classes' loss on one fixed pool of the training split's crops."""
    crops, labels = next(crop_pools(model, load_split(str(data_dir), "train"), CropPretrainConfig(chunk=8), seed=5))
    with torch.no_grad():
        return float(model.pointer_head.crop_loss(model.pointer_head.refiner.embed_crops(crops.float()), labels))


def test_crop_pretraining_trains_the_crops_alone_and_lowers_their_loss(tiny_args, data_dir, tmp_path, capsys):
    plain, pre, again = tmp_path / "plain", tmp_path / "pre", tmp_path / "again"
    assert main(tiny_args(plain, *CROPS, *FROZEN_LOOP)) == 0
    capsys.readouterr()
    assert main(tiny_args(pre, *CROPS, *FROZEN_LOOP, *PRETRAIN)) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["crop_pretrain_s"] > 0 and summary["crop_pretrain_loss"] > 0
    first = json.loads((pre / "metrics.jsonl").read_text().splitlines()[0])
    assert first["step"] == 0 and first["crop_pretrain_loss"] == summary["crop_pretrain_loss"]

    before, after = _state(plain / "final"), _state(pre / "final")
    model = GCMP.from_pretrained(pre / "final")
    names = {id(p): n for n, p in model.pointer_head.named_parameters()}
    mine = {f"pointer.safetensors:{names[id(p)]}" for p in crop_parameters(model)}
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed and changed <= mine  # the CNN, its embedding, the crop classes; not refiner.fc, not the LM
    assert any(k.startswith("pointer.safetensors:refiner.cnn.") for k in changed)
    assert _crop_loss(model, data_dir) < _crop_loss(GCMP.from_pretrained(plain / "final"), data_dir)

    assert main(tiny_args(again, *CROPS, *FROZEN_LOOP, *PRETRAIN)) == 0  # same config and seed: same weights
    assert all(torch.equal(v, _state(again / "final")[k]) for k, v in after.items())


def test_a_resumed_run_does_not_pretrain_again(tiny_args, tmp_path):
    """Pretraining runs at step 0 only: a run taken back to its step-2 checkpoint (what a kill after
    it leaves) and resumed ends with the weights of the uninterrupted run, and logs pretraining once."""
    import shutil

    ref, out = tmp_path / "ref", tmp_path / "out"
    common = (*CROPS, *PRETRAIN, "checkpoint_every=2", "max_steps=4")
    assert main(tiny_args(ref, *common)) == 0
    shutil.copytree(ref, out)
    shutil.rmtree(out / "final")
    shutil.rmtree(out / "checkpoints" / "step-4")
    assert main(tiny_args(out, *common, "--resume")) == 0
    assert all(torch.equal(v, _state(out / "final")[k]) for k, v in _state(ref / "final").items())
    steps = [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert steps == [0, 1, 2, 3, 4]
    # killed before its first checkpoint: the resume starts over and logs pretraining once
    shutil.rmtree(out / "final")
    shutil.rmtree(out / "checkpoints")
    assert main(tiny_args(out, *common, "--resume")) == 0
    steps = [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert steps == [0, 1, 2, 3, 4]
    assert all(torch.equal(v, _state(out / "final")[k]) for k, v in _state(ref / "final").items())


def test_bad_crop_pretraining_values_are_one_line_errors(tiny_args, tmp_path, capsys):
    for more, key in [(("crop_pretrain.steps=3",), "crop_pretrain.steps"),  # without model.pointer.crops
                      ((*CROPS, "crop_pretrain.steps=3", "crop_pretrain.batch=0"), "crop_pretrain.batch"),
                      ((*CROPS, "crop_pretrain.steps=-1"), "crop_pretrain.steps"),
                      ((*CROPS, "crop_pretrain.steps=3", "crop_pretrain.lr=-0.1"), "crop_pretrain.lr")]:
        out = tmp_path / key
        assert run_cli(main, tiny_args(out, *more)) == 2
        err = capsys.readouterr().err.strip()
        assert key in err and len(err.splitlines()) == 1, err
        assert not out.exists()
