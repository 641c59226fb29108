"""The run folder is protected: a fresh run never writes into another run, a resume never continues
with a changed config, every damaged checkpoint file is a one-line error naming it, bad values are
refused, and every step checkpoint is a model folder `GCMP.from_pretrained` loads."""

from __future__ import annotations

import json
import shutil

import pytest
import torch
import yaml
from safetensors.torch import load_file

from gcmp.errors import run_cli
from gcmp.model import GCMP
from gcmp.train.cli import main

RUN = ("max_steps=4", "checkpoint_every=2", "eval.val_samples=0", "data.max_train_pairs=16", "num_threads=1")


@pytest.fixture(scope="module")
def finished_run(tiny_args, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "run"
    assert main(tiny_args(out, *RUN)) == 0
    return out


def _snapshot(run):
    return {p.relative_to(run).as_posix(): p.read_bytes() for p in run.rglob("*") if p.is_file()}


def _one_line_error(capsys, *words):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    for word in words:
        assert word in err, err
    return err


def test_fresh_run_refuses_a_used_output_dir_and_overwrite_replaces_it(finished_run, tiny_args, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    before = _snapshot(run)
    assert run_cli(main, tiny_args(run, *RUN)) == 2
    _one_line_error(capsys, str(run), "--resume", "--overwrite")
    assert _snapshot(run) == before  # nothing written
    assert run_cli(main, tiny_args(run, "--overwrite", "max_steps=1", "eval.val_samples=0", "checkpoint_every=0")) == 0
    assert not (run / "checkpoints").exists()  # the old run's checkpoints went with it
    assert [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()] == [1]


def test_resume_refuses_a_changed_config_before_writing_anything(finished_run, tiny_args, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    before = _snapshot(run)
    assert run_cli(main, tiny_args(run, *RUN, "--resume", "seed=9", "optim.lr_lm=0.5")) == 2
    _one_line_error(capsys, "seed (0 -> 9)", "optim.lr_lm (0.001 -> 0.5)", "max_steps")
    assert _snapshot(run) == before
    # keys documented as safe may change: the run goes on to the new max_steps
    assert run_cli(main, tiny_args(run, *RUN, "--resume", "max_steps=5", "tracking.log_every=2")) == 0
    assert yaml.safe_load((run / "config.yaml").read_text())["max_steps"] == 5
    assert [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3, 4, 5]


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _flip(path):
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))


DAMAGE = [
    ("training_state/model.safetensors", _truncate, "truncated"),
    ("training_state/random_states_0.pkl", _truncate, "truncated"),
    ("training_state/optimizer.bin", _flip, "contents changed"),
    ("lm.safetensors", _truncate, "truncated"),
    ("train_state.json", lambda p: p.write_text("{not json"), "corrupt checkpoint file"),
]


@pytest.mark.parametrize("name, damage, says", DAMAGE, ids=[d[0] for d in DAMAGE])
def test_a_damaged_checkpoint_file_is_a_one_line_error_naming_it(finished_run, tiny_args, tmp_path, capsys,
                                                                 name, damage, says):
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    damage(run / "checkpoints" / "step-4" / name)
    before = _snapshot(run)
    assert run_cli(main, tiny_args(run, *RUN, "--resume", "max_steps=6")) == 2
    _one_line_error(capsys, str(run / "checkpoints" / "step-4" / name), says)
    assert _snapshot(run) == before


def test_every_step_checkpoint_is_a_model_folder(finished_run):
    steps = sorted(p.name for p in (finished_run / "checkpoints").iterdir())
    assert steps == ["step-2", "step-4"]
    for name in ("config.json", "lm.safetensors", "projector.safetensors", "tokenizer"):
        assert (finished_run / "checkpoints" / "step-2" / name).exists()
    model = GCMP.from_pretrained(finished_run / "checkpoints" / "step-2")
    pred = model.predict([torch.zeros(48, 48, 3, dtype=torch.uint8).numpy()], ["the red block"], mode="box")
    assert isinstance(pred[0].raw_text, str)
    # the last step's model folder holds the final weights
    for f in (finished_run / "final").glob("*.safetensors"):
        a, b = load_file(f), load_file(finished_run / "checkpoints" / "step-4" / f.name)
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), f.name
    state = json.loads((finished_run / "checkpoints" / "step-4" / "train_state.json").read_text())
    assert state["step"] == 4 and "training_state/optimizer.bin" in state["files"]


def test_saved_weights_have_the_same_bytes_every_time(finished_run, tmp_path):
    # tied weights: safetensors would write their names as metadata in a random order
    model = GCMP.from_pretrained(finished_run / "final")
    weights = lambda d: {p.name: p.read_bytes() for p in d.glob("*.safetensors")}  # noqa: E731
    first = weights(finished_run / "final")
    for k in range(4):
        model.save_pretrained(tmp_path / str(k))
        assert weights(tmp_path / str(k)) == first


@pytest.mark.parametrize("override, key", [
    ("optim.lr_lm=-1", "optim.lr_lm"), ("optim.betas=[0.9, 1.5]", "optim.betas[1]"),
    ("optim.weight_decay=-0.1", "optim.weight_decay"),
    ("model.lm.t5_config.num_layer=7", "model.lm.t5_config.num_layer"),
])
def test_bad_values_are_refused_naming_the_key(tiny_args, tmp_path, capsys, override, key):
    assert run_cli(main, tiny_args(tmp_path / "r", override)) == 2
    _one_line_error(capsys, f"'{key}'")
    assert not (tmp_path / "r").exists()
