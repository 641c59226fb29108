"""One meaning per word: shapes, categories and knowledge facts never share a name or a word.

A concept is a shape (the noun of an asset), a category (`fruit`, `container`, ...), a
knowledge fact (`edible`, ...) or the generic noun ("object", "thing"). Two checks:

- `check_concepts(assets)`: no name is two concepts in the catalogue (a shape called
  "container" beside the category "container"). `Catalogue.load` runs it; the error
  names the asset entry that made the second meaning.
- `word_clashes(vocab, catalogue)`: no word the expression engine says or reads names
  concepts of two kinds: shape words (synonyms, the default word of a catalogue shape,
  plurals), category words and their plurals, fact phrases. `ExpressionEngine` runs it
  when it is given the catalogue; `gcmp-data audit` reports it.

Two values of one kind that share a word are the vocabulary's business (a word stays
with the value whose own name it is, `Vocabulary.with_values`); colors are adjectives,
so "orange" the color and "orange" the fruit do not clash.
"""

from __future__ import annotations

from typing import Any, Iterable

from gcmp.data_gen.templates import Vocabulary, default_word
from gcmp.errors import ConfigError

_NOT_A_CATEGORY = "shape"  # the category of geometric shapes: never said


def _key(value: str) -> str:
    return default_word(value).lower()


def check_concepts(assets: Iterable[Any]) -> None:
    """Raise ConfigError if a name is a shape of one asset and a category or fact of another.

    `assets` are catalogue `Asset`s in the order they were defined (built-in first), so the
    error names the entry that gave a name its second meaning.
    """
    owners: dict[str, tuple[str, str, Any]] = {}
    for asset in assets:
        names = [("shape", asset.shape)]
        if asset.category != _NOT_A_CATEGORY:
            names.append(("category", asset.category))
        names += [("fact", fact) for fact in asset.facts]
        for kind, value in names:
            prev_kind, prev_value, prev = owners.setdefault(_key(value), (kind, value, asset))
            if prev_kind != kind:
                raise ConfigError(
                    f"{asset.source}: asset '{asset.name}': {kind} '{value}' is already the {prev_kind} "
                    f"'{prev_value}' of asset '{prev.name}' ({prev.source}); one word, one meaning: choose another")


def with_catalogue(vocab: Vocabulary, catalogue: Any) -> Vocabulary:
    """`vocab` extended by every color, texture, size and shape of the catalogue."""
    values = {"color": list(catalogue.colors), "texture": [t for t in catalogue.textures if t != "plain"],
              "size": list(catalogue.sizes), "shape": [a.shape for a in catalogue.assets.values()]}
    for kind, names in values.items():
        vocab = vocab.with_values(kind, names)
    return vocab


def concept_words(vocab: Vocabulary) -> dict[str, list[tuple[str, str]]]:
    """Every word of the vocabulary that names a concept -> the (kind, value) pairs it names."""
    words: dict[str, list[tuple[str, str]]] = {}

    def add(word: str, kind: str, value: str) -> None:
        owners = words.setdefault(word.lower(), [])
        if (kind, value) not in owners:
            owners.append((kind, value))

    for kind in ("shape", "category"):
        for value, ws in vocab.words[kind].items():
            for w in ws:
                add(w, kind, value)
                add(vocab.plural(w), kind, value)
    for w in vocab.generic:
        add(w, "generic", "")
        add(vocab.plural(w), "generic", "")
    for fact, forms in vocab.facts.items():
        for phrase in forms["np"] + forms["vp"]:
            add(phrase, "fact", fact)
    return words


def word_clashes(vocab: Vocabulary, catalogue: Any = None) -> list[str]:
    """One line per word that names concepts of two kinds (empty: the lexicon is clean).

    `vocab` should already know the catalogue's shapes (`with_catalogue`); with
    `catalogue`, a shape's line names the asset entries that have it.
    """
    entries: dict[str, list[str]] = {}
    if catalogue is not None:
        for asset in catalogue.assets.values():
            entries.setdefault(asset.shape, []).append(f"asset '{asset.name}' ({asset.source})")
    out = []
    for word, owners in sorted(concept_words(vocab).items()):
        if len({kind for kind, _ in owners}) < 2:
            continue
        named = []
        for kind, value in owners:
            where = f" of {', '.join(entries[value])}" if kind == "shape" and value in entries else ""
            named.append(f"the {kind} '{value}'{where}" if value else f"the {kind} noun")
        out.append(f"word '{word}' names {' and '.join(named)}")
    return out
