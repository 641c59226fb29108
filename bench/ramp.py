"""Benchmark: RAMP retrieval queries/s (TF-IDF, SBERT, full RAMP) and environment steps/s.

Retrieval runs on distinct instructions of the task suite (plain and enriched), so
the sentence encoder's cache does not help. The environment figure is physics steps
per second over whole oracle episodes (reset, settle, renders for the oracle's
picks, pick and place, checks), against the bare `mj_step` loop on the same models.

    python bench/ramp.py [--queries 200] [--episodes 30]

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--episodes", type=int, default=30)
    args = parser.parse_args()

    from ramp_lite.tasks import load_suite

    suite = load_suite()
    env = bench_env(suite, args.episodes)
    retrieval = bench_retrieval(suite, args.queries)
    print(f"retrieval queries/s: tfidf {retrieval['tfidf']:.0f} | sbert {retrieval['sbert']:.0f} "
          f"(tfidf/sbert {retrieval['tfidf'] / retrieval['sbert']:.1f}x) | full RAMP {retrieval['ramp_full']:.0f}")
    print(f"environment: {env['episode_steps_s']:.0f} steps/s in oracle episodes vs bare mj_step "
          f"{env['bare_steps_s']:.0f} steps/s ({env['episode_steps_s'] / env['bare_steps_s']:.2f}x); "
          f"{env['episodes_s']:.1f} episodes/s, {env['steps_per_episode']:.0f} steps/episode")
    print(json.dumps({"bench": "ramp", "retrieval_queries_s": retrieval,
                      "tfidf_over_sbert": retrieval["tfidf"] / retrieval["sbert"], "env": env,
                      "env_over_bare": env["episode_steps_s"] / env["bare_steps_s"]}))


if __name__ == "__main__":
    main()
