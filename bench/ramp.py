"""Benchmark: RAMP retrieval queries/s (TF-IDF, SBERT, full RAMP), environment steps/s, and the
cost of running programs in a child process.

Retrieval runs on distinct instructions of the task suite (plain and enriched), so
the sentence encoder's cache does not help. The environment figure is physics steps
per second over whole oracle episodes (reset, settle, renders for the oracle's
picks, pick and place, checks), against the bare `mj_step` loop on the same models.
The executor figures compare `ramp_lite.sandbox.run_program` (the program in a child
process, API calls sent back over a socket) with `run_in_process` (the same checks in
this process: the executor before isolation), alternating, on planned programs of the
suite's episodes with the oracle perceptor, and on bare programs: one API call, and
200 API calls.

    python bench/ramp.py [--queries 200] [--episodes 30] [--executor-episodes 20]

Prints a table, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import time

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
    from ramp_lite.retriever import SentenceEncoder

    torch.set_num_threads(1)  # a tiny encoder: threads only compete for the cores

    texts = _instructions(suite, queries)
    rows = {}
    for name, cfg in (("tfidf", PlannerConfig(retriever="tfidf", rerank=False)),
                      ("sbert", PlannerConfig(retriever="sbert", rerank=False)),
                      ("ramp_full", PlannerConfig())):
        planner = Planner(cfg, encoder=SentenceEncoder())  # a fresh encoder: every query is new to it
        start = time.perf_counter()
        for text in texts:
            planner.retrieve(text)
        rows[name] = len(texts) / (time.perf_counter() - start)
    return rows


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
    args = parser.parse_args()

    from ramp_lite.tasks import load_suite

    suite = load_suite()
    env = bench_env(suite, args.episodes)
    retrieval = bench_retrieval(suite, args.queries)
    ex = bench_executor(suite, args.executor_episodes)
    print(f"retrieval queries/s: tfidf {retrieval['tfidf']:.0f} | sbert {retrieval['sbert']:.0f} "
          f"(tfidf/sbert {retrieval['tfidf'] / retrieval['sbert']:.1f}x) | full RAMP {retrieval['ramp_full']:.0f}")
    print(f"environment: {env['episode_steps_s']:.0f} steps/s in oracle episodes vs bare mj_step "
          f"{env['bare_steps_s']:.0f} steps/s ({env['episode_steps_s'] / env['bare_steps_s']:.2f}x); "
          f"{env['episodes_s']:.1f} episodes/s, {env['steps_per_episode']:.0f} steps/episode")
    print(f"executor: {ex['episodes_s']['isolated']:.2f} episodes/s with programs in a child process vs "
          f"{ex['episodes_s']['in_process']:.2f} in this process ({ex['isolated_over_in_process']:.2f}x; "
          f"successes {ex['success']['isolated']}/{ex['success']['in_process']} of {ex['episodes']}); "
          f"per program +{ex['program_overhead_ms']:.1f} ms, per API call +{ex['api_call_overhead_us']:.0f} us")
    print(json.dumps({"bench": "ramp", "retrieval_queries_s": retrieval,
                      "tfidf_over_sbert": retrieval["tfidf"] / retrieval["sbert"], "env": env,
                      "env_over_bare": env["episode_steps_s"] / env["bare_steps_s"], "executor": ex}))


if __name__ == "__main__":
    main()
