"""PointerGCMP: the tiny recipe's model, whose decoder points at image patches instead of spelling digits.

The paper's GCMP (`gcmp.model.gcmp`) writes each box as the text `x1,y1,x2,y2`. A tiny
model trained from scratch in minutes does not learn to spell coordinates, so this one
answers with pointer tokens (`gcmp.model.pointer_head`): its output vocabulary is the
LM's words plus one token per image patch (and, with `model.pointer.anchors`, one more
per patch for a relation's anchors). Each target is the pointer of the cell holding its
centre; its box is read from the pointed cell by the dense head (and refined from the
pixels around it), then written in the `BoxCodec` format, so callers see the same
`Prediction`s as from the paper's model.

    decoder state h -> logits = [ lm_head(h) (words) | query(h) . key(E_i) (+ word match) per patch i
                                  (| anchor pointers) ]
    pointer to patch i as the next decoder input -> embed(E_i)     (E: LM encoder outputs at the image)

`GCMP.build` and `GCMP.from_pretrained` return a `PointerGCMP` for a config with
`model.pointer.enabled`; its checkpoint folder adds `pointer.safetensors`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torchvision.ops import boxes as box_ops
from transformers.modeling_outputs import Seq2SeqLMOutput

from gcmp.model.box_codec import BoxCodec
from gcmp.model.gcmp import GCMP, Prediction, _to_pil
from gcmp.model.aux_head import WordTiedClassifier, fact_groups, spoken_forms, spoken_word
from gcmp.model.pointer_head import (CENTRE, MASK, PointerHead, cell_boxes, cell_sizes, centred_on_cells,
                                     mention_matrix, proposal_groups, read_boxes)
from gcmp.model.refine import jitter_boxes


INNER_SIDE = 0.6  # `inner_proposals`: the inner box's side in cells (objects lying in the suite's
# containers are 0.6-0.8 cells across at 224 px; from a one-cell box refined `refine_passes` times
# the refiner grows the box to the container's: docs/tiny_recipe.md, "The README's command again,
# inner proposals and longer crop pretraining")


def first_prompts(image_index: torch.Tensor | None, num_images: int, device: torch.device) -> torch.Tensor:
    """(num_images,) index of the first prompt about each image (`image_index` None: prompt i is image i)."""
    if image_index is None:
        return torch.arange(num_images, device=device)
    prompts = torch.arange(len(image_index), device=device)
    first = torch.full((num_images,), len(image_index), dtype=torch.long, device=device)
    return first.scatter_reduce(0, image_index, prompts, reduce="amin")


def _pixels(box, image) -> list[float]:
    """Normalised box [x1, y1, x2, y2] in pixels of PIL `image`."""
    x1, y1, x2, y2 = box
    return [x1 * image.width, y1 * image.height, x2 * image.width, y2 * image.height]


class PointerGCMP(GCMP):
    """A GCMP whose boxes are pointers over the image patches (`model.pointer`, see the module docstring)."""

    HEAD_FILES = {**GCMP.HEAD_FILES, "pointer_head": "pointer.safetensors"}

    def __init__(self, config, vision, projector, lm, tokenizer):
        super().__init__(config, vision, projector, lm, tokenizer)
        self.pointer_head = PointerHead(lm.config.d_model, config.pointer)
        aux = config.aux
        kinds = [("color", aux.colors), ("shape", aux.shapes)] + ([("texture", aux.textures)] if aux.texture else [])
        if config.pointer.crops:  # the crops' own word-tied classes (`PointerConfig.crops`): the aux head's
            dim, embedding = lm.config.d_model, lm.get_input_embeddings()
            self.pointer_head.attach_crop_classes(*[
                WordTiedClassifier(dim, [self._word_ids(v if kind != "texture" else spoken_word(kind, v))
                                         for v in values], embedding) for kind, values in kinds])
        self._mention_forms: list[list[int]] = []  # `crop_class_match`: token forms of each class
        self._mention_classes: list[int] = []  # their columns of `PointerHead.class_log_odds`
        if config.pointer.crop_class_match:
            first = 1  # each classifier's columns start with its background
            for kind, values in kinds:
                for k, value in enumerate(values):
                    for form in spoken_forms(kind, value):
                        ids = self._word_ids(form)
                        if self.tokenizer.unk_token_id not in ids:
                            self._mention_forms.append(ids)
                            self._mention_classes.append(first + k)
                first += len(values) + 1
            if config.pointer.crop_fact_match:  # one column per fact after the classes' (`attach_facts`)
                groups = fact_groups(aux.shapes)
                self.pointer_head.attach_facts([held for _, held in groups])
                for phrases, _ in groups:
                    for phrase in phrases:
                        ids = self._word_ids(phrase)
                        if self.tokenizer.unk_token_id not in ids:
                            self._mention_forms.append(ids)
                            self._mention_classes.append(first - 1)  # the column after the last so far
                    first += 1
            self._mention_columns = first - 1

    @property
    def pointer_offset(self) -> int:
        """Label / logit index of pointer cell 0 (the LM's output vocabulary comes first)."""
        return self.base_lm.config.vocab_size

    @property
    def anchor_offset(self) -> int:
        """Label / logit index of anchor-pointer cell 0 (`model.pointer.anchors`): after the target pointers."""
        return self.pointer_offset + self.vision.num_tokens

    # ---- training -----------------------------------------------------------------------------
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
    ) -> Seq2SeqLMOutput:
        """As `GCMP.forward`, with logits over the words and then one entry per image patch
        (`pointer_offset + cell`; anchors after those). `labels` are required (decode with `predict`).

        `dense_targets` (B, num_image_tokens, 8) adds the dense head's weighted loss as
        `.pointer_loss` (and, with `model.pointer.refine` and `pixel_values`, the box refiner's
        as `.refine_loss`); both are part of `.loss`.
        """
        if labels is None:
            raise ValueError("a pointer GCMP's forward needs labels (use predict to decode)")
        embeds, mask = self.encoder_inputs(input_ids, attention_mask, pixel_values, vision_features, image_index)
        enc, bias = self._encode(embeds, mask, attention_mask)
        cfg, head = self.config.pointer, self.pointer_head
        want_dense = dense_targets is not None or cfg.size_feature  # `size_feature` reads the cells' boxes
        dense = head.dense_outputs(self._dense_inputs(enc, embeds)) if want_dense else None
        first = None if pixel_values is None else first_prompts(image_index, len(pixel_values), enc.device)
        crop_loss = same = None
        has_crops = head.crop_classes is not None and first is not None and aux_labels is not None
        if has_crops and dense_targets is not None:
            crops, crop_labels, extra = self._training_crops(dense[first], dense_targets[first], aux_labels[first])
            crop_bias, z = self._crop_bias(pixel_values, crops, image_index, embeds, enc, attention_mask, input_ids)
            bias = bias + crop_bias
            same = self._same_inputs(z, crops, image_index, len(pixel_values), len(input_ids))
            if extra is not None:  # `crop_jitters`: more copies of the true boxes, for the classes only
                z = torch.cat([z, head.refiner.embed(pixel_values, extra[0], extra[1])])
                crop_labels = torch.cat([crop_labels, extra[2]])
            crop_loss = cfg.crop_weight * head.crop_loss(z, crop_labels)
        start = torch.full_like(labels[:, :1], self.base_lm.config.decoder_start_token_id)
        decoder_ids = torch.cat([start, labels[:, :-1]], 1)
        states = self._decode_states(decoder_ids, enc, mask)
        sizes = cell_sizes(dense, self.vision.grid) if cfg.size_feature else None
        logits = self._joint_logits(states, enc[:, : self.vision.num_tokens], bias, decoder_ids, same, sizes)
        out = Seq2SeqLMOutput(logits=logits, encoder_last_hidden_state=enc)
        if dense_targets is not None:
            out["pointer_loss"] = head.dense_loss(dense, dense_targets, cfg.box_weight, cfg.centre_weight)
            if head.refiner is not None and first is not None:
                out["refine_loss"] = cfg.refine_weight * head.refine_loss(
                    pixel_values, dense[first], dense_targets[first], self.vision.grid, cfg.refine_grow,
                    cfg.refine_from_cell, cfg.held_weight != 1)
        if crop_loss is not None:
            out["crop_loss"] = crop_loss
        return self._add_losses(out, labels, embeds, aux_labels)

    # ---- object-centred crops (`model.pointer.crops`) -------------------------------------------
    def _training_crops(self, dense: torch.Tensor, targets: torch.Tensor, aux_labels: torch.Tensor):
        """The training proposals of images with dense outputs (I, N, 7), targets (I, N, 8) and aux
        labels (I, N, C): every object's centre cell with its true box jittered, then the
        `crop_proposals` likeliest other cells of the centre map with their (detached) boxes, as
        (image, cell, box) tensors, and their [colour, shape (, texture)] labels (K, 2 or 3); then, with
        `crop_jitters` > 1, the other jittered copies of the true boxes as (image, box, labels), else None."""
        grid, m = self.vision.grid, min(self.config.pointer.crop_proposals, dense.shape[1])
        classes = len(self.pointer_head.crop_classes)  # the aux labels' first columns: colour, shape (, texture)
        is_centre = (targets[..., CENTRE] > 0) & (targets[..., MASK] > 0)
        true_image, true_cell = is_centre.nonzero(as_tuple=True)
        truth = cell_boxes(targets[true_image, true_cell][:, 2:8], true_cell, 1.0, 1.0, grid)[:, :4]
        scores = dense[..., 0].detach().masked_fill(is_centre, float("-inf"))
        top = scores.topk(m, dim=1).indices  # (I, m)
        top_image = torch.arange(len(dense), device=dense.device).repeat_interleave(m)
        top_cell = top.flatten()
        coarse = cell_boxes(dense[top_image, top_cell][:, 1:7].detach(), top_cell, 1.0, 1.0, grid)[:, :4]
        image = torch.cat([true_image, top_image])
        cell = torch.cat([true_cell, top_cell])
        boxes = torch.cat([jitter_boxes(truth), coarse]).clamp(0.0, 1.0)
        extra = None
        copies = self.config.pointer.crop_jitters - 1
        if copies > 0 and len(truth):
            extra = (true_image.repeat(copies), jitter_boxes(truth.repeat(copies, 1)).clamp(0.0, 1.0),
                     aux_labels[true_image, true_cell][:, :classes].repeat(copies, 1))
        return (image, cell, boxes), aux_labels[image, cell][:, :classes], extra

    def _crop_bias(self, pixel_values: torch.Tensor, crops, image_index: torch.Tensor | None,
                   embeds: torch.Tensor, enc: torch.Tensor, prompt_mask: torch.Tensor, input_ids: torch.Tensor,
                   groups: torch.Tensor | None = None):
        """The crops' word-match terms (B, H, N) and embeddings (K, D) of proposals `crops`
        (image, cell, box) on `pixel_values` (prompt b, token ids `input_ids[b]`, is about image
        `image_index[b]`); in eval mode the class term is scaled by `model.pointer.class_boost`;
        `groups` (`proposal_groups`) share their crop embeddings."""
        n = self.vision.num_tokens
        if image_index is None:
            image_index = torch.arange(len(embeds), device=embeds.device)
        image, cell, boxes = crops
        cfg = self.config.pointer
        mentions = self.class_mentions(input_ids) if cfg.crop_class_match else None
        return self.pointer_head.crop_match(pixel_values, image, boxes, cell, image_index, embeds[:, n:],
                                            enc[:, n:], prompt_mask, n, mentions,
                                            1.0 if self.training else cfg.class_boost, groups)

    def _same_inputs(self, z: torch.Tensor, crops, image_index: torch.Tensor | None, num_images: int,
                     num_prompts: int):
        """`PointerHead.same_logits`' per-prompt class probabilities and proposal mask of crop
        embeddings `z` at proposals `crops` (image, cell, box), or None without `crop_same_match`."""
        if self.pointer_head.same is None:
            return None
        if image_index is None:
            image_index = torch.arange(num_prompts, device=z.device)
        image, cell, _ = crops
        return self.pointer_head.proposal_probs(z, image, cell, image_index, num_images, self.vision.num_tokens)

    def class_mentions(self, input_ids: torch.Tensor) -> torch.Tensor:
        """(B, L, C) where prompts `input_ids` (B, L) say a colour or shape class of the crops, in any
        form the templates use (`model.pointer.crop_class_match`; `mention_matrix`)."""
        return mention_matrix(input_ids, self._mention_forms, self._mention_classes, self._mention_columns)

    def _prediction_crops(self, pixel_values: torch.Tensor, dense: torch.Tensor):
        """The prediction proposals of images with dense outputs (I, N, 7) (CPU): the
        `crop_proposals` likeliest cells of each centre map (with `crop_nms`, of those whose
        coarse boxes overlap no likelier one's) with their refined boxes."""
        cfg = self.config.pointer
        m = min(cfg.crop_proposals, dense.shape[1])
        if cfg.crop_nms > 0:
            top = [self._suppressed(d, m) for d in dense]
        else:
            top = dense[..., 0].topk(m, dim=1).indices.tolist()
        read = self._read_boxes(pixel_values, dense, top)
        device = pixel_values.device
        image = torch.tensor([i for i, cells in enumerate(top) for _ in cells], dtype=torch.long, device=device)
        cell = torch.tensor([c for cells in top for c in cells], dtype=torch.long, device=device)
        boxes = torch.tensor([b for r in read for b in r[0]], device=device)
        return image, cell, boxes

    def _inner_crops(self, pixel_values: torch.Tensor, crops):
        """`model.pointer.inner_proposals`: the inner proposals (image, cell, box) of prediction
        proposals `crops` (image, cell, refined box) and the index in `crops` of each one's holder:
        for each box at least `inner_proposals` cells wide and tall, a box `INNER_SIDE` cells square
        on its centre, refined once, at the cell of that centre; one per image and cell (the
        likelier holder's). None when off or no box is that large."""
        side = self.config.pointer.inner_proposals
        if not side:
            return None
        image, _, boxes = crops
        rows, cols = self.vision.grid
        wide = ((boxes[:, 2] - boxes[:, 0]) * cols >= side) & ((boxes[:, 3] - boxes[:, 1]) * rows >= side)
        large = wide.nonzero()[:, 0]  # indices into `crops`
        centre = (boxes[large, :2] + boxes[large, 2:]) / 2
        cells = (centre[:, 1] * rows).long().clamp(0, rows - 1) * cols + (centre[:, 0] * cols).long().clamp(0, cols - 1)
        seen, first = set(), []  # the likeliest large proposal of each (image, cell): proposals come likeliest first
        for k, key in enumerate(zip(image[large].tolist(), cells.tolist())):
            if key not in seen:
                seen.add(key)
                first.append(k)
        if not first:
            return None
        keep = torch.tensor(first, dtype=torch.long, device=boxes.device)
        image, centre = image[large][keep], centre[keep]
        half = torch.tensor([INNER_SIDE / cols, INNER_SIDE / rows], device=boxes.device, dtype=boxes.dtype) / 2
        refined, _ = self.pointer_head.refine_boxes(pixel_values, image, torch.cat([centre - half, centre + half], 1),
                                                    centre)
        return (image, cells[keep], refined), large[keep]

    def _answer_boxes(self, pixel_values: torch.Tensor, dense: torch.Tensor, cells: list[list[int]], inner):
        """`_read_boxes` of the pointed `cells`, where `inner` (`_pointer_pass`: the (B, N) cells whose
        inner proposal won for each prompt, and those proposals) gives a pointed cell the inner
        proposal's refined box and its centre as the point."""
        read = self._read_boxes(pixel_values, dense, cells)
        if inner is None:
            return read
        wins, (image, cell, boxes) = inner
        at = {(i, c): b for i, c, b in zip(image.tolist(), cell.tolist(), boxes.cpu().tolist())}
        for b, (pointed, (read_boxes_b, read_points_b)) in enumerate(zip(cells, read)):
            for j, c in enumerate(pointed):
                if wins[b, c]:
                    box = at[(b, c)]
                    read_boxes_b[j], read_points_b[j] = box, [(box[0] + box[2]) / 2, (box[1] + box[3]) / 2]
        return read

    def _suppressed(self, dense: torch.Tensor, m: int) -> list[int]:
        """`_prediction_crops`' cells of one image's dense outputs (N, 7) under `crop_nms`: greedy
        non-maximum suppression of the coarse boxes of the likeliest 4 x `m` cells, then the
        likeliest `m` kept (fewer only when fewer survive)."""
        order = dense[:, 0].topk(min(4 * m, len(dense))).indices
        boxes = cell_boxes(dense[order, 1:7], order, 1.0, 1.0, self.vision.grid)[:, :4]
        keep = box_ops.nms(boxes, dense[order, 0], self.config.pointer.crop_nms)
        return order[keep[:m]].tolist()

    # ---- the pointer decoder ------------------------------------------------------------------
    def _encode(self, embeds: torch.Tensor, mask: torch.Tensor, prompt_mask: torch.Tensor):
        """LM encoder outputs (B, N + L, D) and the pointer's word-match terms (B, H, N) or None."""
        enc = self.base_lm.encoder(inputs_embeds=embeds, attention_mask=mask).last_hidden_state
        n = self.vision.num_tokens
        bias = self.pointer_head.word_match(embeds[:, :n], embeds[:, n:], enc[:, n:], prompt_mask)
        return enc, bias

    def _dense_inputs(self, enc: torch.Tensor, embeds: torch.Tensor) -> torch.Tensor:
        """The per-patch tokens the pointer head's dense outputs read (see `PointerConfig.dense_skip`)."""
        n = self.vision.num_tokens
        return enc[:, :n] + embeds[:, :n] if self.config.pointer.dense_skip else enc[:, :n]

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

    def _decode_states(self, decoder_ids: torch.Tensor, enc: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        n = self.vision.num_tokens
        dec = self.base_lm.decoder(
            inputs_embeds=self._decoder_embeddings(decoder_ids, enc[:, :n]),
            encoder_hidden_states=enc, encoder_attention_mask=mask,
        )
        return dec.last_hidden_state

    def _joint_logits(self, states: torch.Tensor, patches: torch.Tensor, bias: torch.Tensor | None,
                      decoder_ids: torch.Tensor, same=None, sizes: torch.Tensor | None = None) -> torch.Tensor:
        """(B, T, vocab + N (+ N)) logits: the LM head's words, then the pointer over patches (+ `bias`,
        + the position term of `model.pointer.relative`, + with `same` (`_same_inputs`) the term of
        `model.pointer.crop_same_match`), then (`model.pointer.anchors`) the anchor pointer over
        patches. `decoder_ids` (B, T' >= T): the decoder inputs so far."""
        base, head = self.base_lm, self.pointer_head
        scaled = states * (base.config.d_model**-0.5) if base.config.scale_decoder_outputs else states
        words = base.lm_head(scaled)
        pointers = head.logits(states, patches, bias)
        cells = torch.full_like(decoder_ids, -1)  # the anchor cell each decoder input holds, or -1
        if head.anchor_query is not None:
            cells = torch.where(decoder_ids >= self.anchor_offset, decoder_ids - self.anchor_offset, cells)
        if head.relative is not None:
            pointers = pointers + head.relative_logits(states, cells, self.vision.grid, sizes)
        if same is not None:
            pointers = pointers + head.same_logits(states, cells, *same)
        parts = [words.float(), pointers]
        if head.anchor_query is not None:
            parts.append(head.anchor_logits(states, patches, bias))
        return torch.cat(parts, -1)

    # ---- prediction ---------------------------------------------------------------------------
    def _predict_batch(self, pils, exprs, mode, num_beams, max_new_tokens) -> list[Prediction]:
        """Greedy decoding over words + pointers (`num_beams` does not apply); boxes/points read
        from the pointed cells' dense outputs (or, with `inner_proposals`, a winning inner
        proposal's box: `_answer_boxes`). A box's score is its pointer's probability at the step
        it was chosen."""
        pixel_values, dense, cells, words, _, _, inner = self._pointer_pass(pils, exprs, mode, max_new_tokens)
        read = self._answer_boxes(pixel_values, dense, [[c for c, _ in pointed] for pointed in cells], inner)
        preds = []
        for pil, (boxes, points), pointed, said in zip(pils, read, cells, words):
            w, h = pil.width, pil.height
            boxes = [_pixels(b, pil) for b in boxes]
            points = [[x * w, y * h] for x, y in points]
            targets = boxes if mode == "box" else points
            text = BoxCodec.encode(targets, w, h, mode) if targets else \
                self.tokenizer.decode(said, skip_special_tokens=True)
            preds.append(Prediction(boxes=boxes if mode == "box" else [], scores=[p for _, p in pointed],
                                    raw_text=text, points=points if mode == "point" else []))
        return preds

    def _pointer_pass(self, pils, exprs, mode, max_new_tokens):
        """Model inputs and greedy pointers of a batch: pixel values, dense outputs (B, N, 7) (CPU),
        `_decode_pointers`' (cells, words), the LM encoder's input embeddings and outputs, and with
        `inner_proposals` the (B, N) cells whose inner proposal won for each prompt (CPU) with the
        inner proposals (`_inner_crops`), else None."""
        pixel_values = self.preprocess(pils).to(self.device)
        prompts = self.tokenize_prompts(exprs, mode).to(self.device)
        embeds, mask = self.encoder_inputs(prompts["input_ids"], prompts["attention_mask"], pixel_values, None)
        enc, bias = self._encode(embeds, mask, prompts["attention_mask"])
        dense = self.pointer_head.dense_outputs(self._dense_inputs(enc, embeds))
        sizes = cell_sizes(dense, self.vision.grid) if self.config.pointer.size_feature else None
        dense = dense.cpu()
        same = inner = None
        if self.pointer_head.crop_classes is not None:
            crops = self._prediction_crops(pixel_values, dense)
            iou = self.config.pointer.crop_group
            groups = proposal_groups(crops[0], crops[2], iou) if iou else None
            crop_bias, z = self._crop_bias(pixel_values, crops, None, embeds, enc, prompts["attention_mask"],
                                           prompts["input_ids"], groups)
            found = self._inner_crops(pixel_values, crops)
            if found is not None:  # `inner_proposals`: per prompt and cell, the crop whose terms are larger
                inner, source = found
                inner_bias, inner_z = self._crop_bias(pixel_values, inner, None, embeds, enc,
                                                      prompts["attention_mask"], prompts["input_ids"])
                shape = self.pointer_head.crop_classes[1]  # 0: background
                with torch.no_grad():
                    seen = shape(inner_z).argmax(-1)
                    other = (seen != 0) & (seen != shape(z[source]).argmax(-1))  # another object than its holder
                has = torch.zeros(len(pixel_values), self.vision.num_tokens, dtype=torch.bool, device=enc.device)
                has[inner[0][other], inner[1][other]] = True
                wins = has & (inner_bias.sum(1) > crop_bias.sum(1))  # (B, N); prompt b is about image b
                crop_bias = torch.where(wins[:, None, :], inner_bias, crop_bias)
                inner = (wins.cpu(), inner)
            bias = bias + crop_bias
            same = self._same_inputs(z, crops, None, len(pixel_values), len(exprs))
        cells, words = self._decode_pointers(enc, mask, bias, max_new_tokens, same, sizes)
        return pixel_values, dense, cells, words, embeds, enc, inner

    @torch.no_grad()
    def pointer_readout(self, images, expressions: Sequence[str], cells: Sequence[int],
                        boxes: Sequence[Sequence[float]] | None = None, max_new_tokens: int = 16) -> list[dict]:
        """What the pointer does with each expression and what it could have answered: per (image,
        expression, cell) triple, `pointed` (the target cells it points at, in order), `boxes`
        (the answer's boxes, pixels of the image, one per pointed cell, as `predict` gives them),
        `box_at_cell` (the box read and refined at `cells[i]`, the cell it should point at, or
        the inner proposal's there where it won, as for an answer), `aux`
        (the aux head's [colour, shape] classes at that cell; None without the aux head) and
        `crop` (the crops' [colour, shape] classes for the pixel box `boxes[i]`; None without
        `model.pointer.crops` or `boxes`); classes as in `model.aux` (0: background);
        `gcmp.eval.stages`. Images as for `predict`."""
        was_training = self.training
        self.eval()
        try:
            pils = [_to_pil(im) for im in images]
            pixel_values, dense, pointed, _, embeds, enc, inner = self._pointer_pass(pils, list(expressions), "box",
                                                                                      max_new_tokens)
            answers = self._answer_boxes(pixel_values, dense, [[c for c, _ in p] for p in pointed], inner)
            at_cell = self._answer_boxes(pixel_values, dense, [[int(c)] for c in cells], inner)
            aux, crop = self._classes_at(pils, pixel_values, enc if self.config.aux.on == "encoder" else embeds,
                                         cells, boxes)
        finally:
            self.train(was_training)
        return [{"pointed": [c for c, _ in p], "boxes": [_pixels(b, pil) for b in answer[0]],
                 "box_at_cell": _pixels(own[0][0], pil), "aux": None if aux is None else aux[i],
                 "crop": None if crop is None else crop[i]}
                for i, (pil, p, answer, own) in enumerate(zip(pils, pointed, answers, at_cell))]

    def _classes_at(self, pils, pixel_values: torch.Tensor, tokens: torch.Tensor, cells: Sequence[int],
                    boxes: Sequence[Sequence[float]] | None):
        """`pointer_readout`'s aux classes at `cells` of the image `tokens` (B, N + L, D) the aux head
        reads, and crop classes for the pixel `boxes` of `pils` (each a list per expression or None)."""
        index = torch.arange(len(pils), device=pixel_values.device)
        aux = crop = None
        if self.aux_head is not None:
            at = tokens[index, torch.tensor(list(cells), device=tokens.device)].float()
            aux = torch.stack([self.aux_head.color(at).argmax(-1), self.aux_head.shape(at).argmax(-1)], 1).tolist()
        if self.pointer_head.crop_classes is not None and boxes is not None:
            scale = torch.tensor([[p.width, p.height, p.width, p.height] for p in pils], device=pixel_values.device)
            norm = (torch.tensor([list(map(float, b)) for b in boxes], device=pixel_values.device) / scale).clamp(0, 1)
            z = self.pointer_head.refiner.embed(pixel_values, index, norm)
            crop = torch.stack([head(z).argmax(-1) for head in self.pointer_head.crop_classes], 1).tolist()
        return aux, crop

    def _decode_pointers(self, enc: torch.Tensor, mask: torch.Tensor, bias: torch.Tensor | None,
                         max_new_tokens: int, same=None,
                         sizes: torch.Tensor | None = None) -> tuple[list[list[tuple[int, float]]], list[list[int]]]:
        """Greedy decoding of a batch: per expression, its target pointers as (cell, probability) in
        the order chosen, and the word ids it said (`none`). Anchor pointers are fed back to the
        decoder but not returned. `same`: `_same_inputs` of the proposals, or None; `sizes`: the
        cells' `cell_sizes`, or None."""
        b, n, offset = enc.shape[0], self.vision.num_tokens, self.pointer_offset
        eos, device = self.base_lm.config.eos_token_id, enc.device
        ids = torch.full((b, 1), self.base_lm.config.decoder_start_token_id, dtype=torch.long, device=device)
        done = torch.zeros(b, dtype=torch.bool, device=device)
        used = torch.zeros(b, n, dtype=torch.bool, device=device)  # target cells pointed at
        used_anchor = torch.zeros(b, n, dtype=torch.bool, device=device)  # anchor cells pointed at
        cells: list[list[tuple[int, float]]] = [[] for _ in range(b)]
        words: list[list[int]] = [[] for _ in range(b)]
        for _ in range(max_new_tokens):
            logits = self._joint_logits(self._decode_states(ids, enc, mask)[:, -1:], enc[:, :n], bias, ids, same,
                                        sizes)[:, 0]
            self._mask_pointers(logits, used, used_anchor, [len(c) for c in cells])
            probs = logits.softmax(-1)
            nxt = self._next_tokens(probs, used.any(1))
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
        return cells, words

    def _mask_pointers(self, logits: torch.Tensor, used: torch.Tensor, used_anchor: torch.Tensor,
                       counts: list[int]) -> None:
        """Rule out (in place) the pointers that may not come next: a cell already pointed at, any
        target after `model.pointer.max_targets` of them (`counts`: targets so far), and an anchor
        once a target was pointed at or `max_targets` anchors were."""
        n, offset, limit = self.vision.num_tokens, self.pointer_offset, self.config.pointer.max_targets
        targets = logits[:, offset:offset + n]  # views: masking them masks `logits`
        targets[used] = float("-inf")
        targets[torch.tensor([c >= limit for c in counts], device=logits.device)] = float("-inf")
        if self.pointer_head.anchor_query is not None:
            anchor = logits[:, offset + n:]
            anchor[used_anchor] = float("-inf")
            anchor[used.any(1) | (used_anchor.sum(1) >= limit)] = float("-inf")

    def _next_tokens(self, probs: torch.Tensor, pointed: torch.Tensor) -> torch.Tensor:
        """(B,) the next token of each expression: the likeliest; with `model.pointer.set_decoding`, a
        pointer when the cells' total probability beats the best word's (times `set_more` where
        `pointed` (B,): the answer has a target already), then the likeliest cell."""
        if not self.config.pointer.set_decoding:
            return probs.argmax(-1)
        n, offset = self.vision.num_tokens, self.pointer_offset
        word = probs[:, :offset].max(-1)
        more = torch.where(pointed, self.config.pointer.set_more, 1.0).to(probs.dtype)
        cells = probs[:, offset:offset + n]
        options = [(word.values * more, word.indices), (cells.sum(-1), cells.argmax(-1) + offset)]
        if self.pointer_head.anchor_query is not None:
            options.append((probs[:, offset + n:].sum(-1), probs[:, offset + n:].argmax(-1) + offset + n))
        mass = torch.stack([m for m, _ in options], -1)
        return torch.stack([t for _, t in options], -1).gather(1, mass.argmax(-1, keepdim=True))[:, 0]

    def _read_boxes(self, pixel_values: torch.Tensor, dense: torch.Tensor, cells: list[list[int]]):
        """Per expression, (boxes, points) normalised to the image, read from the dense outputs
        (B, N, 7) at its pointed `cells` and refined from the pixels with `model.pointer.refine`."""
        read = [read_boxes(dense[i], pointed, 1.0, 1.0, self.vision.grid) for i, pointed in enumerate(cells)]
        if self.pointer_head.refiner is None or not any(cells):
            return read
        device = pixel_values.device
        image_index = torch.tensor([i for i, pointed in enumerate(cells) for _ in pointed], device=device)
        boxes = torch.tensor([x for r in read for x in r[0]], device=device)
        points = torch.tensor([x for r in read for x in r[1]], device=device)
        if self.config.pointer.refine_from_cell:  # the refiner starts at the pointed cell's centre, as it trained
            flat = torch.tensor([c for pointed in cells for c in pointed], dtype=torch.long)
            boxes = centred_on_cells(boxes, flat, self.vision.grid)
        for _ in range(self.config.pointer.refine_passes):  # `model.pointer.refine_passes`
            boxes, points = self.pointer_head.refine_boxes(pixel_values, image_index, boxes, points)
        boxes, points = boxes.cpu().tolist(), points.cpu().tolist()
        ends = np.cumsum([len(pointed) for pointed in cells]).tolist()
        return [(boxes[e - len(c):e], points[e - len(c):e]) for c, e in zip(cells, ends)]
