"""The model card (README.md) written into every GCMP checkpoint folder."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from gcmp import __version__
from gcmp.io import atomic_write_text

if TYPE_CHECKING:
    from gcmp.model.gcmp import GCMP


def _count(module) -> tuple[int, int]:
    params = list(module.parameters()) if module is not None else []
    return sum(p.numel() for p in params), sum(p.numel() for p in params if p.requires_grad)


def model_card(model: "GCMP") -> str:
    """Markdown model card: what the model is made of, its parameter counts, how to load it."""
    cfg = model.config
    parts = {"vision encoder": model.vision, "projector": model.projector, "language model": model.lm}
    if getattr(model, "aux_head", None) is not None:
        parts["auxiliary head"] = model.aux_head
    if getattr(model, "pointer_head", None) is not None:
        parts["pointer head"] = model.pointer_head
    rows = []
    for name, module in parts.items():
        total, trainable = _count(module)
        rows.append(f"| {name} | {total:,} | {trainable:,} |")
    lm = cfg.lm.name or f"T5 from config (d_model {cfg.lm.t5_config.get('d_model', '?')})"
    lora = cfg.lm.lora
    header = {"library_name": "gcmp", "tags": ["gcmp", "referring-expression-comprehension", "robotics"],
              "pipeline_tag": "image-text-to-text"}
    lines = [
        "---", yaml.safe_dump(header, sort_keys=False).rstrip(), "---", "",
        "# GCMP checkpoint", "",
        f"Goal-Conditioned Multimodal Perceptor saved by gcmp {__version__}: image tokens of layer "
        f"{cfg.vision.layer} of `{cfg.vision.name}` → `{cfg.projector.kind}` projector → `{lm}`"
        + (f" with LoRA (r={lora.r}, alpha={lora.alpha}, on {', '.join(lora.target_modules)})" if lora.enabled else "")
        + ". Answers are text in gcmp's BoxCodec format: `x1,y1,x2,y2` on a 0–999 grid of the image, "
        "targets joined by `;`, `none` for no target."
        + (" The decoder points at image patches (one pointer token per target, "
           f"{model.vision.grid[0]}x{model.vision.grid[1]} grid) and each box is read from the pointed "
           "patch by the pointer head"
           + (", refined from the pixels around it by a small CNN" if cfg.pointer.refine else "")
           + (", after pointing at the anchors of a relation" if cfg.pointer.anchors else "")
           + ", then written in that format." if cfg.pointer.enabled else ""), "",
        "| part | parameters | trainable when saved |", "|---|---:|---:|", *rows, "",
        "```python", "from gcmp.model import GCMP",
        "model = GCMP.from_pretrained('path/to/this/folder')",
        "pred = model.predict([image], ['the red block left of the bowl'], mode='box')[0]",
        "pred.boxes, pred.scores  # pixels of the given image, scores in [0, 1]", "```", "",
        "Folder layout and training: gcmp's `docs/model.md`. The full config is in `config.json`.", "",
    ]
    return "\n".join(lines)


def write_model_card(model: "GCMP", directory: str | Path, extra: dict[str, Any] | None = None) -> Path:
    """Write `directory/README.md`; `extra` (e.g. training figures) is appended as a YAML block."""
    text = model_card(model)
    if extra:
        text += "## Training\n\n```yaml\n" + yaml.safe_dump(extra, sort_keys=False).rstrip() + "\n```\n"
    path = Path(directory) / "README.md"
    atomic_write_text(path, text)
    return path
