"""Dataset generation: plan splits, render scenes in worker processes, write chunks, finalize.

Scene i is a pure function of (config, i): its split comes from a seeded
permutation, its RNG from (seed, i). Work is cut into chunks of consecutive scene
indices; each finished chunk is one atomic file, so any worker count, a resumed run
and a merge of shards all produce the same bytes.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import sys
import threading
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np
from tqdm import tqdm

from gcmp.config import from_dict, to_dict
from gcmp.data_gen.config import SOURCES, SUITE_SPLITS, DataConfig
from gcmp.data_gen.writer import (
    DROP_COUNTS,
    SPLITS,
    WORK_DIR,
    chunk_path,
    finalize_dataset,
    finished_chunks,
    scene_row,
    write_chunk,
)
from gcmp.errors import ConfigError, GcmpError
from gcmp.io import atomic_path, atomic_write_json, atomic_write_text

MAX_SCENE_ATTEMPTS = 20
POOL_ATTEMPTS = 3  # pools started before a run whose workers keep dying gives up (the chunks written stay)


def _allocate(fractions: dict[str, float], names: Sequence[str], n: int, stream: Sequence[int]) -> list[str]:
    """`n` labels with exact counts per name (largest remainder), in an order seeded by `stream`."""
    names = [s for s in names if fractions.get(s, 0) > 0]
    total = sum(fractions[s] for s in names)
    raw = np.array([fractions[s] / total * n for s in names])
    counts = np.floor(raw).astype(int)
    # Every name with a share gets at least one item when there are enough items.
    if n >= len(names):
        counts = np.maximum(counts, 1)
    while counts.sum() > n:
        counts[int(np.argmax(counts))] -= 1
    order = np.argsort(-(raw - np.floor(raw)), kind="stable")
    k = 0
    while counts.sum() < n:
        counts[order[k % len(order)]] += 1
        k += 1
    labels = np.repeat(np.arange(len(names)), counts)
    perm = np.random.default_rng(list(stream)).permutation(n)
    return [names[labels[p]] for p in perm]


def source_plan(cfg: DataConfig) -> list[str]:
    """The scene source of every scene index (`cfg.sources`: exact shares, seeded order)."""
    return _allocate(cfg.sources, SOURCES, cfg.num_scenes, [cfg.seed, 0x50C])


def split_plan(cfg: DataConfig) -> list[str]:
    """The split of every scene index: per source, exact counts by largest remainder and an
    order by a seeded permutation (`splits.fractions` for random scenes, `ramp_suite.fractions`
    for the suite's)."""
    sources = source_plan(cfg)
    out = [""] * cfg.num_scenes
    for k, source in enumerate(SOURCES):
        index = [i for i, s in enumerate(sources) if s == source]
        if not index:
            continue
        # the random source keeps the stream it had before there were other sources
        fractions, names, stream = ((cfg.splits.fractions, SPLITS, [cfg.seed, 0x5EED]) if source == "random"
                                    else (cfg.ramp_suite.fractions, SUITE_SPLITS, [cfg.seed, 0x5EED, k]))
        for i, split in zip(index, _allocate(fractions, names, len(index), stream)):
            out[i] = split
    return out


def num_chunks(cfg: DataConfig) -> int:
    """How many chunks the scenes are cut into."""
    return -(-cfg.num_scenes // cfg.scenes_per_chunk)


def chunk_indices(cfg: DataConfig, chunk: int) -> range:
    """Scene indices of one chunk."""
    start = chunk * cfg.scenes_per_chunk
    return range(start, min(start + cfg.scenes_per_chunk, cfg.num_scenes))


@dataclass
class _SplitRules:
    pool: Any
    templates: list[str]
    unseen_combos: list[tuple[str, str]]  # (shape word, color) never named in this split


class SceneGenerator:
    """Renders scenes and writes their expressions; one per worker process (owns the sources' renderers)."""

    def __init__(self, cfg: DataConfig):
        from gcmp.data_gen.expressions import ExpressionEngine
        from gcmp.data_gen.sources import dataset_catalogue

        self.cfg = cfg
        self.catalogue = dataset_catalogue(cfg)
        self.engine = ExpressionEngine(cfg.expressions, templates_path=cfg.templates_file, catalogue=self.catalogue)
        self.rules = split_rules(cfg, self.catalogue, self.engine.template_ids())
        self.sources = source_plan(cfg)
        self.splits = split_plan(cfg)
        self._sources: dict[str, Any] = {}

    def source(self, name: str):
        """The scene source `name` (made on first use: each owns a GL context)."""
        if name not in self._sources:
            from gcmp.data_gen.sources import make_source

            self._sources[name] = make_source(name, self.cfg, self.catalogue)
        return self._sources[name]

    def close(self) -> None:
        """Release the sources' GL contexts."""
        for source in self._sources.values():
            source.close()
        self._sources.clear()

    def scene(self, index: int, balancer=None) -> dict[str, Any]:
        """The dataset row of scene `index`; `balancer` carries template/answer counts across a chunk."""
        from collections import Counter

        split = self.splits[index]
        rules = self.rules[split]
        source = self.source(self.sources[index])
        for attempt in range(MAX_SCENE_ATTEMPTS):
            rng = np.random.default_rng([self.cfg.seed, index, attempt])
            rendered = source.render(rng, rules)
            dropped: Counter = Counter()
            expressions = self.engine.generate(rendered.graph, rng, allowed_templates=rules.templates,
                                               balancer=balancer, unseen_combos=rules.unseen_combos, report=dropped)
            if expressions:
                break
        else:
            raise GcmpError(
                f"scene {index}: no referring expression could be made in {MAX_SCENE_ATTEMPTS} attempts; "
                "check scene.min_objects, render.min_visible_pixels and the expression config"
            )
        return scene_row(
            scene_id=f"{self.cfg.seed}-{index:06d}",
            scene_index=index,
            split=split,
            image=rendered.image,
            graph=rendered.graph,
            expressions=expressions,
            masks=rendered.masks if rendered.masks else None,
            meta={**rendered.graph.meta, **rendered.meta, "attempt": attempt,
                  **{key: dropped[key] for key in DROP_COUNTS}},
        )

    def chunk(self, chunk: int, on_scene: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
        """The rows of one chunk, in scene order (one balancer per chunk keeps rates and balance).

        `on_scene(n_expressions)` is called after each scene (progress).
        """
        from gcmp.data_gen.expressions import Balancer

        balancer = Balancer()
        rows = []
        for i in chunk_indices(self.cfg, chunk):
            rows.append(self.scene(i, balancer))
            if on_scene is not None:
                on_scene(len(rows[-1]["expressions"]))
        return rows


def split_rules(cfg: DataConfig, catalogue, template_ids: Sequence[str]) -> dict[str, _SplitRules]:
    """Asset pool and allowed templates of each split, from the held-out lists."""
    from gcmp.data_gen.scene import AssetPool

    held = cfg.splits
    for i, name in enumerate(held.heldout_objects):
        if name not in catalogue.assets:
            raise ConfigError(f"config key 'splits.heldout_objects[{i}]': unknown asset '{name}'")
    for i, (asset, color) in enumerate(held.heldout_combos):
        if asset not in catalogue.assets:
            raise ConfigError(f"config key 'splits.heldout_combos[{i}]': unknown asset '{asset}'")
        if color not in catalogue.assets[asset].colors:
            raise ConfigError(f"config key 'splits.heldout_combos[{i}]': asset '{asset}' never has color '{color}'")
    known = set(template_ids)
    for i, tid in enumerate(held.heldout_templates):
        if tid not in known:
            raise ConfigError(f"config key 'splits.heldout_templates[{i}]': unknown template '{tid}'")
    seen_assets = sorted(a for a in catalogue.assets if a not in set(held.heldout_objects))
    combos = [tuple(c) for c in held.heldout_combos]
    in_dist = [t for t in template_ids if t not in set(held.heldout_templates)]
    base = AssetPool(assets=seen_assets, forbidden=combos)
    unseen = [(catalogue.assets[a].shape, c) for a, c in combos]
    return {
        "train": _SplitRules(base, in_dist, unseen),
        "val": _SplitRules(base, in_dist, unseen),
        "test": _SplitRules(base, in_dist, unseen),
        "test_l2_combos": _SplitRules(AssetPool(assets=seen_assets, must_include=combos), in_dist, []),
        "test_l3_objects": _SplitRules(
            AssetPool(assets=sorted(catalogue.assets), forbidden=combos,
                      must_include=[(a, None) for a in held.heldout_objects]),
            in_dist, unseen,
        ),
        "test_l4_templates": _SplitRules(base, list(held.heldout_templates), unseen),
        "test_suite": _SplitRules(base, in_dist, unseen),  # the task suite's own scenes (ramp_suite)
    }


# --- worker processes -----------------------------------------------------------

_WORKER: SceneGenerator | None = None
_WORKER_OUT: Path | None = None
_WORKER_TICKS: Callable[[int], None] | None = None  # per-scene progress of this process


def _set_render_threads(threads: int | None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    if threads:
        # llvmpipe reads this when the GL context is created.
        os.environ["LP_NUM_THREADS"] = str(threads)


def _init_worker(cfg_dict: dict[str, Any], out_dir: str, render_threads: int | None,
                 ticks: Callable[[int], None] | None = None) -> None:
    global _WORKER, _WORKER_OUT, _WORKER_TICKS
    _set_render_threads(render_threads)
    _WORKER = SceneGenerator(from_dict(DataConfig, cfg_dict))
    _WORKER_OUT = Path(out_dir)
    _WORKER_TICKS = ticks


def _run_chunk(chunk: int) -> tuple[int, int, int]:
    assert _WORKER is not None and _WORKER_OUT is not None
    rows = _WORKER.chunk(chunk, on_scene=_WORKER_TICKS)
    write_chunk(rows, _WORKER_OUT, chunk)
    return chunk, len(rows), sum(len(r["expressions"]) for r in rows)


class _SceneBar:
    """The progress bar, advanced once per scene (from this process or from worker processes)."""

    def __init__(self, total: int, progress: bool):
        self.bar = tqdm(total=total, unit="scene", desc="generate", disable=not progress, dynamic_ncols=True)
        self.expressions = 0

    def tick(self, n_expressions: int) -> None:
        self.expressions += n_expressions
        self.bar.update(1)
        self.bar.set_postfix(expressions=self.expressions, refresh=False)

    @contextmanager
    def from_queue(self, queue) -> Iterator[None]:
        """Tick for every count a worker puts on `queue` while the body runs.

        A worker's put is in the pipe before its chunk's result, so every tick is read before
        the closing `None` that follows the last result.
        """
        def drain() -> None:
            for n in iter(queue.get, None):
                self.tick(n)

        thread = threading.Thread(target=drain, daemon=True)
        thread.start()
        try:
            yield
        finally:
            queue.put(None)
            thread.join()


def run_chunks(cfg: DataConfig, out_dir: Path, todo: Sequence[int], workers: int,
               render_threads: int | None, progress: bool) -> None:
    """Generate and write the chunk files `todo` into `out_dir/.work/` with `workers` processes."""
    bar = _SceneBar(sum(len(chunk_indices(cfg, c)) for c in todo), progress)
    try:
        if workers <= 1:
            _init_worker(to_dict(cfg), str(out_dir), render_threads, bar.tick if progress else None)
            try:
                for chunk in todo:
                    _run_chunk(chunk)
            finally:
                global _WORKER
                if _WORKER is not None:
                    _WORKER.close()
                    _WORKER = None
        else:
            left = list(todo)
            for attempt in range(1, POOL_ATTEMPTS + 1):
                try:
                    _run_pool(cfg, out_dir, left, workers, render_threads, bar if progress else None)
                    break
                except BrokenProcessPool:
                    # A worker died without a Python error (killed, or a crash in native code): its
                    # chunk is lost; every chunk it or the others wrote is kept.
                    done = finished_chunks(out_dir)
                    left = [c for c in left if c not in done]
                    if attempt == POOL_ATTEMPTS:
                        raise GcmpError(f"a worker process died {attempt} times while rendering scenes ({len(left)} "
                                        f"chunks not written); the {len(done)} chunks written are kept in "
                                        f"{out_dir / WORK_DIR}: run the same command with --resume") from None
                    tqdm.write(f"gcmp-data: a worker process died; starting new workers for the {len(left)} "
                               "chunks not yet written", file=sys.stderr)
    finally:
        bar.bar.close()


def _run_pool(cfg: DataConfig, out_dir: Path, chunks: Sequence[int], workers: int, render_threads: int | None,
              bar: "_SceneBar | None") -> None:
    """Write `chunks` with a pool of `workers` processes; BrokenProcessPool if one of them dies.

    A process pool, not `multiprocessing.Pool`, whose `imap` waits forever for the chunk of a
    worker that died. Fork would copy an EGL context into the children and deadlock: always spawn.
    Each pool gets its own progress queue (a worker may have died holding the old one's lock).
    """
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.SimpleQueue() if bar is not None else None
    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                               initargs=(to_dict(cfg), str(out_dir), render_threads, queue.put if queue else None))
    try:
        with bar.from_queue(queue) if bar is not None else nullcontext():
            for future in as_completed([pool.submit(_run_chunk, chunk) for chunk in chunks]):
                future.result()  # a worker's error is raised here
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)  # an error or an interrupt: do not render the rest
        raise
    pool.shutdown()


# --- the public entry points ------------------------------------------------------------


def _categories(cfg: DataConfig) -> list[tuple[str, str]]:
    from gcmp.data_gen.sources import dataset_catalogue

    catalogue = dataset_catalogue(cfg)
    return [(name, catalogue.assets[name].category) for name in sorted(catalogue.assets)]


def check_suite_source(cfg: DataConfig, catalogue) -> None:
    """Load the tasks file of the `ramp_suite` source; check the tasks the config names (and their
    weights) and that the suite's level-L3 objects are held out of the dataset's training splits."""
    from ramp_lite.scene_source import check_held_out, check_tasks, task_draws
    from ramp_lite.tasks import load_suite

    suite = load_suite(cfg.ramp_suite.tasks_file, catalogue=catalogue)
    task_draws(check_tasks(cfg.ramp_suite.tasks, suite), cfg.ramp_suite.task_weights)
    check_held_out(cfg, suite)


def _check_fresh_or_resumable(cfg: DataConfig, out_dir: Path, resume: bool) -> None:
    import yaml

    if resume:
        # An unfinished run keeps its config in .work/, a finished one beside the data.
        for saved in (out_dir / WORK_DIR / "config.yaml", out_dir / "config.yaml"):
            if saved.is_file():
                previous, current = yaml.safe_load(saved.read_text()), to_dict(cfg)
                try:  # keys added since that run take their defaults
                    previous = to_dict(from_dict(DataConfig, previous))
                except ConfigError:
                    pass  # not a config this version reads: compared as it is
                if previous != current:
                    diff = sorted(k for k in set(previous) | set(current) if previous.get(k) != current.get(k))
                    raise GcmpError(f"--resume: config differs from the run in {out_dir} (keys: {', '.join(diff)})")
                break
        return
    if out_dir.exists() and any(out_dir.iterdir()):
        raise GcmpError(f"output folder {out_dir} is not empty; use --resume to continue a run there, or another --out")


def generate(
    cfg: DataConfig,
    out_dir: str | Path,
    *,
    workers: int = 1,
    resume: bool = False,
    num_shards: int = 1,
    shard_index: int = 0,
    render_threads: int | None = None,
    progress: bool = True,
) -> dict[str, Any] | None:
    """Generate the dataset (or one shard of it) into `out_dir`.

    Returns the dataset statistics, or None for a shard (finish with `merge`).
    """
    if num_shards < 1:
        raise GcmpError(f"--num-shards must be >= 1, got {num_shards}")
    if not 0 <= shard_index < num_shards:
        raise GcmpError(f"--shard-index must be in [0, {num_shards - 1}], got {shard_index}")
    if workers < 1:
        raise GcmpError(f"--workers must be >= 1, got {workers}")
    out_dir = Path(out_dir)
    # Validate everything that can fail before anything is written.
    from gcmp.data_gen.expressions import ExpressionEngine
    from gcmp.data_gen.scene import check_scene_setup
    from gcmp.data_gen.sources import dataset_catalogue, own_assets, random_pool

    catalogue = dataset_catalogue(cfg)
    engine = ExpressionEngine(cfg.expressions, templates_path=cfg.templates_file, catalogue=catalogue)
    if cfg.weight("random") > 0:
        own = own_assets(cfg)
        for rules in split_rules(cfg, catalogue, engine.template_ids()).values():
            check_scene_setup(cfg.scene, catalogue, random_pool(rules.pool, own))
    if cfg.weight("ramp_suite") > 0:
        check_suite_source(cfg, catalogue)
    if out_dir.exists() and not out_dir.is_dir():
        raise GcmpError(f"--out {out_dir} is a file, not a folder")
    _check_fresh_or_resumable(cfg, out_dir, resume)
    if resume and (out_dir / "README.md").is_file() and not (out_dir / WORK_DIR).exists():
        return None if num_shards > 1 else {"already_complete": True}

    from gcmp.config import save_config

    created = not out_dir.exists()
    try:
        save_config(cfg, out_dir / WORK_DIR / "config.yaml")
    except OSError as exc:
        raise GcmpError(f"cannot write to the output folder {out_dir}: {exc.strerror or exc}") from None
    mine = [c for c in range(num_chunks(cfg)) if c % num_shards == shard_index]
    done = finished_chunks(out_dir)
    todo = [c for c in mine if c not in done]
    try:
        run_chunks(cfg, out_dir, todo, workers, render_threads, progress)
    except BaseException:
        if not finished_chunks(out_dir):  # nothing to resume: leave the folder as it was
            shutil.rmtree(out_dir / WORK_DIR, ignore_errors=True)
            if created and not any(out_dir.iterdir()):
                out_dir.rmdir()
        raise
    if num_shards > 1:
        atomic_write_json(out_dir / WORK_DIR / "part.json", {"num_shards": num_shards, "shard_index": shard_index})
        return None
    return _finalize(cfg, out_dir)


def _finalize(cfg: DataConfig, out_dir: Path) -> dict[str, Any]:
    import yaml

    done = finished_chunks(out_dir)
    missing = [c for c in range(num_chunks(cfg)) if c not in done]
    if missing:
        shown = ", ".join(str(c) for c in missing[:10]) + (" ..." if len(missing) > 10 else "")
        raise GcmpError(f"{out_dir}: {len(missing)} chunk(s) missing ({shown}); run the missing shards and merge")
    stats = finalize_dataset(
        out_dir,
        [done[c] for c in range(num_chunks(cfg))],
        config=to_dict(cfg),
        categories=_categories(cfg),
        rows_per_file=cfg.rows_per_file,
        preview_scenes=cfg.preview_scenes,
    )
    atomic_write_text(out_dir / "config.yaml", yaml.safe_dump(to_dict(cfg), sort_keys=False))
    shutil.rmtree(out_dir / WORK_DIR)
    return stats


def merge(parts: Iterable[str | Path], out_dir: str | Path) -> dict[str, Any]:
    """Join shard folders made with --num-shards/--shard-index into one finished dataset."""
    import yaml

    parts = [Path(p) for p in parts]
    out_dir = Path(out_dir)
    configs = []
    for part in parts:
        saved = part / WORK_DIR / "config.yaml"
        if not saved.is_file():
            raise GcmpError(f"{part} is not an unfinished shard folder (no {WORK_DIR}/config.yaml)")
        configs.append(yaml.safe_load(saved.read_text()))
    if any(c != configs[0] for c in configs[1:]):
        bad = next(p for p, c in zip(parts, configs) if c != configs[0])
        raise GcmpError(f"shard {bad} was generated with a different config than {parts[0]}")
    cfg = from_dict(DataConfig, configs[0])
    if out_dir.exists() and any(out_dir.iterdir()) and out_dir not in parts:
        raise GcmpError(f"output folder {out_dir} is not empty")
    for part in parts:
        for chunk, path in finished_chunks(part).items():
            target = chunk_path(out_dir, chunk)
            if target.resolve() != path.resolve() and not target.exists():
                with atomic_path(target) as tmp:
                    shutil.copyfile(path, tmp)
    from gcmp.config import save_config

    save_config(cfg, out_dir / WORK_DIR / "config.yaml")
    return _finalize(cfg, out_dir)
