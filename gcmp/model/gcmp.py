"""GCMP: vision encoder -> projector -> image tokens prepended to a T5 prompt -> target text.

The vision tokens of one layer are projected to the LM width and put in front of
the embedded prompt as `inputs_embeds` (with an attention mask); the decoder is
trained with cross-entropy on the `BoxCodec` target text. `predict` runs beam
search and scores each box from its tokens' log-probabilities.

A saved GCMP is a folder:

    config.json             GCMPConfig (+ format version, the LM's T5Config when its weights are here)
    projector.safetensors   projector weights
    lm.safetensors          full LM weights (LoRA included) -- or lm_adapter/ (peft) when the base
                            LM is frozen and re-loaded by name
    vision.safetensors      encoder weights -- absent when the encoder is frozen and loaded from
                            timm pretrained weights or a checkpoint_path (a reference)
    aux.safetensors         the dense auxiliary head (`model.aux.enabled`; training only)
    pointer.safetensors     the pointer head (`model.pointer.enabled`, see `gcmp.model.pointer`)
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
from gcmp.model.pointer import PointerConfig, PointerHead, read_boxes
from gcmp.model.projector import ProjectorConfig, build_projector
from gcmp.model.tokenizer import load_tokenizer
from gcmp.model.vision import VisionConfig, VisionEncoder, create_timm_model

FORMAT_VERSION = 1
CONFIG_FILE = "config.json"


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


def _first_prompts(image_index: torch.Tensor | None, num_images: int, device: torch.device) -> torch.Tensor:
    """(num_images,) index of the first prompt about each image (`image_index` None: prompt i is image i)."""
    if image_index is None:
        return torch.arange(num_images, device=device)
    prompts = torch.arange(len(image_index), device=device)
    first = torch.full((num_images,), len(image_index), dtype=torch.long, device=device)
    return first.scatter_reduce(0, image_index, prompts, reduce="amin")


class GCMP(nn.Module):
    """The Goal-Conditioned Multimodal Perceptor. Build with `GCMP.build` or `GCMP.from_pretrained`."""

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
        self.pointer_head = PointerHead(lm.config.d_model, config.pointer) \
            if config.pointer.enabled else None

    def _word_ids(self, word: str) -> list[int]:
        """Token ids of `word` as it appears inside a prompt (no special tokens)."""
        return self.tokenizer(" " + word, add_special_tokens=False)["input_ids"] or [self.tokenizer.unk_token_id]

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def build(cls, config: GCMPConfig, tokenizer: PreTrainedTokenizerBase | None = None) -> "GCMP":
        """A new GCMP from `config`: timm encoder, fresh projector, T5 by name or from scratch."""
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
        return cls._assemble(config, vision, base, tokenizer)

    @classmethod
    def _assemble(cls, config: GCMPConfig, vision: VisionEncoder, base: nn.Module, tokenizer) -> "GCMP":
        if base.config.vocab_size < len(tokenizer):
            raise GcmpError(
                f"tokenizer has {len(tokenizer)} tokens but the language model's vocab_size is {base.config.vocab_size}"
            )
        projector = build_projector(config.projector, vision.width, base.config.d_model)
        return cls(config, vision, projector, finish_lm(base, config.lm), tokenizer)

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
        for head in (self.aux_head, self.pointer_head):  # trained at the projector's learning rate
            if head is not None:
                groups["projector"] += list(head.parameters())
        for name, p in self.lm.named_parameters():
            if p.requires_grad:
                groups["lora" if "lora_" in name else "lm"].append(p)
        return {k: v for k, v in groups.items() if v}

    # ---- inputs ---------------------------------------------------------------------------
    def preprocess(self, images: Sequence[Any]) -> torch.Tensor:
        """Images (PIL or HxWx3 uint8) resized to the encoder's size and normalised: (B, 3, S, S)."""
        h, w = self.vision.image_size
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
        """Vision tokens (B, N, C) before the projector (what the feature cache stores)."""
        return self.vision(pixel_values)

    def _encoder_inputs(
        self,
        input_ids: torch.Tensor,
        attention_mask: torch.Tensor,
        pixel_values: torch.Tensor | None,
        vision_features: torch.Tensor | None,
        image_index: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        if vision_features is None:
            if pixel_values is None:
                raise ValueError("give pixel_values or vision_features")
            vision_features = self.encode_images(pixel_values)
        if image_index is not None:  # several prompts about one image: encode it once
            vision_features = vision_features[image_index]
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
        dense_targets: torch.Tensor | None = None,
        image_index: torch.Tensor | None = None,
    ):
        """Seq2seq output (with `.loss` when `labels` are given; padding in labels is -100).

        With the aux head enabled and `aux_labels` (B, num_image_tokens, 2 or 3) given (see
        `gcmp.model.aux_head`), the output also carries `.aux_loss`. A pointer model's logits
        cover the words and then one entry per image patch (`pointer_offset + cell`);
        `dense_targets` (B, num_image_tokens, 8) adds its weighted dense loss as `.pointer_loss`
        (and, with `model.pointer.refine` and `pixel_values`, the box refiner's as `.refine_loss`).
        `image_index` (B,): prompt b is about image `image_index[b]` of `pixel_values` /
        `vision_features` (fewer images than prompts; each is encoded once).
        """
        embeds, mask = self._encoder_inputs(input_ids, attention_mask, pixel_values, vision_features, image_index)
        if self.pointer_head is not None:
            out = self._pointer_forward(embeds, mask, labels, attention_mask)
            if dense_targets is not None:
                cfg = self.config.pointer
                dense = self.pointer_head.dense_outputs(self._dense_inputs(out.encoder_last_hidden_state, embeds))
                out["pointer_loss"] = self.pointer_head.dense_loss(dense, dense_targets, cfg.box_weight, cfg.centre_weight)
                if self.pointer_head.refiner is not None and pixel_values is not None:
                    first = _first_prompts(image_index, len(pixel_values), dense.device)
                    out["refine_loss"] = cfg.refine_weight * self.pointer_head.refine_loss(
                        pixel_values, dense[first], dense_targets[first], self.vision.grid)
        else:
            out = self.lm(inputs_embeds=embeds, attention_mask=mask, labels=labels)
        if self.aux_head is not None and aux_labels is not None:
            n = aux_labels.shape[1]
            tokens = out.encoder_last_hidden_state if self.config.aux.on == "encoder" else embeds
            out["aux_loss"] = self.aux_head.loss(tokens[:, :n], aux_labels)
        return out

    # ---- pointer decoding -------------------------------------------------------------------
    @property
    def pointer_offset(self) -> int:
        """Label / logit index of pointer cell 0 (the LM's output vocabulary comes first)."""
        return self.base_lm.config.vocab_size

    @property
    def anchor_offset(self) -> int:
        """Label / logit index of anchor-pointer cell 0 (`model.pointer.anchors`): after the target pointers."""
        return self.pointer_offset + self.vision.num_tokens

    def _decoder_embeddings(self, ids: torch.Tensor, patches: torch.Tensor) -> torch.Tensor:
        """Decoder input embeddings: word embeddings, or the pointer head's embedding of the pointed patch."""
        offset, n = self.pointer_offset, self.vision.num_tokens
        ids = ids.masked_fill(ids < 0, self.base_lm.config.pad_token_id)
        is_pointer = ids >= offset
        words = self.lm.get_input_embeddings()(ids.masked_fill(is_pointer, 0))
        cells = (ids - offset).clamp(min=0)
        anchor = cells >= n
        pointed = self.pointer_head.embeddings(patches, torch.where(anchor, cells - n, cells), anchor).to(words.dtype)
        return torch.where(is_pointer[..., None], pointed, words)

    def _joint_logits(self, states: torch.Tensor, patches: torch.Tensor, bias: torch.Tensor | None,
                      decoder_ids: torch.Tensor) -> torch.Tensor:
        """(B, T, vocab + N (+ N)) logits: the LM head's words, then the pointer over patches (+ `bias`,
        + the position term of `model.pointer.relative`), then (`model.pointer.anchors`) the anchor
        pointer over patches. `decoder_ids` (B, T' >= T): the decoder inputs so far."""
        base = self.base_lm
        scaled = states * (base.config.d_model**-0.5) if base.config.scale_decoder_outputs else states
        words = base.lm_head(scaled)
        pointers = self.pointer_head.logits(states, patches, bias)
        if self.pointer_head.relative is not None:
            cells = torch.full_like(decoder_ids, -1)  # the anchor cell each decoder input holds, or -1
            if self.pointer_head.anchor_query is not None:
                cells = torch.where(decoder_ids >= self.anchor_offset, decoder_ids - self.anchor_offset, cells)
            pointers = pointers + self.pointer_head.relative_logits(states, cells, self.vision.grid)
        parts = [words.float(), pointers]
        if self.pointer_head.anchor_query is not None:
            parts.append(self.pointer_head.anchor_logits(states, patches, bias))
        return torch.cat(parts, -1)

    def _dense_inputs(self, enc: torch.Tensor, embeds: torch.Tensor) -> torch.Tensor:
        """The per-patch tokens the pointer head's dense outputs read (see `PointerConfig.dense_skip`)."""
        n = self.vision.num_tokens
        return enc[:, :n] + embeds[:, :n] if self.config.pointer.dense_skip else enc[:, :n]

    def _pointer_encode(self, embeds: torch.Tensor, mask: torch.Tensor, prompt_mask: torch.Tensor):
        """LM encoder outputs (B, N + L, D) and the pointer's word-match terms (B, H, N) or None."""
        enc = self.base_lm.encoder(inputs_embeds=embeds, attention_mask=mask).last_hidden_state
        n = self.vision.num_tokens
        bias = self.pointer_head.word_match(embeds[:, :n], embeds[:, n:], enc[:, n:], prompt_mask)
        return enc, bias

    def _decode_states(self, decoder_ids: torch.Tensor, enc: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        n = self.vision.num_tokens
        dec = self.base_lm.decoder(
            inputs_embeds=self._decoder_embeddings(decoder_ids, enc[:, :n]),
            encoder_hidden_states=enc, encoder_attention_mask=mask,
        )
        return dec.last_hidden_state

    def _pointer_forward(self, embeds, mask, labels: torch.Tensor | None, prompt_mask: torch.Tensor):
        enc, bias = self._pointer_encode(embeds, mask, prompt_mask)
        if labels is None:
            raise ValueError("a pointer GCMP's forward needs labels (use predict to decode)")
        start = torch.full_like(labels[:, :1], self.base_lm.config.decoder_start_token_id)
        decoder_ids = torch.cat([start, labels[:, :-1]], 1)
        states = self._decode_states(decoder_ids, enc, mask)
        logits = self._joint_logits(states, enc[:, : self.vision.num_tokens], bias, decoder_ids)
        return Seq2SeqLMOutput(logits=logits, encoder_last_hidden_state=enc)

    def _predict_pointer_batch(self, pils, exprs, mode, max_new_tokens) -> list[Prediction]:
        """Greedy decoding over words + pointers; boxes/points read from the pointed cells' dense outputs.

        A pointer's score is its probability at the step it was chosen; a cell is pointed at
        most once per expression; at most `model.pointer.max_targets` pointers are decoded
        (`model.pointer.set_decoding`: word or pointer by the pointers' total probability).
        """
        device = self.device
        pixel_values = self.preprocess(pils).to(device)
        enc_in = self.tokenize_prompts(exprs, mode).to(device)
        embeds, mask = self._encoder_inputs(enc_in["input_ids"], enc_in["attention_mask"], pixel_values, None)
        enc, bias = self._pointer_encode(embeds, mask, enc_in["attention_mask"])
        n, offset, eos = self.vision.num_tokens, self.pointer_offset, self.base_lm.config.eos_token_id
        patches = enc[:, :n]
        dense = self.pointer_head.dense_outputs(self._dense_inputs(enc, embeds)).cpu()
        b = len(pils)
        ids = torch.full((b, 1), self.base_lm.config.decoder_start_token_id, dtype=torch.long, device=device)
        done = torch.zeros(b, dtype=torch.bool, device=device)
        cells: list[list[tuple[int, float]]] = [[] for _ in range(b)]
        words: list[list[int]] = [[] for _ in range(b)]
        used = torch.zeros(b, n, dtype=torch.bool, device=device)
        anchors = self.pointer_head.anchor_query is not None
        used_anchor = torch.zeros(b, n, dtype=torch.bool, device=device)
        max_targets = self.config.pointer.max_targets
        for _ in range(max_new_tokens):
            logits = self._joint_logits(self._decode_states(ids, enc, mask)[:, -1:], patches, bias, ids)[:, 0]
            targets = logits[:, offset:offset + n]  # views: masking them masks `logits`
            targets[used] = float("-inf")
            targets[torch.tensor([len(c) >= max_targets for c in cells], device=device)] = float("-inf")
            if anchors:  # anchors come first, each once, at most max_targets of them
                anchor = logits[:, offset + n:]
                anchor[used_anchor] = float("-inf")
                anchor[used.any(1) | (used_anchor.sum(1) >= max_targets)] = float("-inf")
            probs = logits.softmax(-1)
            nxt = probs.argmax(-1)
            if self.config.pointer.set_decoding:  # point when the cells together beat the best word
                options = [probs[:, :offset].max(-1), (probs[:, offset:offset + n].sum(-1),
                                                       probs[:, offset:offset + n].argmax(-1) + offset)]
                if anchors:
                    options.append((probs[:, offset + n:].sum(-1), probs[:, offset + n:].argmax(-1) + offset + n))
                mass = torch.stack([m for m, _ in options], -1)
                nxt = torch.stack([t for _, t in options], -1).gather(1, mass.argmax(-1, keepdim=True))[:, 0]
            for i in range(b):
                if done[i]:
                    continue
                t = int(nxt[i])
                if t == eos:
                    done[i] = True
                elif t >= offset + n:
                    used_anchor[i, t - offset - n] = True
                elif t >= offset:
                    cells[i].append((t - offset, float(probs[i, t])))
                    used[i, t - offset] = True
                else:
                    words[i].append(t)
            nxt = nxt.masked_fill(done, self.base_lm.config.pad_token_id)
            ids = torch.cat([ids, nxt[:, None]], 1)
            if bool(done.all()):
                break
        read = [read_boxes(dense[i], [c for c, _ in cells[i]], 1.0, 1.0, self.vision.grid) for i in range(b)]
        if self.pointer_head.refiner is not None and any(cells):
            image_index = torch.tensor([i for i in range(b) for _ in cells[i]], device=device)
            boxes, points = self.pointer_head.refine_boxes(
                pixel_values, image_index, torch.tensor([x for r in read for x in r[0]], device=device),
                torch.tensor([x for r in read for x in r[1]], device=device))
            boxes, points = boxes.cpu().tolist(), points.cpu().tolist()
            ends = np.cumsum([len(c) for c in cells]).tolist()
            read = [(boxes[e - len(c):e], points[e - len(c):e]) for c, e in zip(cells, ends)]
        preds = []
        for i, pil in enumerate(pils):
            w, h = pil.width, pil.height
            boxes = [[x1 * w, y1 * h, x2 * w, y2 * h] for x1, y1, x2, y2 in read[i][0]]
            points = [[x * w, y * h] for x, y in read[i][1]]
            scores = [p for _, p in cells[i]]
            targets = boxes if mode == "box" else points
            text = BoxCodec.encode(targets, pil.width, pil.height, mode) if targets else \
                self.tokenizer.decode(words[i], skip_special_tokens=True)
            if mode == "box":
                preds.append(Prediction(boxes=boxes, scores=scores, raw_text=text))
            else:
                preds.append(Prediction(boxes=[], scores=scores, raw_text=text, points=points))
        return preds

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

        A pointer model (`model.pointer.enabled`) decodes greedily (`num_beams` does not
        apply): each box is read from the patch its pointer token chose and scored by that
        pointer's probability; `raw_text` is the boxes written by the `BoxCodec`.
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
                if self.pointer_head is not None:
                    results += self._predict_pointer_batch(pils, exprs, mode, max_new_tokens)
                else:
                    results += self._predict_batch(pils, exprs, mode, num_beams, max_new_tokens)
        finally:
            self.train(was_training)
        return results

    def _predict_batch(self, pils, exprs, mode, num_beams, max_new_tokens) -> list[Prediction]:
        device = self.device
        pixel_values = self.preprocess(pils).to(device)
        enc = self.tokenize_prompts(exprs, mode).to(device)
        embeds, mask = self._encoder_inputs(enc["input_ids"], enc["attention_mask"], pixel_values, None)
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
        if self.aux_head is not None:
            _save_state(self.aux_head, directory / "aux.safetensors", _part(state_dict, "aux_head."))
        if self.pointer_head is not None:
            _save_state(self.pointer_head, directory / "pointer.safetensors", _part(state_dict, "pointer_head."))
        self.tokenizer.save_pretrained(str(directory / "tokenizer"))
        write_model_card(self, directory)
        # config.json last: a folder without it is visibly incomplete
        atomic_write_json(directory / CONFIG_FILE, meta, indent=2)

    @classmethod
    def from_pretrained(cls, directory: str | Path) -> "GCMP":
        """Load a folder written by `save_pretrained`; a missing or corrupt file is a `GcmpError` naming it."""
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
            model = cls._assemble(config, vision, base, tokenizer)
            _load_state(model.lm, directory / "lm.safetensors")
        _load_state(model.projector, directory / "projector.safetensors")
        if model.aux_head is not None:
            _load_state(model.aux_head, directory / "aux.safetensors")
        if model.pointer_head is not None:
            _load_state(model.pointer_head, directory / "pointer.safetensors")
        model.eval()
        return model

    @classmethod
    def _assemble_reference(cls, config, vision, base, tokenizer, directory: Path) -> "GCMP":
        """A GCMP on a base LM loaded by name, with its saved LoRA adapter."""
        if not config.lm.lora.enabled:
            return cls._assemble(config, vision, base, tokenizer)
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
        return cls(config, vision, projector, lm, tokenizer)
