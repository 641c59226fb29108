"""`accelerate launch` with two CPU processes (gloo): it trains, checkpoints, saves, and matches one process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gcmp.model import GCMP
from gcmp.train.checkpoint import STATE_DIR, list_checkpoints
from gcmp.train.cli import main

EXTRA = ("effective_batch_size=8", "max_steps=3", "checkpoint_every=2", "eval.val_samples=0")
ACCELERATE_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "accelerate" / "cpu_2proc.yaml"


def _losses(out):
    return [json.loads(l)["loss"] for l in (out / "metrics.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_two_process_cpu_run(tiny_args, tmp_path):
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "accelerate.commands.launch", "--config_file", str(ACCELERATE_CONFIG),
           "-m", "gcmp.train", *tiny_args(out, *EXTRA)]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1])["steps"] == 3

    (step, ckpt), = list_checkpoints(out)
    assert step == 2 and {"random_states_0.pkl", "random_states_1.pkl"} <= {p.name for p in (ckpt / STATE_DIR).iterdir()}
    GCMP.from_pretrained(out / "final")

    # the same effective batch in one process sees the same pairs per step: same losses
    single = tmp_path / "single"
    assert main(tiny_args(single, *EXTRA, "batch_size=4")) == 0
    assert _losses(out) == pytest.approx(_losses(single), rel=1e-5)
