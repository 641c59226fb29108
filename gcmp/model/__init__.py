"""GCMP model: timm vision encoder, projector, T5 (+LoRA), box codec and tokenizers.

`BoxCodec` imports without torch/transformers; `GCMP`, `GCMPConfig` and `Prediction`
load the model stack on first use.
"""

from gcmp.model.box_codec import BoxCodec

__all__ = ["GCMP", "GCMPConfig", "BoxCodec", "Prediction"]


def __getattr__(name: str):
    if name in ("GCMP", "GCMPConfig", "Prediction"):
        from gcmp.model import gcmp

        return getattr(gcmp, name)
    raise AttributeError(f"module 'gcmp.model' has no attribute {name!r}")
