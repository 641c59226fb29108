"""The training config: one typed dataclass tree, loaded with `gcmp.config.load_config`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from gcmp.config import config_error
from gcmp.model.gcmp import GCMPConfig


@dataclass
class DataConfig:
    """Args:
    train_split: split the model trains on.
    val_split: split the validation sample is drawn from.
    point_ratio: fraction of training pairs asked as a point instead of a box.
    max_train_pairs: use at most this many (image, expression) pairs (null = all).
    num_workers: DataLoader worker processes.
    pairs_per_image: the epoch order puts up to this many pairs of one scene next to each
      other (a random subset, the groups shuffled), and a batch encodes each image once:
      with 8 expressions per scene and 4 here, the vision encoder runs about 4x less.
      1 = pairs in a plain random order.
    hflip: mirror each training scene left-right with probability 1/2 per epoch (image,
      boxes, points, dense labels, and "left"/"right"/"leftmost"/"rightmost" in the text;
      left/right are camera-frame x in the data engine, so the mirrored pair is correct).
      Chiral shapes (the L-block, the letter E) become their mirror images.
    noise_words: probability that a training pair's expression gets one made-up word (3-7
      random letters) inserted at a random position, drawn per (epoch, pair). The offline
      tokenizer spells a word it has never seen letter by letter; this teaches the model that
      such a word does not change what is referred to (held-out templates add words like
      "you can see").
    shuffle_targets: a pointer model's targets in a random order per (epoch, pair) instead of
      raster order (`gcmp.model.pointer_head.pointer_cells`). In raster order, a decoder that
      points at an answer's later target first has learned that nothing comes after it, and
      stops: with shuffled targets it could learn the rest of a set from any part of it (measured
      in the quick start, docs/tiny_recipe.md: it did not; off).
    """

    train_split: str = "train"
    val_split: str = "val"
    point_ratio: float = 0.2
    max_train_pairs: int | None = None
    num_workers: int = 0
    pairs_per_image: int = 1
    hflip: bool = False
    noise_words: float = 0.0
    shuffle_targets: bool = False

    def validate(self) -> None:
        if not 0.0 <= self.point_ratio <= 1.0:
            raise config_error("data.point_ratio", f"must be in [0, 1], got {self.point_ratio}")
        if self.max_train_pairs is not None and self.max_train_pairs <= 0:
            raise config_error("data.max_train_pairs", "must be positive or null")
        if self.num_workers < 0:
            raise config_error("data.num_workers", "must be >= 0")
        if self.pairs_per_image < 1:
            raise config_error("data.pairs_per_image", f"must be >= 1, got {self.pairs_per_image}")
        if not 0.0 <= self.noise_words <= 1.0:
            raise config_error("data.noise_words", f"must be in [0, 1], got {self.noise_words}")


@dataclass
class OptimConfig:
    """Args:
    lr_projector, lr_lora, lr_lm, lr_vision: learning rate of each trainable part's parameter group.
    weight_decay: AdamW weight decay (all groups).
    betas: AdamW betas.
    warmup_steps: linear warmup (optimizer steps) before the cosine decay.
    min_lr_ratio: the cosine decays to this fraction of each group's learning rate.
    max_grad_norm: gradient clipping norm (0 = off).
    lr_refiner: with a value, the pointer head's box refiner (its CNN, which `model.pointer.crops`
      also embeds the crops with) and the crops' colour and shape classes train in a parameter group
      of their own at this learning rate; null: they are part of the projector's group. A
      standalone classifier of the refiner's CNN on the quick start's crops names 43% of the
      suite's held-out shapes after 1,000 steps at 1e-3 and 60% at 3e-3.
    """

    lr_projector: float = 3e-5
    lr_lora: float = 1e-4
    lr_lm: float = 1e-4
    lr_vision: float = 1e-5
    weight_decay: float = 0.0
    betas: tuple[float, float] = (0.9, 0.999)
    warmup_steps: int = 0
    min_lr_ratio: float = 0.0
    max_grad_norm: float = 1.0
    lr_refiner: float | None = None

    def validate(self) -> None:
        for key in ("lr_projector", "lr_lora", "lr_lm", "lr_vision", "weight_decay", "max_grad_norm", "lr_refiner"):
            value = getattr(self, key)
            if value is None and key == "lr_refiner":
                continue
            if not (value >= 0 and math.isfinite(value)):
                raise config_error(f"optim.{key}", f"must be a finite number >= 0, got {value}")
        for i, beta in enumerate(self.betas):
            if not 0.0 <= beta < 1.0:
                raise config_error(f"optim.betas[{i}]", f"must be in [0, 1), got {beta}")
        if self.warmup_steps < 0:
            raise config_error("optim.warmup_steps", "must be >= 0")
        if not 0.0 <= self.min_lr_ratio <= 1.0:
            raise config_error("optim.min_lr_ratio", "must be in [0, 1]")


@dataclass
class CropPretrainConfig:
    """Args (`gcmp.train.crop_pretrain`: the crops' CNN and colour/shape classes trained alone before
    the main loop; needs `model.pointer.crops`):
    steps: optimizer steps (0: none).
    batch: crops per step.
    copies: crops per object in a pool, each of its true box jittered on its own.
    held_copies: further crops per object lying in or on another (`gcmp.model.aux_head.held`: the
      object in its bowl or on its pad, rare in the training mix and misnamed by crops trained without
      more of them).
    background: the chance that a crop of an object whose mask the dataset stores (the random
      scenes') has everything outside the object repainted in one random colour, as if it lay on a
      pad of that colour (labels unchanged; 0: off). Crops of the suite's objects on their pads are
      named as the pad: the classes learn shapes against the tables. Pools only: the main loop's
      crops are as they are.
    chunk: training scenes per pool of crops (float16 crops of 6 KB: about 100 KB a scene at copies 4,
      so 4096 scenes hold about 420 MB).
    epochs: shuffled passes over each pool before the next is cut.
    lr: AdamW learning rate (warmup over the first 5% of the steps, then a cosine to 0).
    weight_decay: AdamW weight decay.
    """

    steps: int = 0
    batch: int = 128
    copies: int = 4
    held_copies: int = 0
    background: float = 0.0
    chunk: int = 4096
    epochs: int = 4
    lr: float = 3e-3
    weight_decay: float = 0.01

    def validate(self) -> None:
        for key in ("steps", "batch", "copies", "held_copies", "chunk", "epochs"):
            value, least = getattr(self, key), 0 if key in ("steps", "held_copies") else 1
            if not isinstance(value, int) or value < least:
                raise config_error(f"crop_pretrain.{key}", f"must be an integer >= {least}, got {value}")
        if not (isinstance(self.background, (int, float)) and not isinstance(self.background, bool)
                and 0.0 <= self.background <= 1.0):
            raise config_error("crop_pretrain.background", f"is a chance in [0, 1] (0: off), got {self.background!r}")
        for key in ("lr", "weight_decay"):
            value = getattr(self, key)
            if not (value >= 0 and math.isfinite(value)):
                raise config_error(f"crop_pretrain.{key}", f"must be a finite number >= 0, got {value}")


@dataclass
class EvalConfig:
    """Args:
    every: run validation every this many optimizer steps (0 = only at the end).
    val_samples: size of the validation sample (0 = no validation).
    num_beams: beam width for the Acc@0.5 predictions.
    max_new_tokens: generation limit for the Acc@0.5 predictions.
    """

    every: int = 0
    val_samples: int = 64
    num_beams: int = 1
    max_new_tokens: int = 64

    def validate(self) -> None:
        if self.every < 0 or self.val_samples < 0 or self.num_beams < 1 or self.max_new_tokens < 1:
            raise config_error("eval", "every/val_samples must be >= 0, num_beams/max_new_tokens >= 1")


@dataclass
class TrackingConfig:
    """Args:
    log_with: accelerate trackers to use (`wandb`, `tensorboard`); metrics.jsonl is always written.
    project: tracker project name.
    log_every: log the training loss every this many optimizer steps.
    """

    log_with: list[Literal["wandb", "tensorboard"]] = field(default_factory=list)
    project: str = "gcmp"
    log_every: int = 10

    def validate(self) -> None:
        if self.log_every <= 0:
            raise config_error("tracking.log_every", "must be positive")


SAFE_ON_RESUME: tuple[str, ...] = (
    "output_dir", "max_steps", "epochs", "checkpoint_every", "keep_checkpoints", "cache_dir",
    "data.num_workers", "eval.", "tracking.",
)
"""Config keys `--resume` lets change (a trailing dot: every key below). max_steps and epochs move the
end of the cosine schedule, so the learning rate after the resume follows the new length."""


@dataclass
class TrainConfig:
    """Args:
    data_dir: the dataset folder (`gcmp-data generate --out DIR`).
    output_dir: where checkpoints/, final/, metrics.jsonl and config.yaml go.
    seed: seeds model init, data order and the box/point mix.
    epochs: passes over the training pairs (ignored when max_steps is set).
    max_steps: total optimizer steps (null = from epochs).
    batch_size: micro-batch per process.
    effective_batch_size: pairs per optimizer step over all processes (gradient accumulation fills it).
    mixed_precision: `auto` = bf16 on a GPU that supports it, else no.
    gradient_checkpointing: trade compute for memory in the LM (and a trainable encoder).
    cache_vision_features: compute a frozen encoder's features once into on-disk shards.
    cache_dir: where the feature cache goes (null = OUTPUT_DIR/feature_cache).
    cache_dtype: dtype the cached features are stored in.
    flush_denormal: `torch.set_flush_denormal(True)` (CPU: keeps small-model training from slowing
      down as weights and activations get tiny). It applies to the calling thread and the threads
      torch starts after it; `gcmp-train` sets it before torch starts any.
    num_threads: torch intra-op threads (null = torch's default, which follows the machine's cores).
      CPU results depend on it (matrix products and LayerNorm's backward split their sums by
      thread), so the run records the number it used in OUTPUT_DIR/config.yaml and a resume uses it.
    deterministic: `torch.use_deterministic_algorithms(True)` (warning where an op has no
      deterministic kernel), cuDNN without autotuning, and CUBLAS_WORKSPACE_CONFIG=:4096:8: for
      bit-reproducible GPU runs (docs/model.md says what stays nondeterministic). CPU runs are
      bit-reproducible without it.
    checkpoint_every: save the full training state every this many optimizer steps (0 = never).
    keep_checkpoints: how many step checkpoints to keep (oldest deleted first).
    crop_pretrain: the crops' classes trained alone before step 1 (`CropPretrainConfig`).
    model: the GCMP model.

    `--resume` refuses a config that differs from the run's OUTPUT_DIR/config.yaml except in
    `SAFE_ON_RESUME` (keys that do not change the weights of the steps already taken).
    """

    data_dir: str = ""
    output_dir: str = "runs/gcmp"
    seed: int = 0
    epochs: int = 1
    max_steps: int | None = None
    batch_size: int = 8
    effective_batch_size: int = 8
    mixed_precision: Literal["auto", "no", "bf16", "fp16"] = "auto"
    gradient_checkpointing: bool = False
    cache_vision_features: bool = False
    cache_dir: str | None = None
    cache_dtype: Literal["float32", "bfloat16", "float16"] = "float32"
    flush_denormal: bool = False
    num_threads: int | None = None
    deterministic: bool = False
    checkpoint_every: int = 0
    keep_checkpoints: int = 3
    model: GCMPConfig = field(default_factory=GCMPConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    crop_pretrain: CropPretrainConfig = field(default_factory=CropPretrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)

    def validate(self) -> None:
        if not self.data_dir:
            raise config_error("data_dir", "is required (the dataset folder)")
        if self.epochs <= 0:
            raise config_error("epochs", "must be positive")
        if self.max_steps is not None and self.max_steps <= 0:
            raise config_error("max_steps", "must be positive or null")
        if self.num_threads is not None and self.num_threads <= 0:
            raise config_error("num_threads", "must be positive or null")
        if self.batch_size <= 0:
            raise config_error("batch_size", "must be positive")
        if self.effective_batch_size % self.batch_size:
            raise config_error(
                "effective_batch_size",
                f"{self.effective_batch_size} is not a multiple of batch_size {self.batch_size}",
            )
        if self.checkpoint_every < 0 or self.keep_checkpoints < 1:
            raise config_error("checkpoint_every", "checkpoint_every must be >= 0 and keep_checkpoints >= 1")
        if self.cache_vision_features and not self.model.vision.freeze:
            raise config_error("cache_vision_features", "needs a frozen vision encoder (model.vision.freeze: true)")
        if self.cache_vision_features and self.model.pointer.enabled and self.model.pointer.refine:
            raise config_error("model.pointer.refine", "reads the images, which the feature cache does not keep "
                               "(cache_vision_features: true)")
        if self.crop_pretrain.steps and not (self.model.pointer.enabled and self.model.pointer.crops):
            raise config_error("crop_pretrain.steps", "trains the crops' classes: needs model.pointer.crops "
                               f"(got {self.crop_pretrain.steps} steps without them)")
        if self.cache_vision_features and self.data.hflip:
            raise config_error("data.hflip", "cannot mirror cached vision features (cache_vision_features: true)")
