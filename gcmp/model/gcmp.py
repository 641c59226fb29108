"""GCMP, the paper's model: vision encoder -> projector -> image tokens prepended to a T5 prompt -> box text.

The vision tokens of one layer are projected to the LM width and put in front of
the embedded prompt as `inputs_embeds` (with an attention mask); the decoder is
trained with cross-entropy on the `BoxCodec` target text (`x1,y1,x2,y2;...` or
`none`). `predict` runs beam search and scores each box from its tokens'
log-probabilities. The tiny recipe's model, which points at image patches instead
of spelling coordinates, is `gcmp.model.pointer.PointerGCMP`, a subclass;
`GCMP.build` and `GCMP.from_pretrained` pick the class from the config.

A saved GCMP is a folder:

    config.json             GCMPConfig (+ format version, the LM's T5Config when its weights are here)
    projector.safetensors   projector weights
    lm.safetensors          full LM weights (LoRA included) -- or lm_adapter/ (peft) when the base
                            LM is frozen and re-loaded by name
    vision.safetensors      encoder weights -- absent when the encoder is frozen and loaded from
                            timm pretrained weights or a checkpoint_path (a reference)
    aux.safetensors         the dense auxiliary head (`model.aux.enabled`; training only)
    pointer.safetensors     the pointer head (a `PointerGCMP`, see `gcmp.model.pointer`)
    tokenizer/              the tokenizer
    README.md               the model card (parts, parameter counts, how to load)
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
from safetensors import SafetensorError
from safetensors.torch import _remove_duplicate_names, load_model, save_file
from torch import nn
from transformers import PreTrainedTokenizerBase, T5Config, T5ForConditionalGeneration
from transformers.modeling_outputs import Seq2SeqLMOutput

from gcmp.config import config_error, from_dict, to_dict
from gcmp.errors import GcmpError
from gcmp.io import atomic_path, atomic_write_json
from gcmp.model.aux_head import AuxConfig, DenseAuxHead
from gcmp.model.card import write_model_card
from gcmp.model.box_codec import MODES, BoxCodec
from gcmp.model.language import LMConfig, finish_lm, load_base_lm, scratch_t5_config
from gcmp.model.pointer_head import PointerConfig
from gcmp.model.projector import ProjectorConfig, build_projector
from gcmp.model.tokenizer import load_tokenizer
from gcmp.model.vision import VisionConfig, VisionEncoder, create_timm_model

FORMAT_VERSION = 1
CONFIG_FILE = "config.json"
LOSS_TERMS = ("aux_loss", "pointer_loss", "refine_loss", "crop_loss")  # added to the LM loss when a model has them


@dataclass
class GCMPConfig:
    """Args:
    vision: the timm vision encoder.
    projector: the vision -> LM projector.
    lm: the T5 language model and its LoRA adapter.
    tokenizer: a tokenizer folder or hub name; null uses the LM's own (`lm.name`).
    max_prompt_tokens: prompts are truncated to this many tokens.
    max_target_tokens: targets are truncated to this many tokens in training.
    aux: the dense per-patch auxiliary head (off by default).
    pointer: pointer location tokens over the image patches (off by default: boxes as digits).
    """

    vision: VisionConfig = field(default_factory=VisionConfig)
    projector: ProjectorConfig = field(default_factory=ProjectorConfig)
    lm: LMConfig = field(default_factory=LMConfig)
    tokenizer: str | None = None
    max_prompt_tokens: int = 64
    max_target_tokens: int = 96
    aux: AuxConfig = field(default_factory=AuxConfig)
    pointer: PointerConfig = field(default_factory=PointerConfig)

    def validate(self) -> None:
        if self.max_prompt_tokens <= 0 or self.max_target_tokens <= 0:
            raise config_error("model.max_prompt_tokens", "token limits must be positive")
        if self.pointer.crops and not (self.aux.enabled and self.aux.tie_words and self.aux.centre_cells):
            raise config_error("model.pointer.crops", "names the crops' objects with the aux head's word-tied "
                               "classes at their centre cells: needs model.aux.enabled, tie_words and centre_cells")


@dataclass
class Prediction:
    """What `GCMP.predict` returns for one (image, expression).

    boxes: `[x1, y1, x2, y2]` in pixels of the given image (mode "box"; empty in mode "point").
    points: `[x, y]` in pixels (mode "point"; empty in mode "box").
    scores: one per box/point in [0, 1]: exp(mean log-probability of its tokens), max over beams
      (see `GCMP.predict`).
    raw_text: the best beam's text.
    """

    boxes: list[list[float]]
    scores: list[float]
    raw_text: str
    points: list[list[float]] = field(default_factory=list)


def _to_pil(image: Any) -> Image.Image:
    if isinstance(image, Image.Image):
        return image.convert("RGB")
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise GcmpError(f"images must be PIL images or HxWx3 uint8 arrays, got shape {arr.shape} {arr.dtype}")
    return Image.fromarray(arr)


def _load_state(module: nn.Module, path: Path) -> None:
    """Load `path` into `module` (shared/tied tensors handled by safetensors' load_model)."""
    if not path.is_file():
        raise GcmpError(f"incomplete GCMP checkpoint: missing {path}")
    try:
        missing, unexpected = load_model(module, str(path), strict=False)
    except (SafetensorError, OSError, ValueError) as exc:
        raise GcmpError(f"corrupt GCMP checkpoint file {path}: {exc}") from None
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise GcmpError(f"GCMP checkpoint file {path} does not match its config.json: {first}") from None
    if missing or unexpected:
        raise GcmpError(
            f"GCMP checkpoint file {path} does not match its config.json: "
            f"missing {sorted(missing)[:3]}, unexpected {sorted(unexpected)[:3]}"
        )


def _save_state(module: nn.Module, path: Path, state: dict[str, torch.Tensor] | None = None) -> None:
    """Save `module` (or a given full `state` of it, e.g. gathered from FSDP) as safetensors."""
    # tied weights: keep exactly the names safetensors' save_model/load_model keep, without the
    # metadata save_model adds (safetensors writes it in a random order: the bytes would differ)
    dropped = {name for names in _remove_duplicate_names(module.state_dict()).values() for name in names}
    unique = {k: v.detach().contiguous().cpu() for k, v in (state or module.state_dict()).items() if k not in dropped}
    with atomic_path(path) as tmp:
        save_file(unique, str(tmp))


def _part(state: dict[str, torch.Tensor] | None, prefix: str) -> dict[str, torch.Tensor] | None:
    if state is None:
        return None
    return {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}


def example_mean_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Cross-entropy averaged over each target's tokens (labels -100 ignored), then over the examples.

    Every expression weighs the same whatever its target's length, and the mean over a
    batch split across processes or micro-batches equals the mean over the whole batch.
    """
    tokens = F.cross_entropy(logits.float().transpose(1, 2), labels, ignore_index=-100, reduction="none")
    mask = labels != -100
    return ((tokens * mask).sum(1) / mask.sum(1).clamp(min=1)).mean()


class GCMP(nn.Module):
    """The Goal-Conditioned Multimodal Perceptor. Build with `GCMP.build` or `GCMP.from_pretrained`
    (both return a `PointerGCMP` when `model.pointer.enabled`)."""

    HEAD_FILES = {"aux_head": "aux.safetensors"}  # heads beside the projector -> their checkpoint file

    def __init__(
        self,
        config: GCMPConfig,
        vision: VisionEncoder,
        projector: nn.Module,
        lm: nn.Module,
        tokenizer: PreTrainedTokenizerBase,
    ):
        super().__init__()
        self.config = config
        self.vision = vision
        self.projector = projector
        self.lm = lm
        self.tokenizer = tokenizer
        self.aux_head = DenseAuxHead(
            config.aux, lm.config.d_model, word_ids=self._word_ids, embedding=lm.get_input_embeddings()
        ) if config.aux.enabled else None

    def _word_ids(self, word: str) -> list[int]:
        """Token ids of `word` as it appears inside a prompt (no special tokens)."""
        return self.tokenizer(" " + word, add_special_tokens=False)["input_ids"] or [self.tokenizer.unk_token_id]

    def heads(self) -> dict[str, nn.Module]:
        """The heads this model has beside the projector, by attribute name (see `HEAD_FILES`)."""
        return {name: getattr(self, name) for name in self.HEAD_FILES if getattr(self, name, None) is not None}

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def model_class(cls, config: GCMPConfig) -> type["GCMP"]:
        """The class of a model with `config` (`PointerGCMP` for `model.pointer.enabled`), which must
        be `cls` or a subclass of it."""
        wanted: type[GCMP] = GCMP
        if config.pointer.enabled:
            from gcmp.model.pointer import PointerGCMP

            wanted = PointerGCMP
        if not issubclass(wanted, cls):
            raise GcmpError(f"a model with model.pointer.enabled={config.pointer.enabled} is a {wanted.__name__}, "
                            f"not a {cls.__name__}: load or build it with GCMP")
        return wanted

    @classmethod
    def build(cls, config: GCMPConfig, tokenizer: PreTrainedTokenizerBase | None = None) -> "GCMP":
        """A new model from `config`: timm encoder, fresh projector, T5 by name or from scratch."""
        if tokenizer is None:
            source = config.tokenizer or config.lm.name
            if source is None:
                raise GcmpError("model.tokenizer is not set and model.lm.name is null: no tokenizer to load")
            tokenizer = load_tokenizer(source)
        vision = VisionEncoder(config.vision)
        if config.lm.name is not None:
            base = load_base_lm(config.lm.name)
        else:
            t5 = scratch_t5_config(config.lm, len(tokenizer), tokenizer.pad_token_id, tokenizer.eos_token_id)
            base = T5ForConditionalGeneration(t5)
        return cls.from_parts(config, vision, base, tokenizer)

    @classmethod
    def from_parts(cls, config: GCMPConfig, vision: VisionEncoder, base: nn.Module, tokenizer) -> "GCMP":
        """A model of the class `config` asks for around a built encoder and base T5, with a fresh
        projector and `config.lm`'s freezing and LoRA applied (e.g. random weights in the paper's shapes)."""
        model_cls = cls.model_class(config)
        if base.config.vocab_size < len(tokenizer):
            raise GcmpError(
                f"tokenizer has {len(tokenizer)} tokens but the language model's vocab_size is {base.config.vocab_size}"
            )
        projector = build_projector(config.projector, vision.width, base.config.d_model)
        return model_cls(config, vision, projector, finish_lm(base, config.lm), tokenizer)

    @property
    def device(self) -> torch.device:
        return next(self.projector.parameters()).device

    @property
    def base_lm(self) -> T5ForConditionalGeneration:
        """The T5 model (inside the peft wrapper when LoRA is on)."""
        return self.lm.get_base_model() if hasattr(self.lm, "get_base_model") else self.lm

    def parameter_groups(self) -> dict[str, list[nn.Parameter]]:
        """Trainable parameters by part: `vision`, `projector` (+ aux head), `lora`, `lm` (empty groups dropped)."""
        groups: dict[str, list[nn.Parameter]] = {"vision": [], "projector": [], "lora": [], "lm": []}
        for p in self.vision.parameters():
            if p.requires_grad:
                groups["vision"].append(p)
        groups["projector"] = [p for p in self.projector.parameters() if p.requires_grad]
        for head in self.heads().values():  # trained at the projector's learning rate
            groups["projector"] += list(head.parameters())
        for name, p in self.lm.named_parameters():
            if p.requires_grad:
                groups["lora" if "lora_" in name else "lm"].append(p)
        return {k: v for k, v in groups.items() if v}

    # ---- inputs ---------------------------------------------------------------------------
    @property
    def pixel_size(self) -> tuple[int, int]:
        """(height, width) of the pixel values the model takes: the encoder's input size, or with
        `model.pointer.crop_image_size` that size (the encoder reads them downsampled)."""
        side = self.config.pointer.crop_image_size if self.config.pointer.enabled else 0
        return (side, side) if side else self.vision.image_size

    def preprocess(self, images: Sequence[Any]) -> torch.Tensor:
        """Images (PIL or HxWx3 uint8) resized to `pixel_size` and normalised: (B, 3, H, W)."""
        h, w = self.pixel_size
        mean = torch.tensor(self.vision.mean).view(3, 1, 1)
        std = torch.tensor(self.vision.std).view(3, 1, 1)
        out = []
        for image in images:
            pil = _to_pil(image).resize((w, h), Image.Resampling.BICUBIC)
            x = torch.from_numpy(np.asarray(pil, dtype=np.float32).copy()).permute(2, 0, 1) / 255.0
            out.append((x - mean) / std)
        return torch.stack(out)

    def tokenize_prompts(self, expressions: Sequence[str], mode: str | Sequence[str]) -> dict[str, torch.Tensor]:
        """Tokenized prompts (`BoxCodec.prompt`) for `expressions`, one mode or one per expression."""
        modes = [mode] * len(expressions) if isinstance(mode, str) else list(mode)
        prompts = [BoxCodec.prompt(e, m) for e, m in zip(expressions, modes)]
        return self.tokenizer(
            prompts, padding=True, truncation=True, max_length=self.config.max_prompt_tokens, return_tensors="pt"
        )

    def encode_images(self, pixel_values: torch.Tensor) -> torch.Tensor:
        """Vision tokens (B, N, C) before the projector (what the feature cache stores); pixel values
        larger than the encoder's input (`pixel_size`) are downsampled to it (antialiased bilinear)."""
        if tuple(pixel_values.shape[-2:]) != tuple(self.vision.image_size):
            pixel_values = F.interpolate(pixel_values, size=self.vision.image_size, mode="bilinear",
                                         antialias=True, align_corners=False)
        return self.vision(pixel_values)

    def encoder_inputs(
        self,
        input_ids: torch.Tensor,
        attention_mask: torch.Tensor,
        pixel_values: torch.Tensor | None,
        vision_features: torch.Tensor | None,
        image_index: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The LM encoder's `inputs_embeds` (projected image tokens, then the embedded prompt) and mask.

        `image_index` (B,): prompt b is about image `image_index[b]` of `pixel_values` /
        `vision_features` (fewer images than prompts; each is encoded once).
        """
        if vision_features is None:
            if pixel_values is None:
                raise ValueError("give pixel_values or vision_features")
            vision_features = self.encode_images(pixel_values)
        if image_index is not None:  # several prompts about one image: encode it once
            # index_select, not `features[image_index]`: on CPU with 2+ threads the latter's backward
            # (an accumulating index_put_) adds the prompts' gradients with atomic adds in the order
            # they arrive, so two runs of the same config and seed drifted apart in the last bits
            # from the first batch whose prompts about one image were split between threads
            vision_features = vision_features.index_select(0, image_index)
        embed = self.lm.get_input_embeddings()
        text = embed(input_ids)
        image = self.projector(vision_features.to(text.dtype))
        mask = torch.cat(
            [torch.ones(image.shape[:2], dtype=attention_mask.dtype, device=attention_mask.device), attention_mask], 1
        )
        return torch.cat([image, text], 1), mask

    def forward(
        self,
        input_ids: torch.Tensor,
        attention_mask: torch.Tensor,
        labels: torch.Tensor | None = None,
        pixel_values: torch.Tensor | None = None,
        vision_features: torch.Tensor | None = None,
        aux_labels: torch.Tensor | None = None,
        image_index: torch.Tensor | None = None,
    ) -> Seq2SeqLMOutput:
        """Seq2seq output; with `labels` (padding -100) also the training loss (see `_add_losses`).

        With the aux head enabled and `aux_labels` (B, num_image_tokens, 2 or 3) given (see
        `gcmp.model.aux_head`), the output also carries `.aux_loss`. `image_index`: see
        `encoder_inputs`.
        """
        embeds, mask = self.encoder_inputs(input_ids, attention_mask, pixel_values, vision_features, image_index)
        decoder_ids = None if labels is None else self.base_lm.prepare_decoder_input_ids_from_labels(labels)
        out = self.lm(inputs_embeds=embeds, attention_mask=mask, decoder_input_ids=decoder_ids)
        return self._add_losses(out, labels, embeds, aux_labels)

    def _add_losses(self, out: Seq2SeqLMOutput, labels: torch.Tensor | None, embeds: torch.Tensor,
                    aux_labels: torch.Tensor | None) -> Seq2SeqLMOutput:
        """Put the losses on `out`: `.aux_loss` (with `aux_labels`) and, with `labels`, `.lm_loss`
        (`example_mean_loss`) and `.loss`, the objective the training loop minimises: `lm_loss` +
        `model.aux.weight` x `aux_loss` + the other `LOSS_TERMS` `out` holds (weighted where made)."""
        if self.aux_head is not None and aux_labels is not None:
            n = aux_labels.shape[1]
            tokens = out.encoder_last_hidden_state if self.config.aux.on == "encoder" else embeds
            out["aux_loss"] = self.aux_head.loss(tokens[:, :n], aux_labels)
        if labels is not None:
            out["lm_loss"] = example_mean_loss(out.logits, labels)
            total = out["lm_loss"]
            for key in LOSS_TERMS:
                if key in out:
                    total = total + (self.config.aux.weight if key == "aux_loss" else 1.0) * out[key]
            out["loss"] = total
        return out

    # ---- prediction -----------------------------------------------------------------------
    @torch.no_grad()
    def predict(
        self,
        images: Sequence[Any],
        expressions: Sequence[str],
        mode: str = "box",
        num_beams: int = 3,
        max_new_tokens: int = 64,
        batch_size: int = 16,
    ) -> list[Prediction]:
        """Boxes (or points) in pixels of each image for each expression, with scores.

        Beam search returns `num_beams` sequences; the boxes are those of the best
        beam. A box's score is the geometric mean of the conditional probabilities of
        the tokens that spell it (from `compute_transition_scores`; separators and
        end-of-sequence excluded), i.e. exp(mean token log-probability), so boxes of
        different text lengths compare fairly. When other beams contain the same box
        (same grid coordinates), its score is the maximum over those beams.

        A `PointerGCMP` decodes greedily (`num_beams` does not apply): each box is read from
        the patch its pointer token chose and scored by that pointer's probability; `raw_text`
        is the boxes written by the `BoxCodec`.
        """
        if mode not in MODES:
            raise GcmpError(f"predict mode must be one of {list(MODES)}, got {mode!r}")
        if len(images) != len(expressions):
            raise GcmpError(f"predict got {len(images)} images but {len(expressions)} expressions")
        was_training = self.training
        self.eval()
        results: list[Prediction] = []
        try:
            for start in range(0, len(images), batch_size):
                pils = [_to_pil(im) for im in images[start : start + batch_size]]
                exprs = list(expressions[start : start + batch_size])
                results += self._predict_batch(pils, exprs, mode, num_beams, max_new_tokens)
        finally:
            self.train(was_training)
        return results

    def _predict_batch(self, pils, exprs, mode, num_beams, max_new_tokens) -> list[Prediction]:
        device = self.device
        pixel_values = self.preprocess(pils).to(device)
        enc = self.tokenize_prompts(exprs, mode).to(device)
        embeds, mask = self.encoder_inputs(enc["input_ids"], enc["attention_mask"], pixel_values, None)
        out = self.lm.generate(
            inputs_embeds=embeds,
            attention_mask=mask,
            num_beams=num_beams,
            num_return_sequences=num_beams,
            max_new_tokens=max_new_tokens,
            do_sample=False,
            output_scores=True,
            return_dict_in_generate=True,
        )
        beam_indices = getattr(out, "beam_indices", None) if num_beams > 1 else None
        logp = self.base_lm.compute_transition_scores(
            out.sequences, out.scores, beam_indices, normalize_logits=num_beams == 1
        )
        # sequences start with the decoder start token; transition scores cover the rest
        tokens = out.sequences[:, 1:].cpu().tolist()
        logp = logp.float().cpu().numpy()
        preds = []
        for i, pil in enumerate(pils):
            best_text, best_targets, merged = "", [], {}
            for b in range(num_beams):
                row = i * num_beams + b
                text, targets = self._scored_targets(tokens[row], logp[row], mode)
                if b == 0:
                    best_text, best_targets = text, targets
                for grid, prob in targets:
                    merged[grid] = max(merged.get(grid, 0.0), prob)
            coords = [BoxCodec.grid_to_pixels(g, pil.width, pil.height) for g, _ in best_targets]
            scores = [merged[g] for g, _ in best_targets]
            if mode == "box":
                preds.append(Prediction(boxes=coords, scores=scores, raw_text=best_text))
            else:
                preds.append(Prediction(boxes=[], scores=scores, raw_text=best_text, points=coords))
        return preds

    def _scored_targets(self, ids: list[int], logp: np.ndarray, mode: str) -> tuple[str, list[tuple[tuple, float]]]:
        """The decoded text of one sequence and its targets, each with exp(mean log-prob) of its tokens."""
        special = set(self.tokenizer.all_special_ids)
        kept = [(t, float(lp)) for t, lp in zip(ids, logp) if t not in special and math.isfinite(float(lp))]
        ends, ids_kept = [], []
        for t, _ in kept:
            ids_kept.append(t)
            ends.append(len(self.tokenizer.decode(ids_kept, skip_special_tokens=True)))
        text = self.tokenizer.decode(ids_kept, skip_special_tokens=True)
        scored = []
        for target in BoxCodec.parse(text, mode):
            total, count, prev = 0.0, 0, 0
            for (_, lp), end in zip(kept, ends):
                if end > target.start and prev < target.end:  # token's characters overlap the target
                    total, count = total + lp, count + 1
                prev = end
            scored.append((target.grid, float(min(1.0, max(0.0, math.exp(total / max(1, count)))))))
        return text, scored

    # ---- saving and loading -----------------------------------------------------------------
    def save_pretrained(self, directory: str | Path, state_dict: dict[str, torch.Tensor] | None = None) -> None:
        """Write the model folder described in the module docstring.

        `state_dict`: this model's full state (e.g. `accelerator.get_state_dict` under FSDP,
        where the parts' own tensors are shards); by default the parts' own state.
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        meta: dict[str, Any] = {"format": "gcmp", "version": FORMAT_VERSION, "config": to_dict(self.config)}
        if self.config.lm.is_reference:
            if self.config.lm.lora.enabled:
                self.lm.save_pretrained(str(directory / "lm_adapter"), state_dict=_part(state_dict, "lm."))
        else:
            meta["lm_config"] = self.base_lm.config.to_dict()
            _save_state(self.lm, directory / "lm.safetensors", _part(state_dict, "lm."))
        _save_state(self.projector, directory / "projector.safetensors", _part(state_dict, "projector."))
        if not self.config.vision.is_reference:
            _save_state(self.vision.model, directory / "vision.safetensors", _part(state_dict, "vision.model."))
        for name, head in self.heads().items():
            _save_state(head, directory / self.HEAD_FILES[name], _part(state_dict, name + "."))
        self.tokenizer.save_pretrained(str(directory / "tokenizer"))
        write_model_card(self, directory)
        # config.json last: a folder without it is visibly incomplete
        atomic_write_json(directory / CONFIG_FILE, meta, indent=2)

    @classmethod
    def from_pretrained(cls, directory: str | Path) -> "GCMP":
        """Load a folder written by `save_pretrained` as the class its config.json asks for (a
        `PointerGCMP` for `model.pointer.enabled`); a missing or corrupt file is a `GcmpError` naming it."""
        directory = Path(directory)
        if not directory.is_dir():
            raise GcmpError(f"GCMP checkpoint folder not found: {directory}")
        config_path = directory / CONFIG_FILE
        if not config_path.is_file():
            raise GcmpError(f"incomplete GCMP checkpoint: missing {config_path}")
        try:
            meta = json.loads(config_path.read_text(encoding="utf-8"))
            config = from_dict(GCMPConfig, meta["config"])
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise GcmpError(f"corrupt GCMP checkpoint file {config_path}: {exc}") from None
        if meta.get("format") != "gcmp" or meta.get("version") != FORMAT_VERSION:
            raise GcmpError(f"{config_path} is not a GCMP checkpoint of format version {FORMAT_VERSION}")
        tok_dir = directory / "tokenizer"
        if not tok_dir.is_dir():
            raise GcmpError(f"incomplete GCMP checkpoint: missing {tok_dir}")
        tokenizer = load_tokenizer(tok_dir)

        if config.vision.is_reference:
            vision = VisionEncoder(config.vision)
        else:
            vision = VisionEncoder(config.vision, create_timm_model(config.vision, load_weights=False))
            _load_state(vision.model, directory / "vision.safetensors")

        if config.lm.is_reference:
            base = load_base_lm(config.lm.name)
            model = cls._assemble_reference(config, vision, base, tokenizer, directory)
        else:
            if "lm_config" not in meta:
                raise GcmpError(f"corrupt GCMP checkpoint file {config_path}: no lm_config")
            base = T5ForConditionalGeneration(T5Config.from_dict(meta["lm_config"]))
            model = cls.from_parts(config, vision, base, tokenizer)
            _load_state(model.lm, directory / "lm.safetensors")
        _load_state(model.projector, directory / "projector.safetensors")
        for name, head in model.heads().items():
            _load_state(head, directory / model.HEAD_FILES[name])
        model.eval()
        return model

    @classmethod
    def _assemble_reference(cls, config, vision, base, tokenizer, directory: Path) -> "GCMP":
        """A GCMP on a base LM loaded by name, with its saved LoRA adapter."""
        if not config.lm.lora.enabled:
            return cls.from_parts(config, vision, base, tokenizer)
        from peft import PeftModel

        adapter = directory / "lm_adapter"
        for name in ("adapter_config.json", "adapter_model.safetensors"):
            if not (adapter / name).is_file():
                raise GcmpError(f"incomplete GCMP checkpoint: missing {adapter / name}")
        base.requires_grad_(False)
        try:
            lm = PeftModel.from_pretrained(base, str(adapter), is_trainable=True)
        except (OSError, ValueError, RuntimeError, SafetensorError) as exc:
            raise GcmpError(f"corrupt LoRA adapter in {adapter}: {str(exc).splitlines()[0]}") from None
        projector = build_projector(config.projector, vision.width, base.config.d_model)
        return cls.model_class(config)(config, vision, projector, lm, tokenizer)
