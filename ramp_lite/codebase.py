"""The codebase of demonstration programs (data in `ramp_lite/data/programs.yaml`).

A `Program` has instruction templates with `{slot}` fields, example slot values, an
annotation and code with `${slot}` placeholders. `Program.instruction` and
`Program.example_code` are the demonstration as shown to a planner; `match` and
`instantiate` are what the offline template generator uses to turn an instruction
into runnable code.
"""

from __future__ import annotations

import itertools
import re
import string
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Callable

import yaml

from gcmp.errors import GcmpError

DEFAULT_PATH = "programs.yaml"
# A free-text slot: a short lowercase phrase. Quotes, backslashes and brackets are
# excluded so a slot value can never break out of the string literal it is put in.
TEXT_SLOT = r"[a-z0-9][a-z0-9 '\-]*?"
_SLOT_RE = re.compile(r"\{(\w+)\}")


def normalize(text: str) -> str:
    """Lowercase, single spaces, no trailing punctuation: the form templates are matched in."""
    text = re.sub(r"\s+", " ", text.strip().lower())
    return text.rstrip(" .!?;")


@dataclass(frozen=True)
class Program:
    """One demonstration program of the codebase."""

    id: str
    task: str
    templates: tuple[str, ...]
    example: dict[str, str]
    annotation: str
    code: str
    slot_patterns: dict[str, str] = field(default_factory=dict)
    slot_words: dict[str, tuple[str, ...]] = field(default_factory=dict)
    distractor: bool = False

    @property
    def instruction(self) -> str:
        """The canonical instruction with the example's slot values."""
        return self.templates[0].format(**self.example)

    @property
    def example_code(self) -> str:
        """The code with the example's slot values, as shown in prompts."""
        return self.instantiate(self.example)

    @property
    def phrasings(self) -> list[str]:
        """Every template with generic words in its slots ("put the object into the container");
        a slot with several generic words (relations, directions) gives one phrasing per word."""
        names = list(self.example)
        choices = [self.slot_words.get(name, ("object",)) for name in names]
        out: list[str] = []
        for template in self.templates:
            used = set(_SLOT_RE.findall(template))
            for values in itertools.product(*[c if n in used else c[:1] for n, c in zip(names, choices)]):
                text = template.format(**dict(zip(names, values)))
                if text not in out:
                    out.append(text)
        return out

    @property
    def document(self) -> str:
        """The text retrievers index: the generic phrasings. Example values are left out on
        purpose: they are arbitrary ("red block") and would match queries by accident."""
        return ". ".join(self.phrasings)

    def match(self, instruction: str, canonicalize: Callable[[str], str] | None = None) -> dict[str, str] | None:
        """Slot values when `instruction` fits one of the templates, else None.

        `canonicalize` (e.g. the rule rewriter) is applied to the instruction and to
        each template before matching, so paraphrases meet their template.
        """
        canon = canonicalize or normalize
        text = canon(instruction)
        kinds = tuple(sorted(self.slot_patterns.items()))
        for template in self.templates:
            found = _compile(canon(template), kinds).fullmatch(text)
            if found:
                return {k: v.strip() for k, v in found.groupdict().items()}
        return None

    def instantiate(self, slots: dict[str, str]) -> str:
        """The code with `slots` filled in; every slot of the code must be given."""
        try:
            return string.Template(self.code).substitute(slots)
        except KeyError as exc:
            raise GcmpError(f"program '{self.id}': no value for slot {exc}") from None


@lru_cache(maxsize=None)
def _compile(template: str, slot_patterns: tuple[tuple[str, str], ...]) -> re.Pattern[str]:
    kinds = dict(slot_patterns)
    parts, seen, last = [], set(), 0
    for m in _SLOT_RE.finditer(template):
        parts.append(re.escape(template[last:m.start()]))
        name = m.group(1)
        if name in seen:  # a repeated slot must repeat the same words
            parts.append(f"(?P={name})")
        else:
            parts.append(f"(?P<{name}>{kinds.get(name, TEXT_SLOT)})")
            seen.add(name)
        last = m.end()
    parts.append(re.escape(template[last:]))
    return re.compile("".join(parts))


class Codebase:
    """All programs, in file order."""

    def __init__(self, programs: list[Program]):
        ids = [p.id for p in programs]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise GcmpError(f"codebase: duplicate program ids {duplicates}")
        self.programs = list(programs)

    def __len__(self) -> int:
        return len(self.programs)

    def __getitem__(self, index: int) -> Program:
        return self.programs[index]

    def by_id(self, program_id: str) -> Program:
        """The program with this id."""
        for program in self.programs:
            if program.id == program_id:
                return program
        raise GcmpError(f"codebase: no program '{program_id}'")

    @property
    def documents(self) -> list[str]:
        """The indexed text of every program, in order."""
        return [p.document for p in self.programs]

    @property
    def tasks(self) -> list[str]:
        """The suite's task names that have demonstrations (distractor domains excluded)."""
        return sorted({p.task for p in self.programs if not p.distractor})


def load_codebase(path: str | Path | None = None) -> Codebase:
    """Read a codebase YAML file (default: the packaged `ramp_lite/data/programs.yaml`)."""
    if path is None:
        text = resources.files("ramp_lite.data").joinpath(DEFAULT_PATH).read_text()
        where = f"ramp_lite/data/{DEFAULT_PATH}"
    else:
        path = Path(path)
        if not path.is_file():
            raise GcmpError(f"codebase file not found: {path}")
        text, where = path.read_text(), str(path)
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise GcmpError(f"{where}: not valid YAML ({exc})") from None
    kinds = data.get("slot_kinds", {})
    words = {str(k): tuple(str(x) for x in (v if isinstance(v, list) else [v]))
             for k, v in data.get("slot_words", {}).items()}
    programs = []
    for i, entry in enumerate(data.get("programs", [])):
        programs.append(_program(entry, kinds, words, f"{where}: programs[{i}]"))
    if not programs:
        raise GcmpError(f"{where}: no programs")
    return Codebase(programs)


def _program(entry: dict, kinds: dict[str, str], words: dict[str, tuple[str, ...]], where: str) -> Program:
    required = ("id", "task", "templates", "example", "annotation", "code")
    missing = [k for k in required if k not in entry]
    if missing:
        raise GcmpError(f"{where}: missing {missing}")
    unknown = set(entry) - set(required) - {"slots", "distractor"}
    if unknown:
        raise GcmpError(f"{where}: unknown keys {sorted(unknown)}")
    slot_kinds = entry.get("slots", {})
    for slot, kind in slot_kinds.items():
        if kind not in kinds:
            raise GcmpError(f"{where} ({entry['id']}): slot '{slot}' has unknown kind '{kind}'")
    templates = tuple(entry["templates"])
    example = {k: str(v) for k, v in entry["example"].items()}
    for template in templates:
        names = set(_SLOT_RE.findall(template))
        if names - set(example):
            raise GcmpError(f"{where} ({entry['id']}): template '{template}' has slots {sorted(names - set(example))} "
                            "with no example value")
    program = Program(
        id=str(entry["id"]), task=str(entry["task"]), templates=templates, example=example,
        annotation=str(entry["annotation"]).strip(), code=str(entry["code"]),
        slot_patterns={slot: kinds[kind] for slot, kind in slot_kinds.items()},
        slot_words=words,
        distractor=bool(entry.get("distractor", False)),
    )
    program.instantiate(example)  # fails early when a code slot has no example value
    return program
