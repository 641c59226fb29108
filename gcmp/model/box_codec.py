"""BoxCodec: the one owner of the coordinate text that GCMP reads and writes.

Targets are written as integers on a 0..999 grid of the image, so the text does
not depend on the image size and survives resizing the whole image:

- a box is ``x1,y1,x2,y2`` and a point is ``x,y``;
- several targets are joined by ``;`` in a canonical order (sorted by x1, then y1);
- no target is ``none``.

The format uses only digits, ``,``, ``;`` and one word, because T5's vocabulary
has no braces and its tokenizer collapses whitespace. `BoxCodec.parse` is lenient:
it never raises, ignores whitespace inside numbers (tokenizers that split digits
decode ``1 2 3``), clamps to the grid and drops fragments that are not a target.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Sequence

MODES: tuple[str, ...] = ("box", "point")
GRID = 1000
NONE_TEXT = "none"
_NUMBER = re.compile(r"\d(?:\s*\d)*")
_SEGMENT = re.compile(r"[^;]+")


@dataclass(frozen=True)
class ParsedTarget:
    """One target found in a text: grid coordinates and the character span it came from."""

    grid: tuple[int, ...]
    start: int
    end: int


def _check_mode(mode: str) -> int:
    if mode not in MODES:
        raise ValueError(f"mode must be one of {list(MODES)}, got {mode!r}")
    return 4 if mode == "box" else 2


def _to_grid(value: float, size: float) -> int:
    """A pixel coordinate (0..size) to the nearest grid integer (0..GRID-1)."""
    if not math.isfinite(value) or size <= 0:
        return 0
    return int(min(GRID - 1, max(0, round(value / size * (GRID - 1)))))


def _from_grid(q: int, size: float) -> float:
    return q / (GRID - 1) * size


class BoxCodec:
    """Encode boxes/points to target text and parse model output back to pixels."""

    grid = GRID
    none_text = NONE_TEXT

    @staticmethod
    def prompt(expression: str, mode: str = "box") -> str:
        """The text prompt that asks for a box or a point for `expression`."""
        _check_mode(mode)
        return f"{mode}: {' '.join(expression.split())}"

    @staticmethod
    def to_grid(targets: Sequence[Sequence[float]], width: float, height: float, mode: str = "box") -> list[tuple[int, ...]]:
        """Pixel boxes/points to grid tuples in canonical order (box corners ordered, sorted by x1 then y1)."""
        n = _check_mode(mode)
        out = []
        for t in targets:
            if len(t) != n:
                raise ValueError(f"a {mode} has {n} coordinates, got {list(t)}")
            xs = [_to_grid(float(v), width) for v in t[0::2]]
            ys = [_to_grid(float(v), height) for v in t[1::2]]
            if mode == "box":
                x1, x2 = sorted(xs)
                y1, y2 = sorted(ys)
                out.append((x1, y1, x2, y2))
            else:
                out.append((xs[0], ys[0]))
        return sorted(set(out))

    @classmethod
    def encode(cls, targets: Sequence[Sequence[float]], width: float, height: float, mode: str = "box") -> str:
        """Target text for pixel boxes ``[x1,y1,x2,y2]`` or points ``[x,y]`` of a `width` x `height` image."""
        grid = cls.to_grid(targets, width, height, mode)
        if not grid:
            return NONE_TEXT
        return ";".join(",".join(str(v) for v in g) for g in grid)

    @staticmethod
    def parse(text: str, mode: str = "box") -> list[ParsedTarget]:
        """Targets found in `text` as grid tuples with their character spans; never raises on any text.

        A ``;``-separated segment counts when it holds at least the needed number of
        integers (extra ones are ignored); numbers above the grid are clamped; boxes get
        ordered corners; a target repeated later in the text is dropped.
        """
        n = _check_mode(mode)
        if not isinstance(text, str):
            return []
        found: list[ParsedTarget] = []
        seen: set[tuple[int, ...]] = set()
        for seg in _SEGMENT.finditer(text):
            nums = list(_NUMBER.finditer(seg.group()))
            if len(nums) < n:
                continue
            values = []
            for m in nums[:n]:
                digits = "".join(m.group().split())
                values.append(GRID - 1 if len(digits) > 4 else min(GRID - 1, int(digits)))
            if mode == "box":
                x1, x2 = sorted(values[0::2])
                y1, y2 = sorted(values[1::2])
                grid = (x1, y1, x2, y2)
            else:
                grid = (values[0], values[1])
            if grid in seen:
                continue
            seen.add(grid)
            start = seg.start() + nums[0].start()
            end = seg.start() + nums[n - 1].end()
            found.append(ParsedTarget(grid, start, end))
        return found

    @staticmethod
    def grid_to_pixels(grid: Sequence[int], width: float, height: float) -> list[float]:
        """Grid coordinates back to pixels of a `width` x `height` image."""
        return [_from_grid(q, width if i % 2 == 0 else height) for i, q in enumerate(grid)]

    @classmethod
    def decode(cls, text: str, width: float, height: float, mode: str = "box") -> list[list[float]]:
        """Pixel boxes/points parsed from model text; ``none`` or garbage gives ``[]``; never raises."""
        return [cls.grid_to_pixels(t.grid, width, height) for t in cls.parse(text, mode)]
