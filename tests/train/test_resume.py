"""A run killed mid-way and resumed ends like an uninterrupted run: same steps, same final weights."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from safetensors.torch import load_file

from gcmp.train.cli import main

EXTRA = ("max_steps=8", "checkpoint_every=2", "data.max_train_pairs=16", "eval.val_samples=0")


def _weights(final):
    return {name: load_file(final / name) for name in ("lm.safetensors", "projector.safetensors", "vision.safetensors")}


@pytest.mark.slow
def test_killed_and_resumed_run_matches_uninterrupted(tiny_args, tmp_path):
    # reference: uninterrupted, in-process (2 epochs of 4 steps, grad accumulation 2, box/point mix)
    ref = tmp_path / "ref"
    assert main(tiny_args(ref, *EXTRA)) == 0

    # the real entry point in a subprocess, SIGKILLed once its first checkpoint exists
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "gcmp.train", *tiny_args(out, *EXTRA)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=os.environ.copy())
    deadline = time.time() + 240
    while not (out / "checkpoints" / "step-2").exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out / "checkpoints" / "step-2").exists(), proc.stderr.read().decode()[-2000:]
    assert not (out / "final").exists(), "run finished before it could be killed"

    assert main(tiny_args(out, *EXTRA, "--resume")) == 0
    a, b = _weights(ref / "final"), _weights(out / "final")
    for name in a:
        assert a[name].keys() == b[name].keys()
        for key in a[name]:
            assert (a[name][key] == b[name][key]).all(), f"{name}:{key} differs after resume"

    steps = lambda d: [json.loads(l)["step"] for l in (d / "metrics.jsonl").read_text().splitlines()]
    assert steps(out) == steps(ref) == list(range(1, 9))
    last = lambda d: json.loads((d / "checkpoints" / "step-8" / "train_state.json").read_text())
    assert last(out) == last(ref)
