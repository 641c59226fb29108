"""The codebase of demonstration programs (data in `ramp_lite/data/programs.yaml`).

A `Program` has instruction templates with `{slot}` fields, a kind for each slot
(`ramp_lite.grammar.KINDS`, default `object`), an example fill, an annotation and code with
`${slot}` placeholders. `Program.instruction` and `Program.example_code` are the demonstration
as shown to a planner. `Program.index_texts` is what retrievers index: every template filled
with the codebase's shared `fills` (real instructions whose object words every demonstration of
the suite shares, so that the wording tells demonstrations apart, not an accidental object name
of one example), and the annotation. `Program.fill` is what the offline template
generator uses: it reads an instruction against the templates with the slot grammar and gives
the values for the code, or raises `NoFit` with the reason.

A file ending in `.json` is read as a RoboMP2 codebase (`ramp_lite.robomp2`).
"""

from __future__ import annotations

import string
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Callable

import yaml

from gcmp.errors import GcmpError
from ramp_lite.grammar import ARTICLES, DEFAULT_KIND, KINDS, MAY_BE_EMPTY, PATTERNS, SlotGrammar, SlotRefused

DEFAULT_PATH = "programs.yaml"
MAX_PARSES = 64  # skeleton readings of one instruction looked at per template
_FORMATTER = string.Formatter()


class NoFit(GcmpError):
    """An instruction that a demonstration cannot be filled from faithfully; the message says why."""


def slot_names(template: str) -> list[str]:
    """The `{slot}` names of a template, in order, each once."""
    return list(dict.fromkeys(f for _, f, _, _ in _FORMATTER.parse(template) if f))


@dataclass(frozen=True)
class _Token:
    kind: str  # "word", "article" (an optional article before a slot) or "slot"
    text: str


def _tokens(template: str) -> list[_Token]:
    words = template.split()
    out = []
    for i, w in enumerate(words):
        if w.startswith("{") and w.endswith("}"):
            out.append(_Token("slot", w[1:-1]))
        elif w in ARTICLES and i + 1 < len(words) and words[i + 1].startswith("{"):
            out.append(_Token("article", w))  # VIMA-Bench drops articles: "put red block into green bowl"
        else:
            out.append(_Token("word", w))
    return out


def _parses(tokens: list[_Token], words: list[str], out: list[dict[str, str]],
            refuse: Callable[[str, str], str | None] = lambda slot, value: None if value else "is empty",
            refusals: list[str] | None = None) -> None:
    """Every way the template's words and slots cover the instruction's words (up to MAX_PARSES).

    A slot ends where the template's next word is found, and `refuse(slot, value)` (the reason,
    or None) drops a value while the walk goes (the cheap kinds: see `Program.fill`), so that
    long pictures in adjacent slots do not use up the parses; its reasons go to `refusals`."""
    bound: dict[str, list[str]] = {}

    def walk(t: int, w: int) -> None:
        if len(out) >= MAX_PARSES:
            return
        if t == len(tokens):
            if w == len(words):
                out.append({k: " ".join(v) for k, v in bound.items()})
            return
        tok = tokens[t]
        if tok.kind == "word":
            if w < len(words) and words[w] == tok.text:
                walk(t + 1, w + 1)
        elif tok.kind == "article":
            if w < len(words) and words[w] in ARTICLES:
                walk(t + 1, w + 1)
            walk(t + 1, w)
        elif tok.text in bound:  # a repeated slot repeats the same words
            n = len(bound[tok.text])
            if words[w:w + n] == bound[tok.text]:
                walk(t + 1, w + n)
        else:
            follow = tokens[t + 1].text if t + 1 < len(tokens) and tokens[t + 1].kind == "word" else None
            for end in range(w, len(words) + 1):
                if follow is not None and (end == len(words) or words[end] != follow):
                    continue
                reason = refuse(tok.text, " ".join(words[w:end]))
                if reason is not None:
                    if end > w and refusals is not None:
                        refusals.append(f"slot '{tok.text}' {reason}")
                    continue
                bound[tok.text] = words[w:end]
                walk(t + 1, end)
            bound.pop(tok.text, None)

    walk(0, 0)


@dataclass(frozen=True)
class Program:
    """One demonstration program of the codebase."""

    id: str
    task: str
    templates: tuple[str, ...]
    example: dict[str, str]
    annotation: str
    code: str
    kinds: dict[str, str] = field(default_factory=dict)  # slot -> kind, every slot of the templates
    fills: tuple[dict[str, str], ...] = ()  # more slot values the index fills the templates with
    distractor: bool = False

    @property
    def instruction(self) -> str:
        """The canonical instruction with the example's slot values."""
        return self.templates[0].format(**self.example)

    @property
    def example_code(self) -> str:
        """The code with the example's slot values, as shown in prompts."""
        return self.instantiate(self.code_values(self.example))

    @property
    def index_texts(self) -> list[str]:
        """What retrievers index: each template with each fill (with the example when there are no
        fills), then the annotation."""
        return self._texts(generic=False)

    @property
    def generic_texts(self) -> list[str]:
        """`index_texts` with the word "object" ("objects") in every object (list) slot, then every
        other simple object description replaced as in the query (a picture's text form, "the red
        object"): the wording alone, for SentenceBERT (see `ramp_lite.grammar.SlotGrammar.generic`)."""
        return self._texts(generic=True)

    def _texts(self, generic: bool) -> list[str]:
        words = {"object": "object", "objects": "objects"} if generic else {}
        out: list[str] = []
        for values in self.fills or (self.example,):
            values = {s: words.get(self.kinds.get(s, DEFAULT_KIND), v) for s, v in values.items()}
            for template in self.templates:
                text = " ".join(template.format(**values).split())  # an empty slot leaves no double space
                if generic:
                    from ramp_lite.grammar import default_grammar

                    text = default_grammar().generic(text)
                if text not in out:
                    out.append(text)
        if self.annotation and self.annotation not in out:
            out.append(self.annotation)
        return out

    def code_values(self, slots: dict[str, str]) -> dict[str, str]:
        """Slot values in the form the code takes them (a list slot becomes a Python list)."""
        from ramp_lite.grammar import default_grammar

        grammar = default_grammar() if any(self.kinds.get(s) == "objects" for s in slots) else None
        return {s: grammar.check("objects", v) if grammar and self.kinds.get(s) == "objects" else v
                for s, v in slots.items()}

    def fill(self, instruction: str, grammar: SlotGrammar,
             canonicalize: Callable[[str], str] | None = None) -> dict[str, str]:
        """The code's slot values for `instruction`, read against each template with `grammar`.

        `canonicalize` (e.g. the rule rewriter) is applied to the instruction and to each
        template first, so paraphrases meet their template. Raises `NoFit` when no template
        reads the instruction with every slot accepted by its kind, or when two readings
        disagree; the message gives the reason.
        """
        canon = canonicalize or _plain
        words = canon(instruction).split()
        found: list[dict[str, str]] = []
        refusals: list[str] = []

        def refuse(slot: str, value: str) -> str | None:
            kind = self.kinds.get(slot, DEFAULT_KIND)
            if kind not in PATTERNS and kind not in MAY_BE_EMPTY:
                return None if value else "is empty"  # object kinds are read once a parse is complete
            try:
                grammar.check(kind, value)
            except SlotRefused as exc:
                return str(exc)
            return None

        for template in self.templates:
            parses: list[dict[str, str]] = []
            _parses(_tokens(canon(template)), words, parses, refuse, refusals)
            for parse in parses:
                values: dict[str, str] = {}
                for slot, value in parse.items():
                    try:
                        values[slot] = grammar.check(self.kinds.get(slot, DEFAULT_KIND), value)
                    except SlotRefused as exc:
                        refusals.append(f"slot '{slot}' {exc}")
                        break
                else:
                    if values not in found:
                        found.append(values)
        if len(found) == 1:
            return found[0]
        if found:
            readings = " | ".join(", ".join(f"{k}={v}" for k, v in f.items()) for f in found[:3])
            raise NoFit(f"{self.id}: the instruction reads in {len(found)} ways ({readings})")
        if refusals:
            raise NoFit(f"{self.id}: {refusals[0]}")
        raise NoFit(f"{self.id}: the instruction does not follow its templates")

    def instantiate(self, values: dict[str, str]) -> str:
        """The code with slot `values` (as `fill` or `code_values` give them) filled in."""
        try:
            return string.Template(self.code).substitute(values)
        except KeyError as exc:
            raise GcmpError(f"program '{self.id}': no value for slot {exc}") from None


def _plain(text: str) -> str:
    """Lower case, single spaces, no trailing punctuation (used without a rewriter)."""
    return " ".join(text.lower().split()).rstrip(" .!?;")


class Codebase:
    """All programs, in file order, and the entries of an imported codebase that could not be translated."""

    def __init__(self, programs: list[Program], unsupported: list[dict] | None = None):
        ids = [p.id for p in programs]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise GcmpError(f"codebase: duplicate program ids {duplicates}")
        self.programs = list(programs)
        self.unsupported = list(unsupported or [])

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
    def tasks(self) -> list[str]:
        """The suite's task names that have demonstrations (distractor domains excluded)."""
        return sorted({p.task for p in self.programs if not p.distractor})


def load_codebase(path: str | Path | None = None) -> Codebase:
    """Read a codebase: YAML (default: the packaged `ramp_lite/data/programs.yaml`) or RoboMP2 JSON."""
    if path is None:
        text = resources.files("ramp_lite.data").joinpath(DEFAULT_PATH).read_text()
        where = f"ramp_lite/data/{DEFAULT_PATH}"
    else:
        path = Path(path)
        if not path.is_file():
            raise GcmpError(f"codebase file not found: {path}")
        if path.suffix.lower() == ".json":
            from ramp_lite.robomp2 import import_codebase

            return import_codebase(path).codebase()
        text, where = path.read_text(encoding="utf-8"), str(path)
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise GcmpError(f"{where}: not valid YAML ({exc})") from None
    return parse_codebase(data, where)


def parse_codebase(data: dict, where: str) -> Codebase:
    """A `Codebase` from the mapping of a programs YAML file (`where` names it in errors)."""
    if not isinstance(data, dict):
        raise GcmpError(f"{where}: expected a mapping with 'programs'")
    unknown = set(data) - {"fills", "programs", "unsupported"}
    if unknown:
        raise GcmpError(f"{where}: unknown keys {sorted(unknown)}")
    pools = data.get("fills") or {}
    if not isinstance(pools, dict) or any(k not in KINDS or not isinstance(v, list) or not v for k, v in pools.items()):
        raise GcmpError(f"{where}: 'fills' must map slot kinds ({', '.join(KINDS)}) to non-empty lists of values")
    pools = {k: [str(x) for x in v] for k, v in pools.items()}
    entries = data.get("programs") or []
    if not isinstance(entries, list):
        raise GcmpError(f"{where}: 'programs' must be a list")
    programs = [_program(entry, pools, f"{where}: programs[{i}]") for i, entry in enumerate(entries)]
    if not programs:
        raise GcmpError(f"{where}: no programs")
    unsupported = data.get("unsupported") or []
    if not isinstance(unsupported, list) or not all(isinstance(u, dict) for u in unsupported):
        raise GcmpError(f"{where}: 'unsupported' must be a list of mappings")
    return Codebase(programs, unsupported)


def _pool_fills(names: list[str], kinds: dict[str, str], pools: dict[str, list[str]],
                own: dict[str, list[str]]) -> tuple[dict[str, str], ...]:
    """The i-th fill gives the k-th slot of a kind the (i + k)-th value of that kind's pool, and a
    slot with values of its own (`own`: the program's `fills`) the (i + k)-th of those, k counting
    the slots that share them."""
    # each slot's values, under a key shared by the slots that share them
    pool = {n: (("own", tuple(own[n])), own[n]) if n in own else (("kind", kinds[n]), pools.get(kinds[n]))
            for n in names}
    if not names or any(values is None for _, values in pool.values()):
        return ()
    count = max(len(values) for _, values in pool.values())
    fills = []
    for i in range(count):
        seen: dict[tuple, int] = {}
        fill = {}
        for name in names:
            key, values = pool[name]
            k = seen.get(key, 0)
            seen[key] = k + 1
            fill[name] = values[(i + k) % len(values)]
        fills.append(fill)
    return tuple(fills)


def _program(entry: dict, pools: dict[str, list[str]], where: str) -> Program:
    if not isinstance(entry, dict):
        raise GcmpError(f"{where}: expected a mapping")
    required = ("id", "task", "templates", "annotation", "code")
    missing = [k for k in required if k not in entry]
    if missing:
        raise GcmpError(f"{where}: missing {missing}")
    unknown = set(entry) - set(required) - {"slots", "example", "distractor", "fills"}
    if unknown:
        raise GcmpError(f"{where}: unknown keys {sorted(unknown)}")
    pid = str(entry["id"])
    templates = entry["templates"]
    if not isinstance(templates, list) or not templates or not all(isinstance(t, str) and t.strip() for t in templates):
        raise GcmpError(f"{where} ({pid}): 'templates' must be a non-empty list of strings")
    names = list(dict.fromkeys(n for t in templates for n in slot_names(t)))
    bad = [n for n in names if not n.isidentifier()]
    if bad:
        raise GcmpError(f"{where} ({pid}): slot name '{bad[0]}' is not a word (letters, digits, _)")
    kinds = {str(k): str(v) for k, v in (entry.get("slots") or {}).items()}
    for slot, kind in kinds.items():
        if kind not in KINDS:
            raise GcmpError(f"{where} ({pid}): slot '{slot}' has unknown kind '{kind}' (known: {', '.join(KINDS)})")
        if slot not in names:
            raise GcmpError(f"{where} ({pid}): 'slots' names '{slot}', which no template has")
    kinds = {n: kinds.get(n, DEFAULT_KIND) for n in names}
    distractor = bool(entry.get("distractor", False))
    own = entry.get("fills") or {}
    if not isinstance(own, dict) or any(not isinstance(v, list) or not v for v in own.values()):
        raise GcmpError(f"{where} ({pid}): 'fills' must map slot names to non-empty lists of values")
    if set(own) - set(names):
        raise GcmpError(f"{where} ({pid}): 'fills' names '{sorted(set(own) - set(names))[0]}', which no template has")
    own = {str(k): [str(x) for x in v] for k, v in own.items()}
    fills = () if distractor else _pool_fills(names, kinds, pools, own)
    example = {str(k): str(v) for k, v in (entry.get("example") or {}).items()} or (fills[0] if fills else {})
    if set(names) - set(example):
        raise GcmpError(f"{where} ({pid}): no example value for slots {sorted(set(names) - set(example))}")
    program = Program(
        id=pid, task=str(entry["task"]), templates=tuple(templates), example=example,
        annotation=str(entry["annotation"]).strip(), code=str(entry["code"]), kinds=kinds,
        fills=fills, distractor=distractor,
    )
    try:
        program.instantiate({n: example[n] for n in example})
    except GcmpError as exc:
        raise GcmpError(f"{where} ({pid}): {exc}") from None
    return program
