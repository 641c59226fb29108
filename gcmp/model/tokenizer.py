"""Tokenizers: an offline one built from a dataset's text for tiny models, or a model's own.

The offline tokenizer is a T5 tokenizer (Unigram over a fixed vocabulary, T5's
whitespace/Metaspace handling) whose vocabulary is every word seen in the texts
plus single characters. Digits are single characters only, so numbers are split
into digits, and unknown words are spelled out instead of becoming `<unk>`.
"""

from __future__ import annotations

import re
import string
from pathlib import Path
from typing import Iterable

from transformers import AutoTokenizer, PreTrainedTokenizerBase, T5TokenizerFast

from gcmp.errors import GcmpError
from gcmp.model.box_codec import NONE_TEXT, BoxCodec

_PIECES = re.compile(r"[^\W\d_]+|\S")
_WORD_SCORE = -1.0
_CHAR_SCORE = -10.0  # far below a word, so known words stay whole


def build_tokenizer(texts: Iterable[str]) -> T5TokenizerFast:
    """A T5 tokenizer whose vocabulary covers the words of `texts`, prompts and target text."""
    words: set[str] = set()
    chars: set[str] = set(string.ascii_letters + string.digits + string.punctuation)
    corpus = list(texts) + [BoxCodec.prompt("x", "box"), BoxCodec.prompt("x", "point"), NONE_TEXT]
    for text in corpus:
        for piece in _PIECES.findall(text):
            if len(piece) == 1:
                chars.add(piece)
            elif not piece[0].isdigit():
                words.add(piece)
    vocab = [("<pad>", 0.0), ("</s>", 0.0), ("<unk>", 0.0), ("▁", _CHAR_SCORE)]
    for word in sorted(words):
        vocab += [("▁" + word, _WORD_SCORE), (word, _WORD_SCORE)]
    vocab += [(c, _CHAR_SCORE) for c in sorted(chars - {"▁"})]
    vocab += [("▁" + c, _CHAR_SCORE) for c in sorted(chars) if not c.isdigit()]
    return T5TokenizerFast(vocab=vocab, extra_ids=0)


def looks_like_path(name_or_path: str | Path) -> bool:
    """Whether a model/tokenizer reference is a local path rather than a hub name."""
    text = str(name_or_path)
    return isinstance(name_or_path, Path) or text.startswith((".", "/", "~")) or Path(text).exists()


def load_tokenizer(name_or_path: str | Path) -> PreTrainedTokenizerBase:
    """A tokenizer from a folder or hub name, with a one-line error when it cannot be loaded."""
    if looks_like_path(name_or_path) and not Path(name_or_path).is_dir():
        raise GcmpError(f"tokenizer folder not found: {name_or_path}")
    try:
        return AutoTokenizer.from_pretrained(str(name_or_path))
    except (OSError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise GcmpError(f"cannot load tokenizer '{name_or_path}': {first}") from None


def audit_tokenizer(
    tokenizer: PreTrainedTokenizerBase, texts: Iterable[str], targets: Iterable[tuple[str, str]]
) -> dict[str, float | int]:
    """Tokens per box/point, `<unk>` rate and round-trip errors of `tokenizer`.

    `texts` are expressions (checked for `<unk>` and text round trip after whitespace
    normalisation); `targets` are `(mode, target_text)` pairs from `BoxCodec.encode`,
    checked for `BoxCodec.parse(decode(encode(text))) == BoxCodec.parse(text)`.
    """
    unk = tokenizer.unk_token_id
    n_tokens = n_unk = n_texts = text_errors = 0
    for text in texts:
        ids = tokenizer(text, add_special_tokens=False)["input_ids"]
        n_texts += 1
        n_tokens += len(ids)
        n_unk += sum(1 for i in ids if i == unk)
        if " ".join(tokenizer.decode(ids, skip_special_tokens=True).split()) != " ".join(text.split()):
            text_errors += 1
    per_target = {"box": [0, 0], "point": [0, 0]}  # tokens, targets
    n_targets = target_errors = 0
    for mode, target in targets:
        ids = tokenizer(target, add_special_tokens=False)["input_ids"]
        n_tokens += len(ids)
        n_unk += sum(1 for i in ids if i == unk)
        n_targets += 1
        wanted = [t.grid for t in BoxCodec.parse(target, mode)]
        got = [t.grid for t in BoxCodec.parse(tokenizer.decode(ids, skip_special_tokens=True), mode)]
        if got != wanted:
            target_errors += 1
        if wanted:
            per_target[mode][0] += len(ids)
            per_target[mode][1] += len(wanted)
    return {
        "texts": n_texts,
        "targets": n_targets,
        "tokens_per_box": per_target["box"][0] / max(1, per_target["box"][1]),
        "tokens_per_point": per_target["point"][0] / max(1, per_target["point"][1]),
        "unk_rate": n_unk / max(1, n_tokens),
        "text_roundtrip_errors": text_errors,
        "target_roundtrip_errors": target_errors,
    }
