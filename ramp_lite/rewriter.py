"""Instruction rewriters: keep the action and the objects, drop distracting words.

`RuleRewriter` (the offline default) applies the phrase rules of
`ramp_lite/data/rewriter.yaml`: canonical verbs and spellings, then filler phrases
removed. "Could you please, if it's not too much trouble, place the red block in the
green bowl?" becomes "put the red block into the green bowl". `LLMRewriter` asks a
chat generator with the paper's soft template (Scene, Description, Example,
Instruction).
"""

from __future__ import annotations

import re
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import yaml

from gcmp.errors import GcmpError

if TYPE_CHECKING:
    from ramp_lite.generators import Generator

# Characters kept besides letters and digits: apostrophes and hyphens inside words,
# braces of template slots, minus signs and decimal points of numbers.
_PUNCT_RE = re.compile(r"[^\w\s'{}\-.]")
_STRAY_PERIOD_RE = re.compile(r"(?<!\d)\.|\.(?!\d)")


class Rewriter(Protocol):
    """Anything that turns a raw instruction into its core robot instruction."""

    def rewrite(self, instruction: str) -> str: ...


def _alternation(phrases: list[str]) -> re.Pattern[str]:
    """Any of `phrases` (tried in order) as whole words; braces count as word characters so a
    template slot "{obj}" is never split. Phrases without letters ("°") match anywhere."""
    parts = [rf"(?<![\w{{}}']){re.escape(p)}(?![\w{{}}'])" if re.search(r"\w", p) else re.escape(p)
             for p in phrases]
    return re.compile("|".join(parts))


class RuleRewriter:
    """The offline rewriter: phrase replacements, then filler phrases dropped."""

    MAX_PASSES = 4

    def __init__(self, replace: dict[str, str], drop: list[str]):
        # One alternation, longest phrase first, so that at each position the longest
        # rule wins: "in the middle of" (kept as is) before "in the" (-> "into the").
        self._table = {a.lower(): b.lower() for a, b in replace.items()}
        self._replace = _alternation(sorted(self._table, key=len, reverse=True)) if replace else None
        self._drop = _alternation(sorted((d.lower() for d in drop), key=len, reverse=True)) if drop else None

    def rewrite(self, instruction: str) -> str:
        """The core instruction: lowercase, canonical words, no fillers or punctuation."""
        text = f" {instruction.lower()} "
        for _ in range(self.MAX_PASSES if self._replace else 0):  # one rule may enable another
            before = text
            text = self._replace.sub(lambda m: self._table[m.group(0)], text)
            if text == before:
                break
        if self._drop:
            text = self._drop.sub(" ", text)
        text = _PUNCT_RE.sub(" ", text)
        text = _STRAY_PERIOD_RE.sub(" ", text)
        return re.sub(r"\s+", " ", text).strip(" -")


@lru_cache(maxsize=None)
def _default_rules() -> tuple[dict[str, str], list[str]]:
    data = yaml.safe_load(resources.files("ramp_lite.data").joinpath("rewriter.yaml").read_text())
    return dict(data["replace"]), list(data["drop"])


def load_rule_rewriter(path: str | Path | None = None) -> RuleRewriter:
    """A `RuleRewriter` from a rules YAML file (default: the packaged `rewriter.yaml`)."""
    if path is None:
        replace, drop = _default_rules()
        return RuleRewriter(replace, drop)
    path = Path(path)
    if not path.is_file():
        raise GcmpError(f"rewriter rules file not found: {path}")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data.get("replace", {}), dict) or not isinstance(data.get("drop", []), list):
        raise GcmpError(f"{path}: expected 'replace' (a mapping) and 'drop' (a list)")
    return RuleRewriter({str(k): str(v) for k, v in data.get("replace", {}).items()},
                        [str(d) for d in data.get("drop", [])])


SOFT_TEMPLATE = """\
Scene: a robot arm with a suction gripper works on a tabletop with objects and containers seen by a camera.
Description: rewrite the user's instruction into its core robot instruction. Keep the action and every object, \
container, attribute, relation, direction and number exactly; drop politeness, filler and reasons. \
Answer with the rewritten instruction only, on one line.
Example: "Hey robot, could you please, if it's not too much trouble, place the red block in the green bowl?" -> \
"put the red block into the green bowl"
Instruction: "{instruction}" ->"""


class LLMRewriter:
    """The paper's rewriter: a chat model prompted with the soft template."""

    def __init__(self, generator: "Generator", fallback: Rewriter | None = None):
        self.generator = generator
        self.fallback = fallback or load_rule_rewriter()

    def rewrite(self, instruction: str) -> str:
        """The model's rewrite, normalised by the rule rewriter (which also handles an empty answer)."""
        answer = self.generator.chat([{"role": "user", "content": SOFT_TEMPLATE.format(instruction=instruction)}])
        line = next((ln for ln in answer.strip().splitlines() if ln.strip()), "").strip().strip('"')
        return self.fallback.rewrite(line or instruction)
