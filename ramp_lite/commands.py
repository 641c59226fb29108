"""`ramp-lite exec`, `ramp-lite run` and `ramp-lite ablate`: programs in the environment.

- `exec --program FILE --task TASK --seed S [--perceptor oracle]` runs one program in
  one episode and prints JSON with `success` and `error`. Exit code: 0 when the episode
  succeeds, 1 when it fails (the program was rejected, raised or did not solve the task),
  2 on bad input (a missing file, an unknown task).
- `run --tasks YAML --perceptor P --generator G --episodes N [--replan N] [--level L1|..|all]
  --out DIR` plays the suite at each asked level and writes `results.json` and `results.md`;
  `--replan N` gives the planner up to N more attempts after a program raised or an action
  failed (0: the paper's planner).
- `ablate --out DIR` plays the paper's planner ablations and writes `ablation.json`
  and `ablation.md`.
- `perceive --perceptor P --episodes N --out DIR` scores the perceptor alone on the
  queries of the planned programs (top-1 box vs the oracle on the first frame) and writes
  `perception.json` and `perception.md` (`ramp_lite.perception_check`).
- `compare A B [--names NAME_A,NAME_B] [--out DIR]` pairs two `run` results on the same
  episodes: episodes only one run won, the exact sign test of those, success per task, why
  each discordant episode was lost (`ramp_lite.compare`); prints `comparison.md`, and with
  `--out` writes it and `comparison.json` there.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gcmp.errors import GcmpError
from ramp_lite.cli import emit

EXIT_EPISODE_FAILED = 1


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `exec`, `run`, `ablate`, `perceive` and `compare` subcommands."""
    ex = subparsers.add_parser("exec", help="run one program in one episode, print JSON with success and error")
    ex.add_argument("--program", required=True, help="Python file with the program")
    ex.add_argument("--task", required=True, help="task of the suite")
    ex.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    _common(ex, many=False)
    ex.add_argument("--variant", choices=("plain", "enriched"), default="plain",
                    help="instruction variant recorded with the result (default plain)")
    ex.set_defaults(func=run_exec)

    run = subparsers.add_parser("run", help="play the task suite; write results.json and results.md")
    _common(run)
    _planner_args(run)
    run.add_argument("--episodes", type=int, default=10, help="episodes (seeds) per task and variant (default 10)")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--replan", type=int, default=0,
                     help="attempts after a program raised or an action failed (default 0: the paper's planner)")
    run.add_argument("--policy", choices=("planner", "oracle"), default="planner",
                     help="planner (default) or the tasks' oracle policies (ground-truth actions, proves solvability)")
    run.add_argument("--level", default="all",
                     help="levels to play, comma separated: L1 (placement), L2 (combinations), L3 (novel objects), "
                          "L4 (novel tasks), or all (default)")
    run.set_defaults(func=run_run)

    ab = subparsers.add_parser("ablate", help="the paper's planner ablations; write ablation.json and ablation.md")
    _common(ab)
    ab.add_argument("--episodes", type=int, default=5, help="episodes (seeds) per task and variant (default 5)")
    ab.add_argument("--out", required=True, help="output folder")
    ab.set_defaults(func=run_ablate)

    pe = subparsers.add_parser("perceive", help="score the perceptor alone on the planned programs' queries; "
                                                "write perception.json and perception.md")
    _common(pe)
    _planner_args(pe)
    pe.add_argument("--episodes", type=int, default=5, help="episodes (seeds) per task (default 5)")
    pe.add_argument("--out", required=True, help="output folder")
    pe.set_defaults(func=run_perceive)

    co = subparsers.add_parser("compare", help="pair two `run` results on the same episodes: who won which, "
                                               "sign test, why the loser lost")
    co.add_argument("a", help="results.json of `ramp-lite run`, or its --out folder (A)")
    co.add_argument("b", help="the same for the run to compare with (B)")
    co.add_argument("--names", default=None, help="NAME_A,NAME_B (default: the runs' perceptors)")
    co.add_argument("--out", default=None, help="folder for comparison.json and comparison.md (default: print only)")
    co.set_defaults(func=run_compare)


def _common(p: argparse.ArgumentParser, many: bool = True) -> None:
    p.add_argument("--tasks", default=None, help="task suite YAML (default: configs/ramp/tasks.yaml)")
    p.add_argument("--perceptor", default="oracle", help="oracle, name-only, name-only:DATA (knowing only the words of DATA's training objects) or gcmp:CKPT (default oracle)")
    p.add_argument("--snap", type=int, default=None,
                   help="with gcmp:CKPT, how far (image px) locate moves a point that shows only table onto the "
                        "nearest body (default 8; 0: the model's point as it is)")
    if not many:
        return
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default 0)")
    p.add_argument("--variants", default="plain,enriched", help="instruction variants, comma separated")
    p.add_argument("--only", default=None, help="comma-separated task names (default: the whole suite)")


def _planner_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--generator", default="template", help="template, openai or hf:PATH (default template)")
    p.add_argument("--retriever", choices=("tfidf", "bm25", "sbert"), default="tfidf")
    p.add_argument("--K", type=int, default=5, help="candidates of the coarse retriever (default 5)")
    p.add_argument("--k", type=int, default=2, help="demonstrations in the prompt (default 2)")
    p.add_argument("--lam", type=float, default=0.25, help="weight of the coarse score (default 0.25)")


def one_torch_thread() -> None:
    """The planner's sentence encoder is tiny: on a busy machine one thread is ~30x faster than
    several competing for the cores (measured 14 ms vs 490 ms per query on 2 shared cores)."""
    import torch

    torch.set_num_threads(1)


def _load_suite(args: argparse.Namespace):
    from ramp_lite.tasks import load_suite

    if getattr(args, "snap", None) is not None and args.snap < 0:  # checked before any model is loaded
        raise GcmpError(f"--snap must be at least 0, got {args.snap}")
    if args.tasks is not None and not Path(args.tasks).is_file():
        raise GcmpError(f"task suite not found: {args.tasks}")
    return load_suite(args.tasks)


def _env(suite):
    from ramp_lite.env import TabletopEnv

    return TabletopEnv(suite.config.env, suite.catalogue)


def _perceptor(args: argparse.Namespace, suite):
    from ramp_lite.perceptors import SNAP_PX, make_perceptor

    return make_perceptor(args.perceptor, suite.catalogue, SNAP_PX if args.snap is None else args.snap)


def _setup(args: argparse.Namespace):
    """The suite (checked first: a bad task file fails before any model is loaded), the environment
    and the perceptor."""
    suite = _load_suite(args)
    perceptor = _perceptor(args, suite)
    return suite, _env(suite), perceptor


def _levels(suite, value: str) -> list[str]:
    from ramp_lite.runner import suite_levels

    return suite_levels(suite, None if value.strip() == "all" else _split(value))


def _split(value: str | None) -> list[str] | None:
    return None if value is None else [v.strip() for v in value.split(",") if v.strip()]


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def run_exec(args: argparse.Namespace) -> int:
    from ramp_lite.executor import execute

    path = Path(args.program)
    if not path.is_file():
        raise GcmpError(f"program file not found: {path}")
    suite, env, perceptor = _setup(args)
    with env:
        episode = suite.episode(args.task, args.seed)
        result = execute(suite, env, perceptor, episode, path.read_text(encoding="utf-8"), args.variant)
    emit(json.dumps({"success": result.success, "error": result.error, "reason": result.reason,
                     "task": result.task, "seed": result.seed, "instruction": result.instruction,
                     "api_calls": result.api_calls, "steps": result.steps, "api_failures": result.api_failures}))
    return 0 if result.success else EXIT_EPISODE_FAILED


def run_run(args: argparse.Namespace) -> int:
    from gcmp.config import to_dict
    from ramp_lite.generators import make_generator
    from ramp_lite.planner import PlannerConfig
    from ramp_lite.runner import EpisodeRunner, level_planners, run_oracle_policies, run_suite, write_results

    if args.episodes < 1:
        raise GcmpError("--episodes must be at least 1")
    if args.replan < 0:
        raise GcmpError("--replan must be at least 0")
    suite = _load_suite(args)  # a bad task file fails here, before any model is loaded
    levels = _levels(suite, args.level)
    if args.policy == "oracle":
        env = _env(suite)
        with env:
            played = run_oracle_policies(suite, env, args.episodes, args.seed, _split(args.only), progress=_progress,
                                         levels=levels)
        meta = {"tasks": args.tasks, "policy": "oracle", "perceptor": "oracle", "generator": "oracle policy",
                "episodes": args.episodes, "seed": args.seed, "levels": levels, "suite": to_dict(suite.config)}
        summary = write_results(args.out, played, meta, "ramp-lite run: oracle policies")
        emit(f"oracle policies: average success {100 * summary['plain']['average']:.1f}%")
        return 0
    one_torch_thread()
    config = PlannerConfig(retriever=args.retriever, K=args.K, k=args.k, lam=args.lam)
    planners = level_planners(suite, levels, config, make_generator(args.generator))
    perceptor = _perceptor(args, suite)
    env = _env(suite)
    with env:
        runner = EpisodeRunner(suite, env, perceptor)
        played = run_suite(runner, planners, args.episodes, args.seed, _split(args.variants), _split(args.only),
                           progress=_progress, replan=args.replan, levels=levels)
    meta = {"tasks": args.tasks, "perceptor": args.perceptor, "snap": getattr(perceptor, "snap", None),
            "generator": args.generator, "episodes": args.episodes,
            "seed": args.seed, "replan": args.replan, "levels": levels, "planner": to_dict(config),
            "suite": to_dict(suite.config)}
    title = f"ramp-lite run: perceptor {args.perceptor}, generator {args.generator}, re-planning {args.replan}"
    summary = write_results(args.out, played, meta, title)
    for variant, s in summary.items():
        cells = ", ".join(f"{lv} {100 * v['average']:.1f}%" for lv, v in s["levels"].items())
        emit(f"{variant}: {cells}; average over levels {100 * s['level_average']:.1f}%, retrieval top-1 "
             f"{100 * s['retrieval_top1']:.1f}%, recall@{config.k} {100 * s['retrieval_recall']:.1f}%")
    emit(f"wrote {Path(args.out) / 'results.json'} and results.md")
    return 0


def run_ablate(args: argparse.Namespace) -> int:
    from gcmp.config import to_dict
    from ramp_lite.runner import EpisodeRunner, ablate, write_ablation

    if args.episodes < 1:
        raise GcmpError("--episodes must be at least 1")
    one_torch_thread()
    variants = _split(args.variants)
    suite, env, perceptor = _setup(args)
    with env:
        runner = EpisodeRunner(suite, env, perceptor)
        rows = ablate(runner, args.episodes, seed=args.seed, variants=variants, tasks=_split(args.only),
                      progress=_progress)
    meta = {"tasks": args.tasks, "perceptor": args.perceptor, "snap": getattr(perceptor, "snap", None),
            "generator": "template", "episodes": args.episodes, "seed": args.seed, "suite": to_dict(suite.config)}
    write_ablation(args.out, rows, variants, meta, f"ramp-lite ablations: perceptor {args.perceptor}")
    emit(f"wrote {Path(args.out) / 'ablation.json'} and ablation.md ({runner.executed} programs executed)")
    return 0


def run_perceive(args: argparse.Namespace) -> int:
    from gcmp.config import to_dict
    from ramp_lite.generators import make_generator
    from ramp_lite.perception_check import check_perception, write_perception
    from ramp_lite.planner import Planner, PlannerConfig

    if args.episodes < 1:
        raise GcmpError("--episodes must be at least 1")
    one_torch_thread()
    suite, env, perceptor = _setup(args)
    config = PlannerConfig(retriever=args.retriever, K=args.K, k=args.k, lam=args.lam)
    planner = Planner(config, generator=make_generator(args.generator))
    with env:
        report = check_perception(suite, env, planner, perceptor, args.episodes, args.seed, _split(args.variants),
                                  _split(args.only), progress=_progress)
    meta = {"tasks": args.tasks, "perceptor": args.perceptor, "snap": getattr(perceptor, "snap", None),
            "generator": args.generator, "episodes": args.episodes, "seed": args.seed, "planner": to_dict(config),
            "suite": to_dict(suite.config)}
    write_perception(args.out, report, meta)
    total = report["all"]
    rate = "-" if total["hit_rate"] is None else f"{100 * total['hit_rate']:.1f}%"
    emit(f"{report['perceptor']}: {total['hits']}/{total['answerable']} queries answered right ({rate}); "
         f"wrote {Path(args.out) / 'perception.json'} and perception.md")
    return 0


def run_compare(args: argparse.Namespace) -> int:
    from ramp_lite.compare import compare_runs, comparison_markdown, load_run, run_name, write_comparison

    a, b = load_run(args.a), load_run(args.b)
    names = _split(args.names)
    if names is not None and len(names) != 2:
        raise GcmpError(f"--names takes two names, NAME_A,NAME_B; got {args.names!r}")
    if names is None:
        names = [run_name(a, args.a), run_name(b, args.b)]
        if names[0] == names[1]:  # two runs of one perceptor (two checkpoints by one name, two planners)
            names = [str(args.a), str(args.b)]
    report = compare_runs(a, b, (names[0], names[1]))
    if args.out is not None:
        write_comparison(args.out, report, {"a": str(args.a), "b": str(args.b)})
    emit(comparison_markdown(report).rstrip("\n"))
    return 0
