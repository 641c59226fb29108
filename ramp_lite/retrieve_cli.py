"""`ramp-lite tasks`, `ramp-lite retrieve` and `ramp-lite import-codebase`.

- `tasks [--json]`: the task suite.
- `retrieve INSTRUCTION [--json]`: the RAMP ranking of the codebase for one instruction.
- `retrieve --queries FILE.jsonl [--json]`: one result per line of `{"instruction": ...,
  "task": ...}` (task optional); when the lines name tasks, top-1 task accuracy (the
  best-ranked demonstration is of the task) and recall@k (one of the k demonstrations in the
  prompt is). With `--json`: one JSON line per query, then one line `{"summary": ...}`.
- `import-codebase FILE.json --out programs.yaml`: a RoboMP2 codebase translated to this
  API (`ramp_lite.robomp2`); entries it cannot translate are listed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gcmp.errors import GcmpError
from ramp_lite.cli import emit


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `tasks`, `retrieve` and `import-codebase` subcommands."""
    tasks = subparsers.add_parser("tasks", help="list the task suite (name, description, instruction templates)")
    tasks.add_argument("--tasks", default=None, help="task suite YAML (default: configs/ramp/tasks.yaml)")
    tasks.add_argument("--json", action="store_true", help="print JSON")
    tasks.set_defaults(func=run_tasks)

    retrieve = subparsers.add_parser("retrieve", help="rank the demonstrations RAMP retrieves for an instruction")
    retrieve.add_argument("instruction", nargs="?", default=None, help="the instruction (or --queries)")
    retrieve.add_argument("--queries", default=None,
                          help='JSON-lines file of {"instruction": ..., "task": ...} (task optional)')
    retrieve.add_argument("--retriever", choices=("tfidf", "bm25", "sbert"), default="tfidf",
                          help="coarse retriever (default tfidf)")
    retrieve.add_argument("--K", type=int, default=5, help="candidates of the coarse retriever (default 5)")
    retrieve.add_argument("--k", type=int, default=2, help="demonstrations put into the prompt (default 2)")
    retrieve.add_argument("--lam", type=float, default=0.25, help="weight of the coarse score (default 0.25)")
    retrieve.add_argument("--no-coarse", action="store_true", help="ablation w/o CR: rerank the whole codebase")
    retrieve.add_argument("--no-rewrite", action="store_true", help="ablation w/o IR: rerank with the raw instruction")
    retrieve.add_argument("--no-rerank", action="store_true", help="ablation w/o SR: keep the coarse order")
    retrieve.add_argument("--codebase", default=None,
                          help="programs YAML or RoboMP2 codebase JSON (default: the packaged codebase)")
    retrieve.add_argument("--json", action="store_true",
                          help="print JSON: a list of {id, task, instruction, score, ...} best first; with "
                               "--queries one line per query and a summary line")
    retrieve.set_defaults(func=run_retrieve)

    imp = subparsers.add_parser("import-codebase", help="translate a RoboMP2 codebase JSON into a programs YAML")
    imp.add_argument("codebase", help="RoboMP2 codebase JSON (a list of {instruction, template, annotation})")
    imp.add_argument("--out", required=True, help="programs YAML to write")
    imp.add_argument("--json", action="store_true", help="print the summary as JSON")
    imp.set_defaults(func=run_import)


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
        emit(json.dumps(rows, indent=2))
        return 0
    for row in rows:
        emit(f"{row['name']}: {row['description']}")
        for template in row["templates"]:
            emit(f"    {template}")
    return 0


def run_retrieve(args: argparse.Namespace) -> int:
    from ramp_lite.codebase import load_codebase
    from ramp_lite.instruction_sets import Labelled, read_queries
    from ramp_lite.planner import Planner, PlannerConfig

    if (args.instruction is None) == (args.queries is None):
        raise GcmpError("retrieve: give an instruction or --queries FILE.jsonl (one of the two)")
    if args.instruction is not None and not args.instruction.strip():
        raise GcmpError("retrieve: the instruction is empty")
    queries = read_queries(args.queries) if args.queries else [Labelled(args.instruction, None)]
    config = PlannerConfig(retriever=args.retriever, K=args.K, k=args.k, lam=args.lam, coarse=not args.no_coarse,
                           rewrite=not args.no_rewrite, rerank=not args.no_rerank)
    codebase = load_codebase(args.codebase)
    if args.retriever == "sbert" or not args.no_rerank:
        from ramp_lite.commands import one_torch_thread

        one_torch_thread()
    planner = Planner(config, codebase=codebase)
    results = [_ranking(planner, q) for q in queries]
    if args.queries is None:
        _print_one({**results[0], "unsupported": len(codebase.unsupported)}, args.json)
        return 0
    summary = _summary(results, config.k)
    if args.json:
        for result in results:
            emit(json.dumps(result))
        emit(json.dumps({"summary": summary}))
        return 0
    for result in results:
        top = result["ranked"][0]
        mark = {True: "ok  ", False: "MISS", None: "    "}[result.get("top1")]
        emit(f"{mark} {top['task']:<26s} {result['instruction']}")
    if summary["top1_accuracy"] is not None:
        emit(f"{summary['labelled']} labelled queries: top-1 task accuracy {100 * summary['top1_accuracy']:.1f}%, "
             f"recall@{config.k} {100 * summary['recall_at_k']:.1f}%")
    return 0


def _ranking(planner, query) -> dict:
    retrieval = planner.retrieve(query.instruction)
    chosen = {p.id for p in retrieval.demonstrations}
    rows = []
    for r in retrieval.ranked:
        program = planner.codebase[r.index]
        rows.append({"id": program.id, "task": program.task, "instruction": program.instruction,
                     "score": round(r.score, 6), "coarse": None if r.cr is None else round(r.cr, 6),
                     "fine": None if r.fr is None else round(r.fr, 6), "chosen": program.id in chosen})
    out = {"instruction": query.instruction, "rewritten": retrieval.rewritten, "ranked": rows}
    if query.task is not None:
        out.update(task=query.task, top1=retrieval.top1(query.task), recall=retrieval.recall(query.task))
    return out


def _summary(results: list[dict], k: int) -> dict:
    labelled = [r for r in results if "task" in r]
    tops = [r["top1"] for r in labelled if r["top1"] is not None]
    return {"queries": len(results), "labelled": len(labelled), "k": k,
            "top1_accuracy": sum(tops) / len(tops) if tops and len(tops) == len(labelled) else None,
            "recall_at_k": sum(r["recall"] for r in labelled) / len(labelled) if labelled else None}


def _print_one(result: dict, as_json: bool) -> None:
    if as_json:
        emit(json.dumps(result["ranked"], indent=2))
        return
    if result["rewritten"] is not None:
        emit(f"rewritten: {result['rewritten']}")
    if result.get("unsupported"):
        emit(f"({result['unsupported']} entries of the codebase use calls this API lacks and are not ranked; "
             "ramp-lite import-codebase lists them)")
    for rank, row in enumerate(result["ranked"], 1):
        mark = "*" if row["chosen"] else " "
        emit(f"{mark}{rank:2d}  {row['score']:.3f}  {row['task']:<26s} {row['id']:<36s} {row['instruction']}")
    emit("(* = in the prompt, most relevant last)")


def run_import(args: argparse.Namespace) -> int:
    from ramp_lite.robomp2 import import_codebase

    imported = import_codebase(args.codebase)
    imported.write(args.out)
    summary = imported.summary()
    if args.json:
        emit(json.dumps({**summary, "out": str(args.out)}))
        return 0
    emit(f"{summary['programs']} of {summary['entries']} entries translated; wrote {args.out}")
    for entry in summary["unsupported"]:
        emit(f"  unsupported: {entry['instruction']!r}: {entry['reason']}")
    return 0
