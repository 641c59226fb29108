"""Benchmark: data generation scenes/s against a bare MuJoCo render loop measured in the same run.

The bare loop is the floor of what any generator can do: one model with 8 primitives
on a textured table, one reused renderer, objects re-posed each scene, RGB +
segmentation, at the same image size and render quality as the pipeline (shadow map,
MSAA). The pipeline (`gcmp.data_gen.generate`) does everything for real: sample,
build, settle, render, label, write expressions (each read back through the parser)
and chunk files.

Mesa's llvmpipe renders on several threads (LP_NUM_THREADS), so each configuration
is measured as (processes, render threads per process). `--baseline DIR` also runs the
pipeline of another checkout (e.g. `git worktree add /tmp/base main`) in the same run,
and `--rounds N` measures everything N times in rotating order (medians reported), which
is what makes a ratio readable on a shared machine.

    python bench/data_gen.py [--scenes 120] [--size 224] [--config 2x1] [--baseline DIR] [--rounds 3]

Prints a table with ratios against the best bare-loop figure, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path

BARE_XML = """
<mujoco>
  <visual><quality shadowsize="{shadow}"/><global offwidth="{size}" offheight="{size}"/></visual>
  <asset>
    <texture name="wood" type="2d" builtin="checker" rgb1=".55 .4 .25" rgb2=".45 .32 .2" width="256" height="256"/>
    <material name="table" texture="wood" texrepeat="4 4"/>
  </asset>
  <worldbody>
    <light pos="0.3 -0.3 1.5" dir="-0.2 0.2 -1" castshadow="true" diffuse=".8 .8 .8"/>
    <geom name="table" type="box" size=".5 .5 .02" pos="0 0 -.02" material="table"/>
    {bodies}
    <camera name="cam" pos="0 -0.75 0.65" xyaxes="1 0 0 0 0.65 0.76" fovy="45"/>
  </worldbody>
</mujoco>
"""
PRIMITIVES = ["box", "cylinder", "sphere", "capsule", "box", "ellipsoid", "cylinder", "sphere"]


def _bare_worker(args):
    size, threads, scenes, seed = args
    os.environ["MUJOCO_GL"] = os.environ.get("MUJOCO_GL", "egl")
    os.environ["LP_NUM_THREADS"] = str(threads)
    import mujoco
    import numpy as np

    bodies = "\n".join(
        f'<body name="o{i}" pos="0 0 0.03"><freejoint/>'
        f'<geom type="{g}" size=".03 .03 .03" rgba="{(i * 37 % 10) / 10} {(i * 53 % 10) / 10} .5 1"/></body>'
        for i, g in enumerate(PRIMITIVES)
    )
    model = mujoco.MjModel.from_xml_string(BARE_XML.format(shadow=2048, size=size, bodies=bodies))
    model.vis.quality.offsamples = 4
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, size, size)
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    for _ in range(scenes):
        for i in range(len(PRIMITIVES)):
            adr = model.jnt_qposadr[i]
            data.qpos[adr:adr + 3] = [*rng.uniform(-0.3, 0.3, 2), 0.03]
        mujoco.mj_forward(model, data)
        renderer.disable_segmentation_rendering()
        renderer.update_scene(data, "cam")
        renderer.render()
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, "cam")
        renderer.render()
    elapsed = time.perf_counter() - start
    renderer.close()
    return scenes, elapsed


def bare_loop(processes: int, threads: int, scenes: int, size: int) -> float:
    """Scenes/s of the bare loop with `processes` processes of `threads` render threads each."""
    per = max(1, scenes // processes)
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(processes) as pool:
        pool.map(_bare_worker, [(size, threads, 2, 99)] * processes)  # warm-up: imports, contexts
        start = time.perf_counter()
        results = pool.map(_bare_worker, [(size, threads, per, i) for i in range(processes)])
        wall = time.perf_counter() - start
    return sum(n for n, _ in results) / wall


def pipeline(workers: int, threads: int, scenes: int, size: int) -> tuple[float, float]:
    """(scenes/s, expressions/s) of the full generator writing chunk files, in steady state.

    Two runs, a short one (one chunk per worker) and a long one, pay the same start-up
    (spawning workers, imports, GL contexts); the rate is their difference in scenes over
    their difference in time, comparable to the bare loop's warmed-up figure.
    """
    from gcmp.config import load_config
    from gcmp.data_gen.config import DataConfig
    from gcmp.data_gen.generate import run_chunks, chunk_indices, num_chunks
    from gcmp.data_gen.writer import read_chunk, finished_chunks

    per_chunk = max(1, scenes // (4 * workers))
    config = Path(__file__).resolve().parents[1] / "configs" / "data" / "default.yaml"
    cfg = load_config(DataConfig, config, [f"num_scenes={scenes + per_chunk * workers}",
                                           f"scenes_per_chunk={per_chunk}", f"render.width={size}",
                                           f"render.height={size}"])
    runs = []
    for chunks in (list(range(workers)), list(range(num_chunks(cfg)))):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            run_chunks(cfg, Path(tmp), chunks, workers, threads, progress=False)
            seconds = time.perf_counter() - start
            done = finished_chunks(tmp)
            exprs = sum(len(e) for c in chunks for e in read_chunk(done[c], ["expressions"]).column("expressions").to_pylist())
        runs.append((sum(len(chunk_indices(cfg, c)) for c in chunks), exprs, seconds))
    (n0, e0, t0), (n1, e1, t1) = runs
    return (n1 - n0) / (t1 - t0), (e1 - e0) / (t1 - t0)


def pipeline_in_child(workers: int, threads: int, scenes: int, size: int, tree: str | None = None) -> tuple[float, float]:
    """`pipeline` in a fresh interpreter, so LP_NUM_THREADS applies to its GL context.

    `tree`: another checkout whose own bench script and gcmp package run instead.
    """
    import subprocess

    script, env = __file__, None
    if tree is not None:
        script, env = str(Path(tree) / "bench" / "data_gen.py"), {**os.environ, "PYTHONPATH": str(Path(tree))}
    out = subprocess.run([sys.executable, script, "--child", str(workers), str(threads), str(scenes), str(size)],
                         check=True, capture_output=True, text=True, env=env).stdout
    sps, eps = json.loads(out.strip().splitlines()[-1])
    return sps, eps


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=120, help="scenes per measurement")
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--config", action="append", default=None, metavar="PxT",
                        help="processes x render threads to measure (repeatable; default: a few that fit the cores)")
    parser.add_argument("--baseline", default=None, metavar="DIR", help="another checkout, measured in the same run")
    parser.add_argument("--rounds", type=int, default=1, help="measurements of each figure, in rotating order")
    parser.add_argument("--child", nargs=4, type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        workers, threads, scenes, size = args.child
        os.environ["LP_NUM_THREADS"] = str(threads)
        print(json.dumps(pipeline(workers, threads, scenes, size)))
        return 0
    import statistics

    cores = os.cpu_count() or 1
    if args.config:
        configs = [tuple(int(v) for v in c.lower().split("x")) for c in args.config]
    else:
        configs = sorted({(1, cores), (1, 1), (2, 1), (2, max(1, cores // 2))})
    kinds = ["bare", "pipeline"] + (["baseline"] if args.baseline else [])
    rows = []
    for procs, threads in configs:
        runs: dict[str, list[tuple[float, float]]] = {k: [] for k in kinds}
        for r in range(args.rounds):
            for kind in kinds[r % len(kinds):] + kinds[:r % len(kinds)]:
                if kind == "bare":
                    runs[kind].append((bare_loop(procs, threads, args.scenes, args.size), 0.0))
                else:
                    tree = args.baseline if kind == "baseline" else None
                    runs[kind].append(pipeline_in_child(procs, threads, args.scenes, args.size, tree))
        med = {k: (statistics.median(v[0] for v in runs[k]), statistics.median(v[1] for v in runs[k])) for k in kinds}
        row = {"processes": procs, "render_threads": threads, "bare_scenes_s": med["bare"][0],
               "pipeline_scenes_s": med["pipeline"][0], "pipeline_expressions_s": med["pipeline"][1],
               "runs": {k: [v[0] for v in runs[k]] for k in kinds}}
        line = (f"processes {procs} threads {threads}: bare {row['bare_scenes_s']:6.1f} scenes/s | pipeline "
                f"{row['pipeline_scenes_s']:6.1f} scenes/s ({row['pipeline_expressions_s']:6.1f} expressions/s), "
                f"ratio {row['pipeline_scenes_s'] / row['bare_scenes_s']:.2f}")
        if args.baseline:
            row["baseline_scenes_s"] = med["baseline"][0]
            line += (f" | baseline {row['baseline_scenes_s']:6.1f} scenes/s, ratio {row['baseline_scenes_s'] / row['bare_scenes_s']:.2f};"
                     f" pipeline / baseline {row['pipeline_scenes_s'] / row['baseline_scenes_s']:.2f}")
        rows.append(row)
        print(line, flush=True)
    best_bare = max(r["bare_scenes_s"] for r in rows)
    best_pipe = max(rows, key=lambda r: r["pipeline_scenes_s"])
    ratio = best_pipe["pipeline_scenes_s"] / best_bare
    print(f"best pipeline {best_pipe['pipeline_scenes_s']:.1f} scenes/s "
          f"({best_pipe['processes']} proc x {best_pipe['render_threads']} threads) = {ratio:.2f} x best bare loop "
          f"{best_bare:.1f} scenes/s (target >= 0.90)")
    result = {"bench": "data_gen", "size": args.size, "rounds": args.rounds, "rows": rows, "best_bare_scenes_s": best_bare,
              "best_pipeline_scenes_s": best_pipe["pipeline_scenes_s"], "ratio_to_bare": ratio}
    if args.baseline:
        best_base = max(r["baseline_scenes_s"] for r in rows)
        result.update(best_baseline_scenes_s=best_base, baseline_ratio_to_bare=best_base / best_bare,
                      pipeline_over_baseline=best_pipe["pipeline_scenes_s"] / best_base)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
