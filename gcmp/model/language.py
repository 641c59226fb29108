"""Language model: a `T5ForConditionalGeneration`, from the hub/a folder or from a T5Config, optionally with LoRA."""

from __future__ import annotations

import difflib
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from peft import LoraConfig, TaskType, get_peft_model
from torch import nn
from transformers import T5Config, T5ForConditionalGeneration

from gcmp.config import config_error
from gcmp.errors import GcmpError
from gcmp.model.tokenizer import looks_like_path


@dataclass
class LoraSettings:
    """Args:
    enabled: wrap the language model with a peft LoRA adapter (task type SEQ_2_SEQ_LM).
    r, alpha, dropout: LoRA rank, scaling and dropout.
    target_modules: T5 module names that get adapters.
    """

    enabled: bool = False
    r: int = 16
    alpha: int = 32
    dropout: float = 0.05
    target_modules: list[str] = field(default_factory=lambda: ["q", "k", "v", "o"])

    def peft_config(self) -> LoraConfig:
        """The peft `LoraConfig` for these settings."""
        return LoraConfig(
            task_type=TaskType.SEQ_2_SEQ_LM,
            r=self.r,
            lora_alpha=self.alpha,
            lora_dropout=self.dropout,
            target_modules=list(self.target_modules),
        )


@dataclass
class LMConfig:
    """Args:
    name: a hub name or local folder for `T5ForConditionalGeneration.from_pretrained` (paper: google/flan-t5-xl);
      null builds a randomly initialised T5 from `t5_config`.
    t5_config: T5Config fields for a model built from scratch when `name` is null (vocab_size is set
      from the tokenizer); ignored when `name` is given. A key T5Config does not know is an error.
    freeze: freeze the base language model (LoRA weights still train).
    lora: LoRA adapter settings.
    """

    name: str | None = None
    t5_config: dict[str, Any] = field(default_factory=dict)
    freeze: bool = False
    lora: LoraSettings = field(default_factory=LoraSettings)

    def validate(self) -> None:
        if self.lora.r <= 0:
            raise config_error("model.lm.lora.r", "must be positive")
        known = t5_config_fields()
        for key in self.t5_config:
            if key not in known:
                close = difflib.get_close_matches(str(key), sorted(known), n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                raise config_error(f"model.lm.t5_config.{key}", f"not a field of transformers' T5Config{hint}")

    @property
    def is_reference(self) -> bool:
        """Whether the base weights are re-created from `name` alone (frozen, loaded by name)."""
        return self.freeze and self.name is not None


def t5_config_fields() -> set[str]:
    """The keys `T5Config` knows: its constructor's arguments and the fields of its dict form."""
    names = set(inspect.signature(T5Config.__init__).parameters) - {"self", "kwargs"}
    return names | set(T5Config().to_dict())


def scratch_t5_config(cfg: LMConfig, vocab_size: int, pad_id: int, eos_id: int) -> T5Config:
    """The T5Config of a model built from scratch for a tokenizer with `vocab_size` entries."""
    fields = dict(cfg.t5_config)
    fields.update(vocab_size=vocab_size, pad_token_id=pad_id, eos_token_id=eos_id, decoder_start_token_id=pad_id)
    return T5Config(**fields)


def load_base_lm(name: str) -> T5ForConditionalGeneration:
    """`T5ForConditionalGeneration.from_pretrained(name)` with a one-line error when it cannot be loaded."""
    if looks_like_path(name) and not Path(name).is_dir():
        raise GcmpError(f"language model folder not found: {name}")
    try:
        return T5ForConditionalGeneration.from_pretrained(name)
    except (OSError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise GcmpError(f"cannot load language model '{name}' (not in the local cache when offline?): {first}") from None


def finish_lm(lm: nn.Module, cfg: LMConfig) -> nn.Module:
    """Apply freezing and the LoRA wrapper to a base T5."""
    lm.requires_grad_(not cfg.freeze)
    if cfg.lora.enabled:
        lm = get_peft_model(lm, cfg.lora.peft_config())
        if not cfg.freeze:
            # peft freezes the base; a non-frozen base trains alongside its adapters.
            for name, p in lm.named_parameters():
                p.requires_grad_(True)
    return lm
