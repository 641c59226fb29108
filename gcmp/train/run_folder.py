"""The run folder (`output_dir`): a fresh run never writes into another run, a resume never
continues with a different config.

- A fresh run needs `output_dir` missing or empty, as `gcmp-data generate` does; with
  `overwrite` what is there is deleted first.
- A resume (`--resume`) continues the run in `output_dir`. Its `config.yaml` must equal the
  given config except in the keys of `gcmp.train.config.SAFE_ON_RESUME`. Keys a run fills
  in itself (`RECORDED_BY_RUN`: the thread count, the aux vocabularies read from the data)
  take the recorded value when the given config leaves them empty. A missing or empty folder
  starts a fresh run; a non-empty one without `config.yaml` is refused. The latest
  checkpoint's files are checked against their recorded sizes and hashes.

`prepare_run` decides all this before anything is written.
"""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

from gcmp.config import flatten, load_config, to_dict
from gcmp.errors import ConfigError, GcmpError
from gcmp.train.checkpoint import list_checkpoints, verify_checkpoint
from gcmp.train.config import SAFE_ON_RESUME, TrainConfig

CONFIG_FILE = "config.yaml"
RECORDED_BY_RUN = ("num_threads", "model.aux.colors", "model.aux.shapes", "model.aux.textures",
                   "model.aux.categories")


def _safe(key: str) -> bool:
    return any(key == s or (s.endswith(".") and key.startswith(s)) for s in SAFE_ON_RESUME)


def config_changes(saved: TrainConfig, new: TrainConfig) -> list[str]:
    """`key (old -> new)` for every dotted config key whose value differs."""
    a, b = flatten(to_dict(saved)), flatten(to_dict(new))
    return [f"{k} ({a.get(k)!r} -> {b.get(k)!r})" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


def prepare_run(cfg: TrainConfig, resume: bool = False, overwrite: bool = False,
                main_process: bool = True) -> TrainConfig:
    """Check `cfg.output_dir` for a fresh run or a resume (with `overwrite`, the main process empties
    it); the config to train with (for a resume, the keys of `RECORDED_BY_RUN` it left empty filled in)."""
    out = Path(cfg.output_dir)
    if out.exists() and not out.is_dir():
        raise GcmpError(f"output_dir {out} is a file, not a folder")
    in_use = out.is_dir() and any(out.iterdir())
    if not resume:
        if in_use and not overwrite:
            raise GcmpError(f"output_dir {out} is not empty: pass --resume to continue the run there, "
                            "--overwrite to replace it, or choose another output_dir")
        if in_use and main_process:
            shutil.rmtree(out)
        return cfg
    if overwrite:
        raise GcmpError("--resume continues the run in output_dir and --overwrite deletes it: pass one of them")
    saved_path = out / CONFIG_FILE
    if not saved_path.is_file():
        if in_use:
            raise GcmpError(f"--resume: {out} holds no gcmp-train run (no {CONFIG_FILE})")
        return cfg
    saved = load_config(TrainConfig, saved_path)
    cfg = copy.deepcopy(cfg)
    for key in RECORDED_BY_RUN:
        *parents, name = key.split(".")
        mine, theirs = cfg, saved
        for part in parents:
            mine, theirs = getattr(mine, part), getattr(theirs, part)
        if getattr(mine, name) in (None, []):
            setattr(mine, name, getattr(theirs, name))
    unsafe = [c for c in config_changes(saved, cfg) if not _safe(c.split(" ", 1)[0])]
    if unsafe:
        raise ConfigError(f"--resume: the config differs from the run's {saved_path} in {', '.join(unsafe)}; "
                          f"only {', '.join(k + '*' if k.endswith('.') else k for k in SAFE_ON_RESUME)} may change "
                          "when a run continues (start a new run in another output_dir)")
    found = list_checkpoints(out)
    if found:
        verify_checkpoint(found[-1][1])  # a damaged file fails here, before data and model are loaded
    return cfg
