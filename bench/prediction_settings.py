"""Prediction-time model settings of a trained checkpoint, measured in the planner: `ramp-lite
perceive` and `ramp-lite run` with the checkpoint as trained (the baseline, in the same run) and
with settings of its model config changed, nothing retrained.

    python bench/prediction_settings.py CKPT --set pointer.crop_fact_match=true [--set KEY=VALUE ...]
        [--episodes 2] [--only TASK,TASK] [--variants plain] --out DIR

Keys are those of the checkpoint's model config (`model.` in front is allowed: `model.pointer.crop_nms=0.4`),
values YAML. The settings that make sense here change no weights: `pointer.crop_nms`, `crop_group`,
`crop_proposals`, `set_more`, `refine_passes`, `crop_fact_match`, `class_boost` (a setting the weights
do not fit fails to load, with the loader's error, before anything runs). The settings row gets a copy of the
checkpoint under DIR/settings/checkpoint with its config.json changed (`gcmp.model.settings`, what the
quick start's `predict_overrides` write); both rows run both commands (outputs under DIR/baseline and
DIR/settings).
Prints a table of suite queries hit, run-time calls whose top box is right and task success
(mean over tasks), the episodes only one row won and their sign test (`ramp-lite compare`: both
rows play the same episodes), the ratios settings / baseline, then one JSON line. An unknown key
or a value of the wrong type is a one-line error (exit 2) before anything runs.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _pct(value) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def _ramp(args: list[str]) -> None:
    proc = subprocess.run([sys.executable, "-m", "ramp_lite.cli", *args], cwd=REPO, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"prediction_settings: `ramp-lite {' '.join(args)}` failed:\n{proc.stderr[-2000:]}")


def measure(checkpoint: Path, out: Path, episodes: int, only: str | None, variants: str) -> dict:
    """Suite queries hit (`ramp-lite perceive`), run-time calls and task success (`ramp-lite run`)."""
    common = ["--perceptor", f"gcmp:{checkpoint}", "--episodes", str(episodes), "--variants", variants] \
        + (["--only", only] if only else [])
    _ramp(["perceive", *common, "--out", str(out / "perceive")])
    _ramp(["run", *common, "--out", str(out / "run")])
    seen = json.loads((out / "perceive" / "perception.json").read_text())["all"]
    summary = json.loads((out / "run" / "results.json").read_text())["summary"]
    rows = {"queries": seen["answerable"], "hits": seen["hits"], "variants": {}}
    for variant in variants.split(","):
        s = summary[variant]
        rows["variants"][variant] = {"success": s["average"], "calls_top": s["queries"]["top_hit"],
                                     "calls_whole": s["queries"]["complete"], "calls": s["queries"]["answerable"],
                                     "tasks": {t: r["success"] for t, r in s["tasks"].items()}}
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--set", dest="settings", action="append", required=True, metavar="KEY=VALUE")
    parser.add_argument("--episodes", type=int, default=2, help="episodes (seeds) per task and level (default 2)")
    parser.add_argument("--only", default=None, help="comma-separated task names (default: the whole suite)")
    parser.add_argument("--variants", default="plain", help="instruction variants (default plain)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    from gcmp.errors import GcmpError
    from gcmp.model import GCMP
    from gcmp.model.settings import copy_with_settings

    args.out.mkdir(parents=True, exist_ok=True)
    copy = args.out / "settings" / "checkpoint"
    try:  # a bad key, a value of the wrong type or weights that do not fit: before the baseline's episodes
        copy_with_settings(args.checkpoint, copy, args.settings)
        GCMP.from_pretrained(copy)
    except (GcmpError, RuntimeError) as exc:
        print(f"prediction_settings: {exc}", file=sys.stderr)
        shutil.rmtree(copy, ignore_errors=True)  # earlier results under --out stay
        for folder in (copy.parent, args.out):
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()
        return 2
    rows = {"baseline": measure(args.checkpoint.resolve(), args.out / "baseline", args.episodes, args.only,
                                args.variants),
            "settings": measure(copy.resolve(), args.out / "settings", args.episodes, args.only, args.variants)}
    print(f"`python bench/prediction_settings.py {args.checkpoint} "
          + " ".join(f"--set {s}" for s in args.settings) + f"` ({args.episodes} episodes per task and level)\n")
    print("| row | suite queries hit | variant | run-time calls top / whole % | task success % |")
    print("|---|---:|---|---:|---:|")
    for name, r in rows.items():
        for variant, v in r["variants"].items():
            print(f"| {name} | {r['hits']}/{r['queries']} | {variant} | {_pct(v['calls_top'])} / "
                  f"{_pct(v['calls_whole'])} (n={v['calls']}) | {_pct(v['success'])} |")
    base, new = rows["baseline"], rows["settings"]
    ratios = {"hits": new["hits"] / base["hits"] if base["hits"] else None}
    for variant in new["variants"]:
        b, n = base["variants"][variant], new["variants"][variant]
        ratios[f"success_{variant}"] = n["success"] / b["success"] if b["success"] else None
        moved = {t: (b["tasks"].get(t), s) for t, s in n["tasks"].items() if s != b["tasks"].get(t)}
        print(f"\n{variant}: tasks that moved (baseline -> settings): "
              + (", ".join(f"{t} {_pct(x)} -> {_pct(y)}" for t, (x, y) in sorted(moved.items())) or "none"))
    from ramp_lite.compare import compare_runs, load_run, paired_counts

    paired = paired_counts(compare_runs(load_run(args.out / "settings" / "run"),
                                        load_run(args.out / "baseline" / "run"), ("settings", "baseline")))
    for variant, c in paired.items():
        print(f"{variant}, paired on the same episodes (`ramp-lite compare`): only settings won "
              f"{c['only settings']}, only baseline {c['only baseline']} of {c['episodes']} "
              f"(sign test p = {c['p_value']:.3f})")
    print("\nratios settings / baseline: " + ", ".join(f"{k} {v:.3f}" if v is not None else f"{k} -"
                                                        for k, v in ratios.items()))
    print(json.dumps({"checkpoint": str(args.checkpoint), "settings": args.settings, "episodes": args.episodes,
                      "only": args.only, "rows": rows, "ratios": ratios,
                      "paired": paired}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
