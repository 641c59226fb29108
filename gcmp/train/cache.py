"""On-disk cache of a frozen vision encoder's features, one entry per scene image.

Many expressions share one scene image, and a frozen encoder gives the same tokens
every epoch, so the features are computed once into safetensors shards (rows
`[k*shard_rows, (k+1)*shard_rows)` in shard k) and read back instead of running
the encoder. Shards are split across processes; `meta.json` (written last, by the
main process) records what the cache was computed from, so a cache made with
another encoder, layer, image size, dtype or dataset is rebuilt, not reused.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Callable

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from gcmp.config import to_dict
from gcmp.errors import GcmpError
from gcmp.io import atomic_path, atomic_write_json

META_FILE = "meta.json"
SHARD_ROWS = 256


def cache_fingerprint(vision_cfg, image_size, scene_ids: list[str], dtype: str) -> dict[str, Any]:
    """What a cache depends on: encoder config, input size, dtype and the exact scene list."""
    digest = hashlib.sha256("\n".join(scene_ids).encode("utf-8")).hexdigest()
    return {"vision": to_dict(vision_cfg), "image_size": list(image_size), "dtype": dtype,
            "num_rows": len(scene_ids), "scenes_sha256": digest, "shard_rows": SHARD_ROWS}


class FeatureCache:
    """Cached encoder features of one split in `directory`; `cache[row]` is a (N, C) float32 tensor."""

    def __init__(self, directory: str | Path, fingerprint: dict[str, Any]):
        self.directory = Path(directory)
        self.fingerprint = fingerprint
        self._handles: dict[int, Any] = {}

    def _shard_path(self, k: int) -> Path:
        return self.directory / f"shard-{k:05d}.safetensors"

    @property
    def num_shards(self) -> int:
        n = self.fingerprint["num_rows"]
        return (n + SHARD_ROWS - 1) // SHARD_ROWS

    def is_complete(self) -> bool:
        """Whether the cache on disk was made from this fingerprint and has every shard."""
        meta = self.directory / META_FILE
        if not meta.is_file():
            return False
        try:
            saved = json.loads(meta.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            return False
        return saved == self.fingerprint and all(self._shard_path(k).is_file() for k in range(self.num_shards))

    def build(
        self,
        encode: Callable[[list[int]], torch.Tensor],
        process_index: int = 0,
        num_processes: int = 1,
        batch_size: int = 32,
        progress: Callable[[int], None] | None = None,
    ) -> None:
        """Write this process's shards (k % num_processes == process_index) with `encode(rows) -> (B,N,C)`.

        The caller waits for all processes and then calls `finish` on the main one.
        """
        self.directory.mkdir(parents=True, exist_ok=True)
        dtype = getattr(torch, self.fingerprint["dtype"])
        n = self.fingerprint["num_rows"]
        for k in range(process_index, self.num_shards, num_processes):
            rows = list(range(k * SHARD_ROWS, min(n, (k + 1) * SHARD_ROWS)))
            parts = []
            for s in range(0, len(rows), batch_size):
                parts.append(encode(rows[s : s + batch_size]).to("cpu", dtype))
                if progress is not None:
                    progress(len(rows[s : s + batch_size]))
            with atomic_path(self._shard_path(k)) as tmp:
                save_file({"features": torch.cat(parts).contiguous()}, str(tmp))

    def finish(self) -> None:
        """Mark the cache complete (main process, after every shard is written)."""
        atomic_write_json(self.directory / META_FILE, self.fingerprint, indent=2)

    def __getitem__(self, row: int) -> torch.Tensor:
        k, i = divmod(row, SHARD_ROWS)
        handle = self._handles.get(k)
        if handle is None:
            path = self._shard_path(k)
            try:
                handle = safe_open(str(path), framework="pt")
            except (OSError, SafetensorError) as exc:
                raise GcmpError(f"corrupt or missing feature cache shard {path}: {exc}") from None
            self._handles[k] = handle
        return handle.get_slice("features")[i].to(torch.float32)

    def __getstate__(self) -> dict[str, Any]:
        # DataLoader workers re-open shards themselves
        return {"directory": self.directory, "fingerprint": self.fingerprint, "_handles": {}}
