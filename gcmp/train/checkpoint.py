"""Training checkpoints: `OUT/checkpoints/step-N/` with the full state needed for an exact resume.

A checkpoint holds what `accelerator.save_state` writes (model, optimizer,
scheduler, every process's RNG states) plus `train_state.json` (step, epoch and
position in the epoch). Only trainable parameters are stored: frozen parts are
re-created from the config (pretrained weights, or the seeded initialisation).
A checkpoint is written to `step-N.tmp/` and renamed when complete, so a killed
run never leaves a half-written `step-N/`.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from accelerate import Accelerator

from gcmp.errors import GcmpError
from gcmp.io import atomic_write_json

STATE_FILE = "train_state.json"


def checkpoints_dir(output_dir: str | Path) -> Path:
    return Path(output_dir) / "checkpoints"


def list_checkpoints(output_dir: str | Path) -> list[tuple[int, Path]]:
    """Complete checkpoints (those with train_state.json) as (step, path), oldest first."""
    found = []
    root = checkpoints_dir(output_dir)
    if not root.is_dir():
        return []
    for path in root.glob("step-*"):
        suffix = path.name[len("step-"):]
        if suffix.isdigit() and (path / STATE_FILE).is_file():
            found.append((int(suffix), path))
    return sorted(found)


def keep_trainable_only(accelerator: Accelerator) -> None:
    """Register a save hook that drops frozen parameters from the saved model weights."""

    def hook(models, weights, output_dir):
        for model, state in zip(models, weights):
            trainable = {n for n, p in model.named_parameters() if p.requires_grad}
            for key in [k for k in state if k not in trainable]:
                del state[key]

    accelerator.register_save_state_pre_hook(hook)


def save_checkpoint(
    accelerator: Accelerator, output_dir: str | Path, step: int, state: dict[str, Any], keep: int
) -> Path:
    """Save the training state at optimizer step `step`; delete all but the newest `keep` checkpoints."""
    final = checkpoints_dir(output_dir) / f"step-{step}"
    tmp = final.with_name(final.name + ".tmp")
    if accelerator.is_main_process and tmp.exists():
        shutil.rmtree(tmp)
    accelerator.wait_for_everyone()
    accelerator.save_state(str(tmp))
    accelerator.wait_for_everyone()
    if accelerator.is_main_process:
        atomic_write_json(tmp / STATE_FILE, state, indent=2)
        if final.exists():
            shutil.rmtree(final)
        tmp.rename(final)
        for _, old in list_checkpoints(output_dir)[:-keep]:
            shutil.rmtree(old)
    accelerator.wait_for_everyone()
    return final


def load_checkpoint(accelerator: Accelerator, path: str | Path) -> dict[str, Any]:
    """Restore the accelerator state from checkpoint `path` and return its train_state."""
    path = Path(path)
    state_path = path / STATE_FILE
    if not state_path.is_file():
        raise GcmpError(f"incomplete checkpoint: missing {state_path}")
    try:
        state = json.loads(state_path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise GcmpError(f"corrupt checkpoint file {state_path}: {exc}") from None
    try:
        accelerator.load_state(str(path), strict=False)
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise GcmpError(f"cannot restore checkpoint {path}: {first}") from None
    return state
