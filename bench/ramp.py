"""Benchmark: RAMP retrieval quality and speed, `ramp-lite retrieve` start-up, environment steps/s,
and the cost of running programs in a child process.

- Retrieval quality: top-1 task accuracy and recall@k of full RAMP with each coarse retriever
  (TF-IDF, BM25, SBERT) on the suite's instructions: every plain and enriched template and
  VIMA-Bench's wording of each task (`ramp_lite.instruction_sets`), filled with the first
  `--label-episodes` episodes of each task. Templates added to the suite file are measured too.
- Retrieval speed: queries/s on distinct instructions (the sentence encoder's cache does not help).
- Start-up: wall and CPU seconds of `python -m ramp_lite.cli retrieve INSTRUCTION --no-rerank`
  (TF-IDF) in a fresh process, against a bare `python -c pass` in the same run.
- Environment: physics steps per second over whole oracle episodes (reset, settle, renders for
  the oracle's picks, pick and place, checks), against the bare `mj_step` loop on the same models.
- Executor: `ramp_lite.sandbox.run_program` (the program in a child process, API calls sent back
  over a socket) against `run_in_process` (the same checks in this process: the executor before
  isolation), alternating, on planned programs of the suite's episodes with the oracle perceptor,
  and on bare programs: one API call, and 200 API calls.

    python bench/ramp.py [--queries 200] [--episodes 30] [--label-episodes 5] [--startups 3]
                         [--executor-episodes 20]

Prints a table, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402


def _instructions(suite, n: int) -> list[str]:
    out: dict[str, None] = {}
    seed = 0
    while len(out) < n and seed < 50 * n:
        for name in suite.names:
            episode = suite.episode(name, seed)
            out.setdefault(episode.plain)
            out.setdefault(episode.enriched)
        seed += 1
    return list(out)[:n]


def bench_retrieval(suite, queries: int) -> dict:
    import torch

    from ramp_lite.planner import Planner, PlannerConfig
    from ramp_lite.retriever import load_encoder

    torch.set_num_threads(1)  # a tiny encoder: threads only compete for the cores

    texts = _instructions(suite, queries)
    encoder = load_encoder()
    rows = {}
    for name, cfg in (("tfidf", PlannerConfig(retriever="tfidf", rerank=False)),
                      ("sbert", PlannerConfig(retriever="sbert", rerank=False)),
                      ("ramp_full", PlannerConfig())):
        planner = Planner(cfg, encoder=encoder)
        encoder.clear_cache()  # every query is new to it
        start = time.perf_counter()
        for text in texts:
            planner.retrieve(text)
        rows[name] = len(texts) / (time.perf_counter() - start)
    return rows


def bench_quality(suite, label_episodes: int) -> dict:
    import torch

    from ramp_lite.instruction_sets import labelled_instructions
    from ramp_lite.planner import Planner, PlannerConfig, retrieval_scores

    torch.set_num_threads(1)
    labelled = labelled_instructions(suite, label_episodes)
    out = {"instructions": {w: sum(x.wording == w for x in labelled) for w in ("plain", "enriched", "vima")}}
    for name in ("tfidf", "bm25", "sbert"):
        planner = Planner(PlannerConfig(retriever=name))
        out[name] = {"all": retrieval_scores(planner, [(x.instruction, x.task) for x in labelled]).to_dict()}
        for wording in ("plain", "enriched", "vima"):
            part = [(x.instruction, x.task) for x in labelled if x.wording == wording]
            out[name][wording] = retrieval_scores(planner, part).top1
    return out


def _timed(argv: list[str]) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of a child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, cwd=Path(__file__).resolve().parents[1])
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def bench_startup(runs: int) -> dict:
    """Best of `runs` (alternating with the bare interpreter, so both see the same machine)."""
    retrieve = [sys.executable, "-m", "ramp_lite.cli", "retrieve", "put the red block into the green bowl", "--no-rerank"]
    bare = [sys.executable, "-c", "pass"]
    walls, cpus, bare_walls = [], [], []
    for _ in range(runs):
        bare_walls.append(_timed(bare)[0])
        wall, cpu = _timed(retrieve)
        walls.append(wall)
        cpus.append(cpu)
    return {"retrieve_wall_s": min(walls), "retrieve_cpu_s": min(cpus), "bare_python_wall_s": min(bare_walls)}


def bench_env(suite, episodes: int) -> dict:
    from ramp_lite.env import TabletopEnv

    steps = bare_steps = 0
    seconds = bare_seconds = 0.0
    with TabletopEnv(suite.config.env, suite.catalogue) as env:
        for k in range(episodes):
            episode = suite.episode(suite.names[k % len(suite.names)], k)
            start = time.perf_counter()
            suite.run_oracle(env, episode)
            seconds += time.perf_counter() - start
            steps += env.steps
            n = max(env.steps, 1)
            start = time.perf_counter()
            for _ in range(n):
                mujoco.mj_step(env.model, env.data)
            bare_seconds += time.perf_counter() - start
            bare_steps += n
    return {"episode_steps_s": steps / seconds, "bare_steps_s": bare_steps / bare_seconds,
            "episodes_s": episodes / seconds, "steps_per_episode": steps / episodes}


def bench_executor(suite, episodes: int) -> dict:
    import ramp_lite.executor as executor
    from ramp_lite.api import Point
    from ramp_lite.env import TabletopEnv
    from ramp_lite.generators import TemplateGenerator
    from ramp_lite.perceptors import OraclePerceptor
    from ramp_lite.planner import Planner, PlannerConfig
    from ramp_lite.sandbox import run_in_process, run_program

    planner = Planner(PlannerConfig(rerank=False), generator=TemplateGenerator())
    work = []
    for k in range(episodes):
        episode = suite.episode(suite.names[k % len(suite.names)], k // len(suite.names))
        work.append((episode, planner.plan(episode.plain).code))
    run_program("x = 1", {})  # the server process starts once per process: not part of a program's cost
    runners = {"isolated": run_program, "in_process": run_in_process}
    seconds = dict.fromkeys(runners, 0.0)
    ok = dict.fromkeys(runners, 0)
    calls = 0
    with TabletopEnv(suite.config.env, suite.catalogue) as env:
        for episode, code in work:
            for name, runner in runners.items():  # alternating: the machine's load hits both alike
                executor.run_program = runner
                start = time.perf_counter()
                result = executor.execute(suite, env, OraclePerceptor(), episode, code)
                seconds[name] += time.perf_counter() - start
                ok[name] += result.success
            calls += result.api_calls
    executor.run_program = run_program
    api = {"locate": lambda query: Point(1.0, 2.0)}
    bare = {}
    for label, source, repeat in (("one_call", "p = locate('x')", 50),
                                  ("200_calls", "for i in range(200):\n    p = locate('x')", 10)):
        for name, runner in runners.items():
            start = time.perf_counter()
            for _ in range(repeat):
                runner(source, api)
            bare[f"{label}_{name}_ms"] = 1000 * (time.perf_counter() - start) / repeat
    per_call_us = 1000 * ((bare["200_calls_isolated_ms"] - bare["one_call_isolated_ms"])
                          - (bare["200_calls_in_process_ms"] - bare["one_call_in_process_ms"])) / 199
    return {"episodes": episodes, "api_calls": calls, "success": ok,
            "episodes_s": {name: episodes / s for name, s in seconds.items()},
            "isolated_over_in_process": seconds["in_process"] / seconds["isolated"],
            "program_overhead_ms": bare["one_call_isolated_ms"] - bare["one_call_in_process_ms"],
            "api_call_overhead_us": per_call_us, **bare}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--executor-episodes", type=int, default=20)
    parser.add_argument("--label-episodes", type=int, default=5)
    parser.add_argument("--startups", type=int, default=3)
    args = parser.parse_args()

    from ramp_lite.tasks import load_suite

    suite = load_suite()
    startup = bench_startup(args.startups)
    quality = bench_quality(suite, args.label_episodes)
    env = bench_env(suite, args.episodes)
    retrieval = bench_retrieval(suite, args.queries)
    ex = bench_executor(suite, args.executor_episodes)
    counts = quality["instructions"]
    print(f"retrieval top-1 task accuracy on {sum(counts.values())} instructions ({counts['plain']} plain, "
          f"{counts['enriched']} enriched, {counts['vima']} VIMA-worded), full RAMP:")
    for name in ("tfidf", "bm25", "sbert"):
        q = quality[name]
        print(f"  {name:5s} {100 * q['all']['top1_accuracy']:.1f}% (plain {100 * q['plain']:.1f}, enriched "
              f"{100 * q['enriched']:.1f}, vima {100 * q['vima']:.1f}); recall@{q['all']['k']} "
              f"{100 * q['all']['recall_at_k']:.1f}%")
    print(f"ramp-lite retrieve start-up (TF-IDF, no reranker): {startup['retrieve_wall_s']:.2f} s wall, "
          f"{startup['retrieve_cpu_s']:.2f} s CPU; bare python {startup['bare_python_wall_s']:.2f} s "
          f"({startup['retrieve_wall_s'] / startup['bare_python_wall_s']:.1f}x)")
    print(f"retrieval queries/s: tfidf {retrieval['tfidf']:.0f} | sbert {retrieval['sbert']:.0f} "
          f"(tfidf/sbert {retrieval['tfidf'] / retrieval['sbert']:.1f}x) | full RAMP {retrieval['ramp_full']:.0f}")
    print(f"environment: {env['episode_steps_s']:.0f} steps/s in oracle episodes vs bare mj_step "
          f"{env['bare_steps_s']:.0f} steps/s ({env['episode_steps_s'] / env['bare_steps_s']:.2f}x); "
          f"{env['episodes_s']:.1f} episodes/s, {env['steps_per_episode']:.0f} steps/episode")
    print(json.dumps({"bench": "ramp", "retrieval_quality": quality, "startup": startup,
                      "retrieval_queries_s": retrieval,
                      "tfidf_over_sbert": retrieval["tfidf"] / retrieval["sbert"], "env": env,
                      "env_over_bare": env["episode_steps_s"] / env["bare_steps_s"], "executor": ex}))


if __name__ == "__main__":
    main()
