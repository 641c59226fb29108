"""The training loop: one explicit loop on `accelerate.Accelerator`.

Per optimizer step: `ga` micro-batches (gradients synchronised only on the last),
clipping, AdamW over per-part parameter groups, a cosine schedule with warmup.
Data order, the box/point mix and all RNG state are reproducible from the seed and
the checkpoint, so `resume=True` continues exactly where a killed run stopped. On
CPU the weights are bit-identical for the same config and seed: the one thing that
changed them between runs, the number of intra-op threads (`num_threads`), is
recorded in the run's config.yaml (see `gcmp.train.run_folder`).
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import time
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from accelerate import Accelerator
from accelerate.utils import broadcast, set_seed
from torch.optim.lr_scheduler import LambdaLR
from torch.utils.data import DataLoader
from torchvision.ops import box_iou
from tqdm.auto import tqdm

from gcmp.config import flatten, save_config, to_dict
from gcmp.errors import GcmpError
from gcmp.model.aux_head import patch_labels
from gcmp.model.gcmp import GCMP, LOSS_TERMS
from gcmp.model.pointer_head import dense_targets
from gcmp.model.tokenizer import build_tokenizer, load_tokenizer
from gcmp.train.cache import FeatureCache, cache_fingerprint
from gcmp.train.checkpoint import keep_trainable_only, list_checkpoints, load_checkpoint, save_checkpoint, save_model
from gcmp.train.config import TrainConfig
from gcmp.train.crop_pretrain import crop_parameters, pretrain_crops
from gcmp.train.data import Collator, PairDataset, SceneTargets, load_pairs, object_values
from gcmp.train.run_folder import CONFIG_FILE, prepare_run

METRICS_FILE = "metrics.jsonl"


def resolve_mixed_precision(value: str) -> str:
    """`auto` -> bf16 on a GPU that supports it, otherwise no mixed precision."""
    if value != "auto":
        return value
    return "bf16" if torch.cuda.is_available() and torch.cuda.is_bf16_supported() else "no"


def split_refiner(parts: dict[str, list], model) -> dict[str, list]:
    """`parts` (`GCMP.parameter_groups`) with the pointer head's box refiner and crop classes moved
    out of the projector's group into a `refiner` group (`optim.lr_refiner`); unchanged when the
    model has neither."""
    head = getattr(model, "pointer_head", None)
    mine = [] if head is None or head.refiner is None else list(head.refiner.parameters())
    if head is not None and head.crop_classes is not None:
        mine += list(head.crop_classes.parameters())
    if not mine:
        return parts
    ids = {id(p) for p in mine}
    out = {name: [p for p in ps if id(p) not in ids] for name, ps in parts.items()}
    out["refiner"] = [p for p in mine if p.requires_grad]
    return {name: ps for name, ps in out.items() if ps}


def cosine_with_warmup(warmup: int, total: int, min_ratio: float):
    """LR multiplier at optimizer step s: linear warmup, then cosine down to `min_ratio`."""

    def factor(s: int) -> float:
        if s < warmup:
            return (s + 1) / (warmup + 1)
        progress = min(1.0, (s - warmup) / max(1, total - warmup))
        return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))

    return factor


def epoch_indices(
    num_pairs: int, seed: int, epoch: int, per_epoch: int, rank: int, world: int, batch_size: int,
    rows: Sequence[int] | None = None, pairs_per_image: int = 1,
) -> list[int]:
    """This process's pair indices for `epoch`, in micro-batch order.

    A seeded permutation cut to `per_epoch`; global micro-batch k is its k-th run of
    `batch_size * world` pairs and this process takes slice `rank` of it, so the pairs
    of an optimizer step do not depend on how many processes share them. With
    `pairs_per_image` > 1 and the pairs' scene `rows`, each scene's pairs are shuffled and
    cut into groups of that many, and the permutation is over the groups.
    """
    rng = np.random.default_rng([seed, epoch, 7])
    if pairs_per_image > 1 and rows is not None:
        by_row: dict[int, list[int]] = {}
        for index, row in enumerate(rows):
            by_row.setdefault(int(row), []).append(index)
        groups = []
        for members in by_row.values():
            members = [members[i] for i in rng.permutation(len(members))]
            groups += [members[i : i + pairs_per_image] for i in range(0, len(members), pairs_per_image)]
        perm = np.array([i for g in rng.permutation(len(groups)) for i in groups[g]])[:per_epoch]
    else:
        perm = rng.permutation(num_pairs)[:per_epoch]
    return [int(i) for i in perm.reshape(-1, world, batch_size)[:, rank].reshape(-1)]


def _flat(d: dict[str, Any]) -> dict[str, Any]:
    """Config as flat scalars (trackers such as tensorboard's hparams accept nothing else)."""
    return {k: "null" if v is None else v if isinstance(v, (int, float, str, bool)) else json.dumps(v)
            for k, v in flatten(d).items()}


def set_flush_denormal() -> None:
    """Flush denormals to zero, on this thread and the threads torch starts later; warn when some of
    torch's threads already run (they keep denormals, so results differ in the last bits from a
    `gcmp-train` process, where this comes first)."""
    torch.set_flush_denormal(True)
    n = 1 << 16
    tiny = torch.full((n * max(1, torch.get_num_threads()),), 1e-39) * 1.0  # one chunk per thread
    if bool((tiny != 0).any()):
        warnings.warn("flush_denormal: torch's worker threads started before it was set and keep denormals; "
                      "run gcmp-train in its own process for weights bit-identical to it", RuntimeWarning)


def set_deterministic() -> None:
    """Deterministic kernels where torch has them (a warning where it has not), no cuDNN autotuning."""
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")  # read when cuBLAS starts
    torch.use_deterministic_algorithms(True, warn_only=True)
    torch.backends.cudnn.deterministic = True
    torch.backends.cudnn.benchmark = False


class Trainer:
    """Holds the pieces of one training run; `run()` trains and returns a summary."""

    def __init__(self, cfg: TrainConfig, resume: bool = False, overwrite: bool = False):
        self.started = time.perf_counter()
        self.resume = resume
        self.out = Path(cfg.output_dir)
        # several processes without a GPU: accelerate only picks gloo (MULTI_CPU) when told cpu=True
        multi_cpu = torch.cuda.device_count() == 0 and int(os.environ.get("WORLD_SIZE", "1")) > 1
        self.accelerator = Accelerator(
            cpu=multi_cpu,
            mixed_precision=resolve_mixed_precision(cfg.mixed_precision),
            log_with=list(cfg.tracking.log_with) or None,
            project_dir=str(self.out),
        )
        acc = self.accelerator
        cfg = prepare_run(cfg, resume, overwrite, main_process=acc.is_main_process)  # before anything is written
        acc.wait_for_everyone()
        self.cfg = cfg
        if cfg.num_threads is None:
            cfg.num_threads = torch.get_num_threads()  # recorded in config.yaml: results depend on it
        torch.set_num_threads(cfg.num_threads)
        if cfg.flush_denormal:
            set_flush_denormal()
        if cfg.deterministic:
            set_deterministic()
        self.anchors = cfg.model.pointer.enabled and cfg.model.pointer.anchors
        self.train_ds, self.pairs = load_pairs(cfg.data_dir, cfg.data.train_split, cfg.data.max_train_pairs,
                                               anchors=self.anchors)
        self.tokenizer = self._tokenizer()
        pointer = cfg.model.pointer.enabled
        if cfg.model.aux.enabled:
            self._fill_aux_vocab()
        set_seed(cfg.seed)  # the same initial weights on every process and on resume
        model = GCMP.build(cfg.model, self.tokenizer)
        if cfg.gradient_checkpointing:
            model.base_lm.activation_checkpointing_enable(activation_checkpointing_kwargs={"use_reentrant": False})
            if not cfg.model.vision.freeze:
                model.vision.model.set_grad_checkpointing(True)
        self.model_ref = model

        world = acc.num_processes
        if cfg.effective_batch_size % (cfg.batch_size * world):
            raise GcmpError(
                f"effective_batch_size {cfg.effective_batch_size} is not a multiple of "
                f"batch_size {cfg.batch_size} x {world} processes"
            )
        self.ga = cfg.effective_batch_size // (cfg.batch_size * world)
        self.steps_per_epoch = len(self.pairs) // cfg.effective_batch_size
        if self.steps_per_epoch == 0:
            raise GcmpError(
                f"{len(self.pairs)} training pairs in {cfg.data_dir} are fewer than one "
                f"effective batch ({cfg.effective_batch_size}); lower effective_batch_size"
            )
        self.total_steps = cfg.max_steps or cfg.epochs * self.steps_per_epoch

        lrs = {"vision": cfg.optim.lr_vision, "projector": cfg.optim.lr_projector,
               "lora": cfg.optim.lr_lora, "lm": cfg.optim.lr_lm}
        parts = model.parameter_groups()
        if cfg.optim.lr_refiner is not None:
            parts, lrs["refiner"] = split_refiner(parts, model), cfg.optim.lr_refiner
        groups = [{"params": ps, "lr": lrs[name], "name": name} for name, ps in parts.items()]
        if not groups:
            raise GcmpError("nothing to train: every part of the model is frozen")
        optimizer = torch.optim.AdamW(groups, betas=tuple(cfg.optim.betas), weight_decay=cfg.optim.weight_decay)
        self.scheduler = LambdaLR(
            optimizer, cosine_with_warmup(cfg.optim.warmup_steps, self.total_steps, cfg.optim.min_lr_ratio)
        )
        self.model, self.optimizer = acc.prepare(model, optimizer)
        acc.register_for_checkpointing(self.scheduler)
        keep_trainable_only(acc)

        features = self._feature_cache() if cfg.cache_vision_features else None
        grid = model.vision.grid
        aux = cfg.model.aux
        aux_labels = SceneTargets(self.train_ds, functools.partial(
            patch_labels, grid=grid, colors=aux.colors, shapes=aux.shapes, extra=aux.extra_vocabs(),
            centre_cells=aux.centre_cells,
        )) if aux.enabled else None
        self.pointer_grid = grid if pointer else None
        self.owned_cells = bool(pointer and cfg.model.pointer.owned_cells)
        self.dataset = PairDataset(
            self.train_ds, self.pairs, model.preprocess, cfg.seed, cfg.data.point_ratio, features,
            aux_labels=aux_labels, aux_target_grid=grid if aux.target else None, pointer_grid=self.pointer_grid,
            dense=self._dense(self.train_ds), hflip=cfg.data.hflip, grid=grid, noise_words=cfg.data.noise_words,
            shuffle_targets=cfg.data.shuffle_targets,
            owned_cells=self.owned_cells,
        )
        self.collate = Collator(self.tokenizer, cfg.model.max_prompt_tokens, cfg.model.max_target_tokens,
                                pointer_offset=model.pointer_offset if pointer else None,
                                share_images=cfg.data.pairs_per_image > 1,
                                anchor_offset=model.anchor_offset if self.anchors else None)
        self.val = self._val_sample() if cfg.eval.val_samples > 0 else None

    # ---- setup helpers ----------------------------------------------------------------------------
    def _fill_aux_vocab(self) -> None:
        """Empty aux vocabularies get the training split's colours/shapes (saved with the model config)."""
        aux = self.cfg.model.aux
        if not aux.colors:
            aux.colors = object_values(self.train_ds, "color")
        if not aux.shapes:
            aux.shapes = object_values(self.train_ds, "shape")
        if aux.texture and not aux.textures:
            aux.textures = object_values(self.train_ds, "texture")
        if aux.category and not aux.categories:
            aux.categories = object_values(self.train_ds, "category")

    def _tokenizer(self):
        cfg, acc = self.cfg, self.accelerator
        source = cfg.model.tokenizer or cfg.model.lm.name
        if source is not None:
            return load_tokenizer(source)
        path = self.out / "tokenizer"
        if acc.is_main_process and not (path / "tokenizer.json").is_file():
            tmp = self.out / "tokenizer.tmp"
            build_tokenizer(self.pairs.texts()).save_pretrained(str(tmp))
            tmp.rename(path)
        acc.wait_for_everyone()
        return load_tokenizer(path)

    def _feature_cache(self) -> FeatureCache:
        cfg, acc, model = self.cfg, self.accelerator, self.model_ref
        scene_ids = list(self.train_ds["scene_id"])
        fingerprint = cache_fingerprint(cfg.model.vision, model.vision.image_size, scene_ids, cfg.cache_dtype)
        directory = Path(cfg.cache_dir) if cfg.cache_dir else self.out / "feature_cache" / cfg.data.train_split
        cache = FeatureCache(directory, fingerprint)
        if not cache.is_complete():
            device = acc.device

            def encode(rows: list[int]) -> torch.Tensor:
                pixels = model.preprocess([self.train_ds[r]["image"] for r in rows]).to(device)
                with acc.autocast():
                    return model.encode_images(pixels)

            bar = tqdm(total=len(scene_ids), desc="feature cache", disable=not acc.is_local_main_process)
            cache.build(encode, acc.process_index, acc.num_processes, cfg.batch_size, bar.update)
            bar.close()
            acc.wait_for_everyone()
            if acc.is_main_process:
                cache.finish()
        acc.wait_for_everyone()
        return cache

    def _val_sample(self):
        cfg = self.cfg
        ds, pairs = load_pairs(cfg.data_dir, cfg.data.val_split, anchors=self.anchors)
        take = np.linspace(0, len(pairs) - 1, num=min(cfg.eval.val_samples, len(pairs))).round().astype(int)
        pairs = [pairs[i] for i in sorted(set(take.tolist()))]
        return PairDataset(ds, pairs, self.model_ref.preprocess, cfg.seed, 0.0, fixed_mode="box",
                           pointer_grid=self.pointer_grid, dense=self._dense(ds) if self.owned_cells else None,
                           owned_cells=self.owned_cells, carry_dense=False)

    def _dense(self, split_ds):
        """Per-scene dense box targets of a pointer model (None for a text model)."""
        if self.pointer_grid is None:
            return None
        return SceneTargets(split_ds, functools.partial(dense_targets, grid=self.pointer_grid, owned=self.owned_cells,
                                                        held_weight=self.cfg.model.pointer.held_weight))

    # ---- evaluation --------------------------------------------------------------------------
    @torch.no_grad()
    def evaluate(self) -> dict[str, float]:
        """Validation loss (box prompts) and top-1 Acc@0.5 on single-target expressions."""
        model = self.accelerator.unwrap_model(self.model)
        was_training = model.training
        model.eval()
        device = self.accelerator.device
        losses, counts = [], []
        loader = DataLoader(self.val, batch_size=self.cfg.batch_size, collate_fn=self.collate)
        for batch in loader:
            batch = {k: v.to(device) for k, v in batch.items()}
            with self.accelerator.autocast():
                losses.append(float(model(**batch).lm_loss) * len(batch["labels"]))
            counts.append(len(batch["labels"]))
        single = [p for p in self.val.pairs if len(p.boxes) == 1]
        hits = 0
        if single:
            with self.accelerator.autocast():
                preds = model.predict(
                    [self.val.image(p.row) for p in single], [p.text for p in single], mode="box",
                    num_beams=self.cfg.eval.num_beams, max_new_tokens=self.cfg.eval.max_new_tokens,
                    batch_size=self.cfg.batch_size,
                )
            for pair, pred in zip(single, preds):
                if pred.boxes:
                    top = pred.boxes[int(np.argmax(pred.scores))]
                    iou = box_iou(torch.tensor([top]), torch.tensor([list(pair.boxes[0])]))[0, 0]
                    hits += int(iou >= 0.5)
        model.train(was_training)
        return {"val_loss": sum(losses) / max(1, sum(counts)), "val_acc50": hits / max(1, len(single))}

    # ---- logging ------------------------------------------------------------------------------
    def _log(self, metrics: dict[str, Any], step: int) -> None:
        acc = self.accelerator
        if acc.is_main_process:
            with open(self.out / METRICS_FILE, "a", encoding="utf-8") as fh:
                fh.write(json.dumps({"step": step, **metrics}) + "\n")
        if self.cfg.tracking.log_with:
            acc.log(metrics, step=step)

    def _truncate_metrics(self, step: int) -> None:
        """After a resume, drop metric lines written after the checkpoint (they are redone)."""
        path = self.out / METRICS_FILE
        if not self.accelerator.is_main_process or not path.is_file():
            return
        lines = [ln for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]
        # from step 0 nothing is kept: the lines of a run killed before its first checkpoint
        # (crop pretraining's at step 0 among them) are all written again
        kept = [ln for ln in lines if json.loads(ln).get("step", 0) <= step] if step > 0 else []
        path.write_text("".join(ln + "\n" for ln in kept), encoding="utf-8")

    def _pretrain_crops(self) -> dict[str, float]:
        """`crop_pretrain` before step 1 (`gcmp.train.crop_pretrain`), logged at step 0; every process
        then takes the main process's weights."""
        cfg, acc = self.cfg, self.accelerator
        summary = pretrain_crops(self.model_ref, self.train_ds, cfg.crop_pretrain, cfg.seed, acc.device,
                                 progress=acc.is_local_main_process)
        if acc.num_processes > 1:
            with torch.no_grad():
                for p in crop_parameters(self.model_ref):
                    p.copy_(broadcast(p.detach().clone(), from_process=0))
        self._log(summary, 0)
        return summary

    # ---- the loop -----------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        cfg, acc = self.cfg, self.accelerator
        step, epoch, micro = 0, 0, 0
        found = list_checkpoints(self.out) if self.resume else []
        if found:
            state = load_checkpoint(acc, found[-1][1])
            step, epoch, micro = state["step"], state["epoch"], state["micro"]
            acc.print(f"resumed from {found[-1][1]} at step {step}")
        elif self.resume:
            acc.print(f"no checkpoint in {self.out / 'checkpoints'}; starting from step 0")
        if acc.is_main_process:  # after the checkpoint loaded: a failed resume leaves the run as it was
            self.out.mkdir(parents=True, exist_ok=True)
            save_config(cfg, self.out / CONFIG_FILE)
        if self.resume:
            self._truncate_metrics(step)
        if cfg.tracking.log_with:
            acc.init_trackers(cfg.tracking.project, config=_flat(to_dict(cfg)),
                              init_kwargs={"wandb": {"dir": str(self.out)}})

        pretrained = {}
        if step == 0 and cfg.crop_pretrain.steps:
            pretrained = self._pretrain_crops()
        bs, ga = cfg.batch_size, self.ga
        pointer = cfg.model.pointer.enabled
        micro_per_epoch = self.steps_per_epoch * ga
        per_epoch = micro_per_epoch * bs * acc.num_processes
        bar = tqdm(total=self.total_steps, initial=step, desc="train", disable=not acc.is_local_main_process)
        window_loss = torch.zeros((), device=acc.device)
        window_aux = {k: torch.zeros((), device=acc.device) for k in LOSS_TERMS}
        window_micro, window_start, window_cpu = 0, time.perf_counter(), time.process_time()
        last: dict[str, Any] = {}
        # data, tokenizer, model, caches: before the first step (crop pretraining reported on its own)
        setup_s = time.perf_counter() - self.started - pretrained.get("crop_pretrain_s", 0.0)
        self.model.train()
        while step < self.total_steps:
            self.dataset.set_epoch(epoch)
            indices = epoch_indices(
                len(self.pairs), cfg.seed, epoch, per_epoch, acc.process_index, acc.num_processes, bs,
                rows=self.pairs.rows, pairs_per_image=cfg.data.pairs_per_image,
            )
            loader = DataLoader(
                self.dataset, batch_size=bs, sampler=indices[micro * bs:], collate_fn=self.collate,
                num_workers=cfg.data.num_workers, generator=torch.Generator().manual_seed(cfg.seed + epoch),
            )
            for batch in loader:
                batch = {k: v.to(acc.device) for k, v in batch.items()}
                sync = (micro + 1) % ga == 0
                with contextlib.nullcontext() if sync else acc.no_sync(self.model):
                    out = self.model(**batch)  # .loss: the objective; .lm_loss and LOSS_TERMS: its parts
                    for key in LOSS_TERMS:
                        if key in out:
                            window_aux[key] += out[key].detach().float()
                    acc.backward(out.loss / ga)
                window_loss += out.lm_loss.detach().float()
                window_micro += 1
                micro += 1
                if not sync:
                    continue
                if cfg.optim.max_grad_norm > 0:
                    acc.clip_grad_norm_(self.model.parameters(), cfg.optim.max_grad_norm)
                self.optimizer.step()
                self.scheduler.step()
                self.optimizer.zero_grad(set_to_none=True)
                step += 1
                bar.update(1)
                if step % cfg.tracking.log_every == 0 or step == self.total_steps:
                    mean_loss = acc.reduce(window_loss / window_micro, reduction="mean").item()
                    elapsed = time.perf_counter() - window_start
                    cpu = time.process_time() - window_cpu
                    samples = window_micro * bs * acc.num_processes
                    # per CPU-second of this process: comparable across runs on a shared machine
                    last = {"loss": mean_loss, "epoch": epoch, "samples_per_s": samples / max(elapsed, 1e-9),
                            "samples_per_cpu_s": window_micro * bs / max(cpu, 1e-9)}
                    last.update({f"lr_{g['name']}": g["lr"] for g in self.optimizer.param_groups})
                    refine = pointer and cfg.model.pointer.refine
                    crops = refine and cfg.model.pointer.crops
                    for key, enabled in zip(LOSS_TERMS, (cfg.model.aux.enabled, pointer, refine, crops)):
                        if enabled:
                            last[key] = acc.reduce(window_aux[key] / window_micro, reduction="mean").item()
                            window_aux[key].zero_()
                    self._log(last, step)
                    bar.set_postfix(loss=f"{mean_loss:.4f}")
                    window_loss.zero_()
                    window_micro, window_start, window_cpu = 0, time.perf_counter(), time.process_time()
                if self.val is not None and (
                    (cfg.eval.every and step % cfg.eval.every == 0) or step == self.total_steps
                ):
                    if acc.is_main_process:
                        metrics = self.evaluate()
                        last.update(metrics)
                        self._log(metrics, step)
                    acc.wait_for_everyone()
                if cfg.checkpoint_every and step % cfg.checkpoint_every == 0:
                    at_epoch_end = micro == micro_per_epoch
                    state = {"step": step, "epoch": epoch + 1 if at_epoch_end else epoch,
                             "micro": 0 if at_epoch_end else micro, "total_steps": self.total_steps}
                    save_checkpoint(acc, self.model, self.out, step, state, cfg.keep_checkpoints)
                if step >= self.total_steps:
                    break
            if micro >= micro_per_epoch:
                epoch, micro = epoch + 1, 0
        bar.close()

        final = self.out / "final"
        acc.wait_for_everyone()
        save_model(acc, self.model, final)
        if cfg.tracking.log_with:
            acc.end_training()
        return {"steps": step, "final_dir": str(final), "setup_s": setup_s, **pretrained, **last}


def train(cfg: TrainConfig, resume: bool = False, overwrite: bool = False) -> dict[str, Any]:
    """Train a GCMP as configured; returns a summary (steps, final_dir, last metrics). A fresh run
    needs an empty `output_dir` (`overwrite` empties it), a resume the run's own config
    (`gcmp.train.run_folder`)."""
    return Trainer(cfg, resume, overwrite).run()
