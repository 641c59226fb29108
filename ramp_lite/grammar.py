"""What a demonstration's slot may hold: the noun-phrase grammar of the template generator.

A slot has a kind (`KINDS`). Object slots are read with the data engine's expression grammar
(`gcmp.data_gen.templates`: the referring-expression templates and their `Vocabulary`, extended
by every color, texture, size and shape of the asset catalogue), so a slot value is something
the engine's language can say and the perceptors are asked in that language:

- `object`: one object. "the " + value must read as a single-referent expression of the engine
  ("red block", "striped star", "block left of the cup"); a leading article of the value is
  dropped (VIMA-Bench writes "Put red block into green bowl", the codebase's code says
  "the ${obj}"). A phrase that is several objects joined by "and" or commas ("red block and
  green star") is refused with that reason, never read as one.
- `objects`: one or more objects one after another, joined by commas, "and" or nothing (the
  rewriter drops commas). The reading with the fewest objects is taken ("the block between the
  cup and the bowl" stays one); when two readings tie the value is refused. The value is a
  Python list of the parts.
- `relation`, `direction`, `attribute`, `fact_np`, `fact_vp`: one of the engine's words for
  relations ("left of", "to the right of", ...), sides ("left", "right", and VIMA-Bench's "north",
  "south", "east", "west", "front", "back"), attributes ("color", "shape", ..., and VIMA's
  "profile") and knowledge facts (what follows "something": "edible", "to cut with"; what follows
  "the thing that": "tightens screws").
- The pattern kinds (`PATTERNS`, each a regular expression the whole value must match): `number`;
  `text`, a short free phrase for slots outside the object language; `word`, one word (a color
  word or VIMA's made-up nouns and adjectives, "dax", "daxer"); `adverb`, "less" or nothing (the
  one kind that may be empty); `quantity` ("any", "one", "two", "three", "all"); `sweep_rule`
  ("exceeding", "touching", "crossing"); and the text forms of VIMA-Bench's prompt pictures:
  `placements` ("scene with the red heart at 80 120 and the cross at 140 96", or "frame with ...")
  and `turn` ("the red heart turned 40 degrees").

Pattern values are made of letters, digits, spaces, hyphens and apostrophes only, so a value
never breaks out of the string literal the code puts it in. `SlotGrammar.check(kind, value)`
gives the value to put into the code, or raises `SlotRefused` with the reason.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

import yaml

from gcmp.data_gen.templates import TemplateSet, Vocabulary, load_templates
from gcmp.data_gen.templates import normalize as normalize_expression
from gcmp.errors import GcmpError

# The default task suite file (here, not in ramp_lite.tasks, which loads the simulator: the grammar needs its assets).
DEFAULT_SUITE = Path(__file__).resolve().parent.parent / "configs" / "ramp" / "tasks.yaml"
_PHRASE = r"[a-z0-9][a-z0-9' -]*?"  # what an object name in a picture's text form may be
# kind -> (regular expression the whole value matches, what a value of the kind is). Quotes,
# backslashes and brackets are never matched, so a value cannot break out of its string literal.
PATTERNS: dict[str, tuple[str, str]] = {
    "number": (r"-?[0-9]+(?:\.[0-9]+)?", "a number"),
    "text": (r"[a-z0-9][a-z0-9 '\-]*", "a phrase of letters, digits, spaces, hyphens and apostrophes"),
    "word": (r"[a-z]+", "one word"),
    "adverb": (r"(?:less)?", "'less' or nothing"),
    "quantity": (r"any|one|two|three|all", "a quantity (any, one, two, three, all)"),
    "sweep_rule": (r"exceeding|touching|crossing", "a sweeping rule (exceeding, touching, crossing)"),
    "placements": (rf"(?:scene|frame) with the {_PHRASE} at -?[0-9]+ -?[0-9]+(?: and the {_PHRASE} at -?[0-9]+ -?[0-9]+)*",
                   "a scene or frame with its objects at pixel positions"),
    "turn": (rf"the {_PHRASE} turned -?[0-9]+ degrees", "an object turned by some degrees"),
}
MAY_BE_EMPTY = ("adverb",)
KINDS = ("object", "objects", "relation", "direction", "attribute", "fact_np", "fact_vp", *PATTERNS)
DEFAULT_KIND = "object"
ARTICLES = ("the", "a", "an")
# VIMA-Bench's words beyond the expression grammar's: compass and front/back sides.
EXTRA_WORDS = {"direction": {"north", "south", "east", "west", "front", "back"}, "attribute": {"colour"}}
_PATTERNS = {kind: re.compile(pattern) for kind, (pattern, _) in PATTERNS.items()}
_SEPARATORS = ("and", ",")
_MAX_CUTS = 8


class SlotRefused(GcmpError):
    """A slot value that the slot's kind does not accept; the message says why."""


def strip_article(value: str) -> str:
    """The value without one leading "the", "a" or "an"."""
    words = value.split()
    return " ".join(words[1:]) if len(words) > 1 and words[0] in ARTICLES else value


class SlotGrammar:
    """The slot kinds over one vocabulary (see the module docstring)."""

    def __init__(self, templates: TemplateSet, vocab: Vocabulary):
        from gcmp.data_gen.expressions import BUILDERS  # imported here: retrieval alone does not need it

        self.vocab = vocab
        single = [t for t in templates.templates if "multi" not in BUILDERS[t.builder].modes]
        self._single = [re.compile(t.pattern(vocab)) for t in single]
        self._words = {
            "relation": {w.lower() for ws in vocab.words["rel"].values() for w in ws},
            "direction": {w.lower() for ws in vocab.words["side"].values() for w in ws},
            "attribute": {w.lower() for ws in vocab.words["attr"].values() for w in ws},
            "fact_np": {p.lower()[len("something "):] for f in vocab.facts.values() for p in f["np"]
                        if p.lower().startswith("something ")},
            "fact_vp": {p.lower() for f in vocab.facts.values() for p in f["vp"]},
        }
        for kind, words in EXTRA_WORDS.items():
            self._words[kind] |= words
        self._known = {w for kind in ("color", "texture", "size", "shape", "category", "rel", "side", "extreme")
                       for ws in vocab.words[kind].values() for phrase in ws for w in phrase.lower().split()}
        nouns = [w for kind in ("shape", "category") for ws in vocab.words[kind].values() for w in ws] + vocab.generic
        self._known |= {w for noun in nouns for phrase in (noun, vocab.plural(noun)) for w in phrase.lower().split()}
        self._known |= set(vocab.ordinals) | set(vocab.counts) | {"the", "of", "to", "all", "every", "each"}
        self._memo: dict[str, bool] = {}
        plural, single = vocab.slot_pattern("targets"), vocab.slot_pattern("target")
        self._description_re = re.compile(rf"(?<![\w-])(?:(?P<plural>{plural})|{single})(?![\w-])")

    def generic(self, text: str) -> str:
        """`text` (lower case) with each simple object description ("pink pentagon", "striped
        stars") replaced by "object" / "objects": the wording of an instruction without its
        object names, which is what SentenceBERT compares (its embeddings weigh content nouns
        over the wording: "put the pink pentagon into the bowl" lies nearer "put something
        edible into the green bowl" than "put the red block into the green bowl")."""
        return self._description_re.sub(lambda m: "objects" if m.group("plural") else "object", text.lower())

    def is_object(self, value: str) -> bool:
        """Whether "the " + `value` reads as an expression of one object."""
        if value not in self._memo:
            text = normalize_expression(f"the {value}")
            self._memo[value] = any(p.fullmatch(text) for p in self._single)
        return self._memo[value]

    def check(self, kind: str, value: str) -> str:
        """The value of a slot of `kind` as the code gets it; `SlotRefused` names what is wrong."""
        value = " ".join(value.split())
        if not value and kind not in MAY_BE_EMPTY:
            raise SlotRefused("is empty")
        if kind == "object":
            return self._object(value)
        if kind == "objects":
            return repr(self._objects(value))
        if kind in _PATTERNS:
            if not _PATTERNS[kind].fullmatch(value):
                raise SlotRefused(f"'{value}' is not {PATTERNS[kind][1]}")
            return value
        if kind in self._words:
            if value not in self._words[kind]:
                known = ", ".join(sorted(self._words[kind])[:8])
                raise SlotRefused(f"'{value}' is not a {kind.replace('_', ' ')} word (known: {known}, ...)")
            return value
        raise GcmpError(f"unknown slot kind '{kind}' (known: {', '.join(KINDS)})")

    def _object(self, value: str) -> str:
        value = strip_article(value)
        if self.is_object(value):
            return value
        parts = self._split(value)
        if parts is not None and len(parts) > 1:
            raise SlotRefused(f"'{value}' names {len(parts)} objects ({'; '.join(parts)}); this slot takes one")
        raise SlotRefused(self._why_not(value))

    def _objects(self, value: str) -> list[str]:
        parts = self._split(value)
        if parts is None:
            raise SlotRefused(self._why_not(value))
        return parts

    def _split(self, value: str) -> list[str] | None:
        """The reading of `value` as the fewest objects one after another (separated by "and", a
        comma or nothing: the rewriter drops commas); None when there is none, `SlotRefused`
        when two readings tie."""
        words = value.replace(",", " , ").split()
        if sum(w in _SEPARATORS for w in words) > _MAX_CUTS:
            raise SlotRefused(f"'{value}' joins more than {_MAX_CUTS + 1} phrases")
        n = len(words)
        best: list[tuple[int, int, list[str]] | None] = [None] * (n + 1)  # (parts, readings, parts) from i on
        best[n] = (0, 1, [])
        for i in range(n - 1, -1, -1):
            options = []
            for j in range(i + 1, n + 1):
                part = strip_article(" ".join(words[i:j]))
                if words[i] in _SEPARATORS or words[j - 1] in _SEPARATORS or not self.is_object(part):
                    continue
                k = j + 1 if j < n and words[j] in _SEPARATORS else j
                if k == n and k != j or best[k] is None:
                    continue  # a trailing "and"
                options.append((best[k][0] + 1, best[k][1], [part, *best[k][2]]))
            if options:
                fewest = min(o[0] for o in options)
                tied = [o for o in options if o[0] == fewest]
                best[i] = (fewest, sum(o[1] for o in tied), tied[0][2])
        if best[0] is None:
            return None
        if best[0][1] > 1:
            raise SlotRefused(f"'{value}' can be read as {best[0][1]} different lists of {best[0][0]} objects")
        return best[0][2]

    def _why_not(self, value: str) -> str:
        unknown = [w for w in value.split() if w not in self._known and w != "and"]
        if unknown:
            return f"'{value}' is not an object description ('{unknown[0]}' is not a word of the expression grammar)"
        return f"'{value}' is not a description of one object in the expression grammar"


def suite_assets(suite: Path = DEFAULT_SUITE) -> list[Path]:
    """The extra asset catalogues a suite file names (`assets`, relative to the file)."""
    data = yaml.safe_load(suite.read_text(encoding="utf-8")) or {}
    return [Path(a) if Path(a).is_absolute() else suite.parent / a for a in data.get("assets") or []]


@lru_cache(maxsize=1)
def default_grammar() -> SlotGrammar:
    """The grammar over the packaged templates and every value of the asset catalogue with the
    default suite's own assets (VIMA-Bench's square, pallet, three-sided rectangle, line, ...; built once)."""
    from gcmp.data_gen.catalogue import PLAIN, Catalogue

    templates = load_templates()
    catalogue = Catalogue.load(extra=[p for p in suite_assets() if p.is_file()])
    vocab = templates.vocab
    values = {
        "shape": {a.shape for a in catalogue.assets.values()},
        "color": set(catalogue.colors),
        "texture": {t for t in catalogue.textures if t != PLAIN},
        "size": set(catalogue.sizes),
    }
    for kind, names in values.items():
        vocab = vocab.with_values(kind, names)
    return SlotGrammar(templates, vocab)
