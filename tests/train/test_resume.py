"""Bit-reproducible CPU training: the same config and seed give identical weights, and a run killed
with SIGKILL and resumed ends like the uninterrupted one. Weights are compared with `==`.

CPU results depend on the number of torch threads (matrix products and LayerNorm's backward
split their sums by thread): each run below starts with another thread count in the process
than the run it is compared with, and must use the number the first run recorded."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
import yaml
from safetensors.torch import load_file

from gcmp.train.cli import main

EXTRA = ("max_steps=8", "checkpoint_every=2", "data.max_train_pairs=16", "eval.val_samples=0")


def _weights(final):
    return {name: load_file(final / name) for name in ("lm.safetensors", "projector.safetensors", "vision.safetensors")}


def _assert_same_weights(a_dir, b_dir, what):
    a, b = _weights(a_dir), _weights(b_dir)
    for name in a:
        assert a[name].keys() == b[name].keys()
        for key in a[name]:
            assert torch.equal(a[name][key], b[name][key]), f"{name}:{key} differs {what}"


def _steps(run):
    return [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_same_seed_and_killed_then_resumed_runs_give_identical_weights(tiny_args, tmp_path):
    # reference: uninterrupted, in-process, one torch thread (2 epochs of 4 steps, grad accumulation 2)
    ref = tmp_path / "ref"
    torch.set_num_threads(1)
    assert main(tiny_args(ref, *EXTRA)) == 0
    saved = ref / "config.yaml"
    assert yaml.safe_load(saved.read_text())["num_threads"] == 1  # recorded: results depend on it

    # the same config and seed (the run's own config.yaml) in a process with two threads
    torch.set_num_threads(2)
    again = tmp_path / "again"
    assert main(["--config", str(saved), f"output_dir={again}"]) == 0
    _assert_same_weights(ref / "final", again / "final", "between two runs of the same config and seed")

    # the real entry point in a subprocess (one thread by default there), SIGKILLed after its first checkpoint
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "gcmp.train", *tiny_args(out, *EXTRA)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    deadline = time.time() + 240
    while not (out / "checkpoints" / "step-2").exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out / "checkpoints" / "step-2").exists(), proc.stderr.read().decode()[-2000:]
    assert not (out / "final").exists(), "run finished before it could be killed"

    # resumed in this process, which now runs two threads: the run goes on with its recorded one
    assert main(tiny_args(out, *EXTRA, "--resume")) == 0
    _assert_same_weights(ref / "final", out / "final", "after SIGKILL and --resume")
    assert _steps(out) == _steps(ref) == list(range(1, 9))
    last = lambda d: json.loads((d / "checkpoints" / "step-8" / "train_state.json").read_text())
    assert last(out) == last(ref)  # the same step, position and file bytes (their hashes)
