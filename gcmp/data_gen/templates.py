"""Expression templates and words: loading `templates.yaml`, rendering text, parsing it back.

A template's text has `{slot}`s, `[optional parts]` and `(alternative|choices)`. The
same parsed template renders text (random choices from the scene's rng) and compiles
to a regular expression that reads such text back into slot values, so that
`resolve()` understands exactly the language the generator speaks.

Words come from the object's fields through `Vocabulary`: synonyms from the YAML
file, and for a value the file does not list its name with "_" read as a space. A
scene's own values join the vocabulary, and a word two values would share stays
only with the value whose own name it is, so rendered text never names two values.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml

from gcmp.errors import GcmpError

DEFAULT_TEMPLATES = Path(__file__).parent / "assets" / "templates.yaml"

# A description of a set of objects: (attribute, value) pairs in this order.
DESC_ATTRS = ("size", "color", "texture", "shape")
Desc = tuple[tuple[str, str], ...]

DESC_SLOTS = {"target": False, "anchor": False, "anchor2": False, "targets": True, "anchors": True}
VALUE_SLOTS = {  # slot -> word kind
    "size": "size", "attr": "attr", "rel": "rel", "side": "side", "extreme": "extreme",
    "category": "category", "categories": "category",
}
LIST_SLOTS = ("ord", "count")  # the value is a position in a word list
FACT_SLOTS = ("fact_np", "fact_vp")
SLOT_NAMES = tuple(DESC_SLOTS) + tuple(VALUE_SLOTS) + LIST_SLOTS + FACT_SLOTS
WORD_KINDS = ("color", "texture", "size", "shape", "category", "attr", "rel", "side", "extreme")
TYPES = ("simple", "attribute", "spatial", "knowledge")

# First words that decide by themselves how many referents an expression's wording allows.
_ANY_NUMBER = frozenset({"all", "every", "each", "everything", "what", "whatever"})
_ONE = frozenset({"something", "anything", "a", "an", "one"})
_MANY = frozenset({"these", "those", "both"})
_DEFINITE = frozenset({"the", "that", "this"})
# English writes these as one word ("everything"); apart they read as a slip.
_SPLIT_COMPOUND = re.compile(r"\b(?:every|some|any|no) thing\b")


def default_word(value: str) -> str:
    """The word for a value the YAML does not list: its name with '_' read as a space."""
    return value.replace("_", " ")


def normalize(text: str) -> str:
    """Lower case, single spaces, no surrounding punctuation: the form templates match."""
    return " ".join(text.lower().strip().strip(".!?\"'").split())


def splits_a_compound(text: str) -> bool:
    """Whether `text` writes a compound like "everything" as two words ("every thing")."""
    return _SPLIT_COMPOUND.search(normalize(text)) is not None


def desc_of(**values: str | None) -> Desc:
    """A description from keyword values (None or missing attributes are left out)."""
    unknown = sorted(set(values) - set(DESC_ATTRS))
    if unknown:
        raise ValueError(f"unknown description attribute {unknown[0]!r}")
    return tuple((a, values[a]) for a in DESC_ATTRS if values.get(a) is not None)


# ---------------------------------------------------------------------------- template text


def _parse_text(text: str, where: str) -> list:
    """Parse template text into nodes: str, ("slot", name), ("opt", seq), ("alt", [seq, ...])."""
    pos = 0

    def seq(stop: str) -> list:
        nonlocal pos
        nodes: list = []
        literal = ""
        while pos < len(text) and text[pos] not in stop:
            ch = text[pos]
            if ch in "{[(":
                if literal:
                    nodes.append(literal)
                    literal = ""
                pos += 1
                if ch == "{":
                    end = text.find("}", pos)
                    if end < 0:
                        raise GcmpError(f"{where}: unclosed '{{' in {text!r}")
                    name = text[pos:end]
                    if name not in SLOT_NAMES:
                        raise GcmpError(f"{where}: unknown slot {{{name}}} (known: {', '.join(SLOT_NAMES)})")
                    nodes.append(("slot", name))
                    pos = end + 1
                elif ch == "[":
                    inner = seq("]")
                    close(text, "]")
                    nodes.append(("opt", inner))
                else:
                    options = [seq("|)")]
                    while pos < len(text) and text[pos] == "|":
                        pos += 1
                        options.append(seq("|)"))
                    close(text, ")")
                    nodes.append(("alt", options))
            elif ch in "}])|":
                raise GcmpError(f"{where}: unexpected {ch!r} in {text!r}")
            else:
                literal += ch
                pos += 1
        if literal:
            nodes.append(literal)
        for before, node, after in zip(nodes, nodes[1:], nodes[2:]):
            if (isinstance(node, tuple) and node[0] == "opt" and isinstance(before, str)
                    and isinstance(after, str) and before.endswith(" ") and after.startswith(" ")):
                # without the optional part the text would have two spaces where the regex expects one
                raise GcmpError(f"{where}: put the space inside the brackets ('a [b ]c', not 'a [b] c') in {text!r}")
        return nodes

    def close(text: str, ch: str) -> None:
        nonlocal pos
        if pos >= len(text) or text[pos] != ch:
            raise GcmpError(f"{where}: missing {ch!r} in {text!r}")
        pos += 1

    nodes = seq("")
    if pos != len(text):
        raise GcmpError(f"{where}: unexpected {text[pos]!r} in {text!r}")
    return nodes


def _slots_in(nodes: list) -> list[str]:
    out: list[str] = []
    for node in nodes:
        if isinstance(node, tuple) and node[0] == "slot":
            out.append(node[1])
        elif isinstance(node, tuple) and node[0] == "opt":
            out += _slots_in(node[1])
        elif isinstance(node, tuple):
            for option in node[1]:
                out += _slots_in(option)
    return out


def _render(nodes: list, slots: dict[str, str], rng: np.random.Generator) -> str:
    parts = []
    for node in nodes:
        if isinstance(node, str):
            parts.append(node)
        elif node[0] == "slot":
            parts.append(slots[node[1]])
        elif node[0] == "opt":
            if rng.random() < 0.5:
                parts.append(_render(node[1], slots, rng))
        else:
            parts.append(_render(node[1][int(rng.integers(len(node[1])))], slots, rng))
    return "".join(parts)


def _pattern(nodes: list, slot_patterns: dict[str, str]) -> str:
    parts = []
    for node in nodes:
        if isinstance(node, str):
            # the literal's words, lower case, keeping one space at either end where it has one
            core = " ".join(node.lower().split())
            lead = " " if node[:1].isspace() and core else ""
            trail = " " if node[-1:].isspace() else ""
            parts.append(lead + re.escape(core) + trail)
        elif node[0] == "slot":
            parts.append(slot_patterns[node[1]])
        elif node[0] == "opt":
            parts.append(f"(?:{_pattern(node[1], slot_patterns)})?")
        else:
            parts.append("(?:" + "|".join(_pattern(o, slot_patterns) for o in node[1]) + ")")
    return "".join(parts)


@dataclass(frozen=True)
class Template:
    """One template: an id, the reference type, the program builder and its text."""

    id: str
    type: str
    builder: str
    text: str
    nodes: tuple

    @property
    def slots(self) -> tuple[str, ...]:
        """The slot names the text uses, in order, each once."""
        return tuple(dict.fromkeys(_slots_in(list(self.nodes))))

    def render(self, slots: dict[str, str], rng: np.random.Generator) -> str:
        """The text with slots filled and optional parts and alternatives chosen by `rng`."""
        return " ".join(_render(list(self.nodes), slots, rng).split())

    def pattern(self, vocab: "Vocabulary") -> str:
        """A regular expression over normalized text with one named group per slot."""
        return _pattern(list(self.nodes), {s: vocab.slot_pattern(s) for s in self.slots})


# ---------------------------------------------------------------------------- words


def _alternation(words: Iterable[str]) -> str:
    return "|".join(re.escape(w) for w in sorted(set(words), key=lambda w: (-len(w), w)))


class Vocabulary:
    """Words for attribute values, relations and facts, and the way back from words to values."""

    def __init__(self, words: dict[str, dict[str, list[str]]], generic: list[str], ordinals: list[str],
                 counts: list[str], plurals: dict[str, str], facts: dict[str, dict[str, list[str]]]):
        self.words = words
        self.generic = generic
        self.ordinals = ordinals
        self.counts = counts
        self.plurals = plurals
        self.facts = facts
        self._inverse: dict[str, dict[str, str]] = {}
        for kind, table in words.items():
            self._inverse[kind] = self._invert(kind, table)
        self._inverse["shape_plural"] = {
            self.plural(w).lower(): v for v, ws in words["shape"].items() for w in ws}
        self._inverse["category_plural"] = {
            self.plural(w).lower(): v for v, ws in words["category"].items() for w in ws}
        self._inverse["generic"] = {w.lower(): "" for w in generic}
        self._inverse["generic_plural"] = {self.plural(w).lower(): "" for w in generic}
        for form in ("np", "vp"):
            table = {fact: phrases[form] for fact, phrases in facts.items()}
            self._inverse[f"fact_{form}"] = self._invert(f"facts.*.{form}", table)
        self._inverse["ord"] = {w.lower(): str(i + 1) for i, w in enumerate(ordinals)}
        self._inverse["count"] = {w.lower(): str(i + 2) for i, w in enumerate(counts)}
        self._phrases: tuple[dict[str, frozenset[str]], int] | None = None

    @staticmethod
    def _invert(kind: str, table: dict[str, list[str]]) -> dict[str, str]:
        inverse: dict[str, str] = {}
        for value, ws in table.items():
            for w in ws:
                other = inverse.setdefault(w.lower(), value)
                if other != value:
                    raise GcmpError(f"templates: word {w!r} names both {other!r} and {value!r} ({kind})")
        return inverse

    def with_values(self, kind: str, values: Iterable[str]) -> "Vocabulary":
        """A vocabulary that can also say the scene's `values` of `kind` (see module docstring)."""
        table = {v: list(ws) for v, ws in self.words[kind].items()}
        new = [v for v in sorted(set(values)) if v not in table]
        if not new:
            return self
        for v in new:
            table[v] = [default_word(v)]
        claims: dict[str, list[str]] = {}
        for v in sorted(table):
            for w in table[v]:
                claims.setdefault(w.lower(), []).append(v)
        for w, owners in sorted(claims.items()):
            if len(owners) < 2:
                continue
            own = [v for v in owners if default_word(v).lower() == w]
            if len(own) > 1:
                raise GcmpError(f"{kind} values {own[0]!r} and {own[1]!r} both read as {w!r}")
            for v in owners:
                if v not in own:
                    table[v] = [x for x in table[v] if x.lower() != w]
        for v, ws in table.items():
            if not ws:
                table[v] = [default_word(v)]
        words = dict(self.words)
        words[kind] = table
        return Vocabulary(words, self.generic, self.ordinals, self.counts, self.plurals, self.facts)

    def _phrase_kinds(self) -> tuple[dict[str, frozenset[str]], int]:
        """Phrase -> its roles in a noun phrase ("adj", "one", "many", "count"), and the longest phrase's length."""
        if self._phrases is None:
            inv = self._inverse
            roles: dict[str, set[str]] = {}
            for role, kinds in (("adj", ("color", "texture", "size", "ord", "extreme")),
                                ("one", ("shape", "generic", "category")),
                                ("many", ("shape_plural", "generic_plural", "category_plural")),
                                ("count", ("count",))):
                for kind in kinds:
                    for phrase in inv[kind]:
                        roles.setdefault(phrase, set()).add(role)
            roles.setdefault("one", set()).add("one")
            roles.setdefault("ones", set()).add("many")
            table = {p: frozenset(r) for p, r in roles.items()}
            self._phrases = table, max(len(p.split()) for p in table)
        return self._phrases

    def wording_number(self, text: str) -> str:
        """How many referents the wording of `text` allows: "one" (at most one), "many" or "any".

        The first word decides for quantifiers (all, every, each, everything, what: any),
        indefinites (something, anything, a, an, one: one) and plural determiners; otherwise
        the head noun does, the last noun of the run of attribute words and nouns after the
        article ("the small one among the blocks": one; "the two red blocks": many).
        """
        tokens = normalize(text).split()
        if not tokens or tokens[0] in _ANY_NUMBER:
            return "any"
        if tokens[0] in _ONE:
            return "one"
        if tokens[0] in _MANY:
            return "many"
        table, longest = self._phrase_kinds()
        head = "any"
        i = 1 if tokens[0] in _DEFINITE else 0
        while i < len(tokens):
            for n in range(min(longest, len(tokens) - i), 0, -1):
                roles = table.get(" ".join(tokens[i:i + n]))
                if roles:
                    break
            else:
                break
            if "count" in roles:
                return "many"
            nouns = roles & {"one", "many"}
            if nouns:
                head = next(iter(nouns)) if len(nouns) == 1 else "any"
            i += n
        return head

    def plural(self, word: str) -> str:
        """English plural of a noun phrase (irregular ones from the YAML `plurals`)."""
        if word in self.plurals:
            return self.plurals[word]
        if re.search(r"(s|x|z|ch|sh)$", word):
            return word + "es"
        if re.search(r"[^aeiou]y$", word):
            return word[:-1] + "ies"
        return word + "s"

    def say(self, kind: str, value: str, rng: np.random.Generator) -> str:
        """One word for `value` of `kind`, a synonym chosen by `rng`."""
        options = self.words[kind].get(value) or [default_word(value)]
        return options[int(rng.integers(len(options)))]

    def say_desc(self, desc: Desc, plural: bool, rng: np.random.Generator) -> str:
        """'small red striped cube' / 'red objects' for a description."""
        values = dict(desc)
        words = [self.say(a, values[a], rng) for a in ("size", "color", "texture") if a in values]
        if "shape" in values:
            noun = self.say("shape", values["shape"], rng)
        else:
            noun = self.generic[int(rng.integers(len(self.generic)))]
        words.append(self.plural(noun) if plural else noun)
        return " ".join(words)

    def say_slot(self, slot: str, value: Any, rng: np.random.Generator) -> str:
        """The words for one slot's value."""
        if slot in DESC_SLOTS:
            return self.say_desc(value, DESC_SLOTS[slot], rng)
        if slot in VALUE_SLOTS:
            word = self.say(VALUE_SLOTS[slot], value, rng)
            return self.plural(word) if slot == "categories" else word
        if slot == "ord":
            return self.ordinals[value - 1]
        if slot == "count":
            return self.counts[value - 2]
        phrases = self.facts[value][slot.split("_")[1]]
        return phrases[int(rng.integers(len(phrases)))]

    def slot_pattern(self, slot: str) -> str:
        """The regular expression of one slot, with named groups `<slot>` or `<slot>__<attr>`."""
        inv = self._inverse
        if slot in DESC_SLOTS:
            plural = DESC_SLOTS[slot]
            nouns = list(inv["shape_plural" if plural else "shape"]) + list(
                inv["generic_plural" if plural else "generic"])
            adjectives = "".join(f"(?:(?P<{slot}__{a}>{_alternation(inv[a])}) )?"
                                 for a in ("size", "color", "texture"))
            return f"{adjectives}(?P<{slot}__noun>{_alternation(nouns)})"
        return f"(?P<{slot}>{_alternation(inv[self._kind(slot)])})"

    @staticmethod
    def _kind(slot: str) -> str:
        if slot == "categories":
            return "category_plural"
        return VALUE_SLOTS.get(slot, slot)

    def read_slots(self, groups: dict[str, str | None], slots: Iterable[str]) -> dict[str, Any]:
        """Slot values from a match's named groups (the inverse of `say_slot`)."""
        inv = self._inverse
        out: dict[str, Any] = {}
        for slot in slots:
            if slot in DESC_SLOTS:
                plural = DESC_SLOTS[slot]
                values = {a: inv[a][groups[f"{slot}__{a}"]] for a in ("size", "color", "texture")
                          if groups.get(f"{slot}__{a}")}
                noun = groups[f"{slot}__noun"]
                shape_table = inv["shape_plural" if plural else "shape"]
                if noun in shape_table:
                    values["shape"] = shape_table[noun]
                out[slot] = desc_of(**values)
            elif slot in LIST_SLOTS:
                out[slot] = int(inv[slot][groups[slot]])
            else:
                out[slot] = inv[self._kind(slot)][groups[slot]]
        return out


# ---------------------------------------------------------------------------- loading


@dataclass(frozen=True)
class TemplateSet:
    """Everything `templates.yaml` holds: the templates (in file order) and the vocabulary."""

    templates: tuple[Template, ...]
    vocab: Vocabulary
    path: Path


def _str_list(value: Any, where: str) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v.strip() for v in value):
        raise GcmpError(f"{where}: expected a non-empty list of words")
    return [str(v) for v in value]


def load_templates(path: str | Path | None = None) -> TemplateSet:
    """Read and check a templates file (default: the packaged `assets/templates.yaml`)."""
    path = Path(path) if path is not None else DEFAULT_TEMPLATES
    if not path.is_file():
        raise GcmpError(f"templates file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise GcmpError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise GcmpError(f"{path}: expected a mapping with 'templates', 'words' and 'facts'")
    for key in ("templates", "words", "facts"):
        if key not in data:
            raise GcmpError(f"{path}: missing key '{key}'")

    words_in = data["words"]
    if not isinstance(words_in, dict):
        raise GcmpError(f"{path}: 'words' must be a mapping")
    words: dict[str, dict[str, list[str]]] = {}
    for kind in WORD_KINDS:
        table = words_in.get(kind)
        if not isinstance(table, dict) or not table:
            raise GcmpError(f"{path}: words.{kind} must be a non-empty mapping of value -> words")
        words[kind] = {str(v): _str_list(ws, f"{path}: words.{kind}.{v}") for v, ws in table.items()}
    generic = _str_list(words_in.get("generic"), f"{path}: words.generic")
    ordinals = _str_list(words_in.get("ord"), f"{path}: words.ord")
    counts = _str_list(words_in.get("count"), f"{path}: words.count")
    plurals = data.get("plurals") or {}
    if not isinstance(plurals, dict):
        raise GcmpError(f"{path}: 'plurals' must be a mapping of word -> plural")
    facts: dict[str, dict[str, list[str]]] = {}
    if not isinstance(data["facts"], dict) or not data["facts"]:
        raise GcmpError(f"{path}: 'facts' must be a non-empty mapping")
    for fact, forms in data["facts"].items():
        if not isinstance(forms, dict):
            raise GcmpError(f"{path}: facts.{fact} must have 'np' and 'vp' phrase lists")
        facts[str(fact)] = {f: _str_list(forms.get(f), f"{path}: facts.{fact}.{f}") for f in ("np", "vp")}
    vocab = Vocabulary(words, generic, ordinals, counts, {str(k): str(v) for k, v in plurals.items()}, facts)

    if not isinstance(data["templates"], list) or not data["templates"]:
        raise GcmpError(f"{path}: 'templates' must be a non-empty list")
    templates = []
    seen: set[str] = set()
    for i, entry in enumerate(data["templates"]):
        where = f"{path}: templates[{i}]"
        if not isinstance(entry, dict) or sorted(entry) != ["builder", "id", "text", "type"]:
            raise GcmpError(f"{where}: expected exactly the keys id, type, builder, text")
        tid = str(entry["id"])
        if tid in seen:
            raise GcmpError(f"{where}: duplicate template id {tid!r}")
        seen.add(tid)
        if entry["type"] not in TYPES:
            raise GcmpError(f"{where} ({tid}): type must be one of {', '.join(TYPES)}")
        nodes = tuple(_parse_text(str(entry["text"]), f"{where} ({tid})"))
        templates.append(Template(tid, str(entry["type"]), str(entry["builder"]), str(entry["text"]), nodes))
    return TemplateSet(tuple(templates), vocab, path)
