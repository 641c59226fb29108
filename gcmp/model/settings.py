"""Prediction settings of a trained checkpoint: a copy whose model config has some keys changed.

Some model settings change no weights and act only when the model predicts
(`model.pointer.crop_fact_match`, `crop_nms`, `crop_group`, `crop_proposals`, `set_more`,
`refine_passes`, `class_boost`). `copy_with_settings` writes a checkpoint folder that is `src` with its
config.json changed, so that the same weights are evaluated under other settings without
training again (the quick start's `predict_overrides`, `bench/prediction_settings.py`). The
copy loads through `GCMP.from_pretrained`; settings the weights do not fit fail there.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Sequence

from gcmp.config import deep_merge, from_dict, parse_overrides
from gcmp.errors import GcmpError
from gcmp.model.gcmp import CONFIG_FILE, GCMPConfig


def with_settings(config: dict, settings: Sequence[str]) -> dict:
    """Model config dict `config` with `KEY=VALUE` `settings` (`model.` in front allowed) applied,
    checked as a `GCMPConfig` (unknown keys, wrong types and invalid combinations raise ConfigError
    naming the key)."""
    merged = deep_merge(config, parse_overrides([s.removeprefix("model.") for s in settings]))
    from_dict(GCMPConfig, merged)
    return merged


def copy_with_settings(src: str | Path, dst: str | Path, settings: Sequence[str]) -> Path:
    """Write checkpoint folder `dst`: `src` with `settings` applied to its config.json (see the
    module docstring). Written beside `dst` and renamed into place, so an interrupted copy leaves no
    half folder; an existing `dst` is replaced. Returns `dst`."""
    src, dst = Path(src), Path(dst)
    try:
        meta = json.loads((src / CONFIG_FILE).read_text(encoding="utf-8"))
        config = meta["config"]
    except FileNotFoundError:
        raise GcmpError(f"{src}: not a GCMP checkpoint folder (no {CONFIG_FILE})") from None
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise GcmpError(f"{src / CONFIG_FILE}: not a GCMP checkpoint config ({exc})") from None
    meta["config"] = with_settings(config, settings)
    tmp = dst.with_name(f".{dst.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    shutil.copytree(src, tmp)
    (tmp / CONFIG_FILE).write_text(json.dumps(meta, indent=2), encoding="utf-8")
    if dst.exists():
        shutil.rmtree(dst)
    os.replace(tmp, dst)
    return dst
