"""Labelled instructions to measure retrieval on: the suite's wordings and VIMA-Bench's.

`labelled_instructions(suite, episodes)` fills every instruction template of every task of the
suite file (the plain phrasing and each enriched paraphrase) and each of VIMA-Bench's wordings
of the task (`ramp_lite/data/vima_prompts.yaml`) with the slot values of the task's first
`episodes` episodes. A task's new templates in the suite file are measured as soon as they are
there. `read_queries` reads a JSON-lines file of `{"instruction": ..., "task": ...}` (`task`
optional), the input of `ramp-lite retrieve --queries`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import yaml

from gcmp.errors import GcmpError

SETS = ("plain", "enriched", "vima")


@dataclass(frozen=True)
class Labelled:
    """One instruction with the task it asks for and the wording it comes from."""

    instruction: str
    task: str | None
    wording: str | None = None  # plain, enriched or vima (None: read from a file)

    def to_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if v is not None}


@lru_cache(maxsize=1)
def vima_templates() -> dict[str, tuple[str, ...]]:
    """Task -> VIMA-Bench's wordings of it, with the suite's slot names."""
    data = yaml.safe_load(resources.files("ramp_lite.data").joinpath("vima_prompts.yaml").read_text()) or {}
    return {str(task): tuple(str(t) for t in templates) for task, templates in data.items()}


def labelled_instructions(suite, episodes: int, seed: int = 0, sets=SETS) -> list[Labelled]:
    """The suite's and VIMA-Bench's wordings of each task filled with its first `episodes` episodes
    (from `seed`), each distinct instruction of a task once."""
    unknown = [s for s in sets if s not in SETS]
    if unknown:
        raise GcmpError(f"unknown instruction set '{unknown[0]}' (choose from {', '.join(SETS)})")
    out: list[Labelled] = []
    for name in suite.names:
        spec = suite.task(name)
        wordings = [("plain", t.plain) for t in spec.templates]
        wordings += [("enriched", e) for t in spec.templates for e in t.enriched]
        wordings += [("vima", v) for v in vima_templates().get(name, ())]
        seen: set[str] = set()
        for k in range(episodes):
            slots = suite.episode(name, seed + k).slots
            for wording, template in wordings:
                if wording not in sets:
                    continue
                try:
                    text = template.format(**slots)
                except KeyError as exc:
                    raise GcmpError(f"task '{name}': the wording '{template}' has slot {exc}, "
                                    f"which its episodes do not fill ({', '.join(sorted(slots))})") from None
                if text not in seen:
                    seen.add(text)
                    out.append(Labelled(text, name, wording))
    return out


def read_queries(path: str | Path) -> list[Labelled]:
    """Instructions of a JSON-lines file: one `{"instruction": str, "task": str (optional)}` per line."""
    path = Path(path)
    if not path.is_file():
        raise GcmpError(f"queries file not found: {path}")
    out = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise GcmpError(f"{path}:{n}: not valid JSON ({exc.msg})") from None
        if not isinstance(row, dict) or not isinstance(row.get("instruction"), str) or not row["instruction"].strip():
            raise GcmpError(f"{path}:{n}: expected an object with a non-empty string 'instruction'")
        task = row.get("task")
        if task is not None and not isinstance(task, str):
            raise GcmpError(f"{path}:{n}: 'task' must be a string")
        out.append(Labelled(row["instruction"], task))
    if not out:
        raise GcmpError(f"{path}: no queries")
    return out
