"""`ramp-lite tasks` and `ramp-lite retrieve`: the task suite and the RAMP ranking."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gcmp.errors import GcmpError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `tasks` and `retrieve` subcommands."""
    tasks = subparsers.add_parser("tasks", help="list the task suite (name, description, instruction templates)")
    tasks.add_argument("--tasks", default=None, help="task suite YAML (default: configs/ramp/tasks.yaml)")
    tasks.add_argument("--json", action="store_true", help="print JSON")
    tasks.set_defaults(func=run_tasks)

    retrieve = subparsers.add_parser("retrieve", help="rank the demonstrations RAMP retrieves for an instruction")
    retrieve.add_argument("instruction")
    retrieve.add_argument("--retriever", choices=("tfidf", "bm25", "sbert"), default="tfidf",
                          help="coarse retriever (default tfidf)")
    retrieve.add_argument("--K", type=int, default=5, help="candidates of the coarse retriever (default 5)")
    retrieve.add_argument("--k", type=int, default=2, help="demonstrations put into the prompt (default 2)")
    retrieve.add_argument("--lam", type=float, default=0.25, help="weight of the coarse score (default 0.25)")
    retrieve.add_argument("--no-coarse", action="store_true", help="ablation w/o CR: rerank the whole codebase")
    retrieve.add_argument("--no-rewrite", action="store_true", help="ablation w/o IR: rerank with the raw instruction")
    retrieve.add_argument("--no-rerank", action="store_true", help="ablation w/o SR: keep the coarse order")
    retrieve.add_argument("--codebase", default=None, help="programs YAML (default: the packaged codebase)")
    retrieve.add_argument("--json", action="store_true",
                          help="print a JSON list of {id, task, instruction, score, ...}, best first")
    retrieve.set_defaults(func=run_retrieve)


def run_tasks(args: argparse.Namespace) -> int:
    from gcmp.config import load_config
    from ramp_lite.tasks import DEFAULT_SUITE, SuiteConfig

    path = Path(args.tasks) if args.tasks else DEFAULT_SUITE
    if not path.is_file():
        raise GcmpError(f"task suite not found: {path}")
    suite = load_config(SuiteConfig, path)
    rows = [{"name": name, "description": spec.description,
             "templates": [t.plain for t in spec.templates],
             "enriched": [e for t in spec.templates for e in t.enriched]}
            for name, spec in suite.tasks.items()]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for row in rows:
        print(f"{row['name']}: {row['description']}")
        for template in row["templates"]:
            print(f"    {template}")
    return 0


def run_retrieve(args: argparse.Namespace) -> int:
    from ramp_lite.codebase import load_codebase
    from ramp_lite.planner import Planner, PlannerConfig

    config = PlannerConfig(retriever=args.retriever, K=args.K, k=args.k, lam=args.lam, coarse=not args.no_coarse,
                           rewrite=not args.no_rewrite, rerank=not args.no_rerank)
    planner = Planner(config, codebase=load_codebase(args.codebase))
    retrieval = planner.retrieve(args.instruction)
    chosen = {p.id for p in retrieval.demonstrations}
    rows = []
    for r in retrieval.ranked:
        program = planner.codebase[r.index]
        rows.append({"id": program.id, "task": program.task, "instruction": program.instruction,
                     "score": round(r.score, 6), "coarse": None if r.cr is None else round(r.cr, 6),
                     "fine": None if r.fr is None else round(r.fr, 6), "chosen": program.id in chosen})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    if retrieval.rewritten is not None:
        print(f"rewritten: {retrieval.rewritten}")
    for rank, row in enumerate(rows, 1):
        mark = "*" if row["chosen"] else " "
        print(f"{mark}{rank:2d}  {row['score']:.3f}  {row['task']:<26s} {row['id']:<36s} {row['instruction']}")
    print("(* = in the prompt, most relevant last)")
    return 0
