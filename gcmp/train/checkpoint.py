"""Training checkpoints: `OUT/checkpoints/step-N/`, a model folder with the state for an exact resume.

    step-N/
      config.json, *.safetensors, tokenizer/, README.md   the model folder, as in final/
                                                           (`GCMP.from_pretrained(step-N)` loads it)
      training_state/                                     what `accelerator.save_state` writes: the
                                                           trainable weights, optimizer, scheduler,
                                                           every process's RNG states
      train_state.json                                    step, epoch, position in the epoch, and the
                                                           size and SHA-256 of every other file

Only trainable parameters are in training_state/: frozen parts are re-created from the
config (pretrained weights, or the seeded initialisation). A checkpoint is written to
`step-N.tmp/` and renamed when complete, so a killed run never leaves a half-written
`step-N/`. Loading checks every file against train_state.json first, so a truncated or
damaged file is an error naming it (accelerate itself skips unreadable RNG states).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

from accelerate import Accelerator
from accelerate.utils import DistributedType

from gcmp.errors import GcmpError
from gcmp.io import atomic_write_json

STATE_FILE = "train_state.json"
STATE_DIR = "training_state"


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


def save_model(accelerator: Accelerator, model, directory: str | Path) -> None:
    """Write the model folder of the prepared `model` (its own `save_pretrained`) to `directory`.
    Every process takes part (FSDP gathers the full state dict); the main process writes."""
    state = accelerator.get_state_dict(model) if accelerator.distributed_type == DistributedType.FSDP else None
    if accelerator.is_main_process:
        accelerator.unwrap_model(model).save_pretrained(directory, state_dict=state)
    accelerator.wait_for_everyone()


def file_manifest(directory: Path) -> dict[str, dict[str, Any]]:
    """Size and SHA-256 of every file under `directory` (relative paths, sorted)."""
    out = {}
    for path in sorted(p for p in directory.rglob("*") if p.is_file()):
        digest = hashlib.sha256()
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
        out[path.relative_to(directory).as_posix()] = {"bytes": path.stat().st_size, "sha256": digest.hexdigest()}
    return out


def save_checkpoint(
    accelerator: Accelerator, model, output_dir: str | Path, step: int, state: dict[str, Any], keep: int
) -> Path:
    """Save the model folder and the training state at optimizer step `step`; delete all but the
    newest `keep` checkpoints."""
    final = checkpoints_dir(output_dir) / f"step-{step}"
    tmp = final.with_name(final.name + ".tmp")
    if accelerator.is_main_process and tmp.exists():
        shutil.rmtree(tmp)
    accelerator.wait_for_everyone()
    save_model(accelerator, model, tmp)
    accelerator.save_state(str(tmp / STATE_DIR))
    accelerator.wait_for_everyone()
    if accelerator.is_main_process:
        atomic_write_json(tmp / STATE_FILE, {**state, "files": file_manifest(tmp)}, indent=2)
        if final.exists():
            shutil.rmtree(final)
        tmp.rename(final)
        for _, old in list_checkpoints(output_dir)[:-keep]:
            shutil.rmtree(old)
    accelerator.wait_for_everyone()
    return final


def verify_checkpoint(path: str | Path) -> dict[str, Any]:
    """The train_state of checkpoint `path` once every file it lists has its recorded size and
    SHA-256; a missing, truncated or changed file is a `GcmpError` naming it."""
    path = Path(path)
    state_path = path / STATE_FILE
    if not state_path.is_file():
        raise GcmpError(f"incomplete checkpoint: missing {state_path}")
    try:
        state = json.loads(state_path.read_text(encoding="utf-8"))
        files = state.get("files", {})
        for name, want in files.items():
            file = path / name
            if not file.is_file():
                raise GcmpError(f"damaged checkpoint: missing {file}")
            if file.stat().st_size != want["bytes"]:
                raise GcmpError(f"damaged checkpoint file {file}: {file.stat().st_size} bytes, "
                                f"{want['bytes']} when it was written (truncated?)")
        found = file_manifest(path)
        for name, want in files.items():
            if found[name]["sha256"] != want["sha256"]:
                raise GcmpError(f"damaged checkpoint file {path / name}: its contents changed since it was written")
    except (json.JSONDecodeError, UnicodeDecodeError, AttributeError, KeyError, TypeError) as exc:
        raise GcmpError(f"corrupt checkpoint file {state_path}: {exc}") from None
    return state


def load_checkpoint(accelerator: Accelerator, path: str | Path) -> dict[str, Any]:
    """Restore the accelerator state from checkpoint `path` (checked first) and return its train_state."""
    path = Path(path)
    state = verify_checkpoint(path)
    # checkpoints written before the model folder: the training state is the folder itself
    state_dir = path / STATE_DIR if (path / STATE_DIR).is_dir() else path
    try:
        accelerator.load_state(str(state_dir), strict=False)
    except Exception as exc:  # safetensors, torch.load and pickle raise their own exception types
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise GcmpError(f"cannot restore checkpoint {path}: {first}") from None
    return state
