"""Procedural textures as numpy images.

Object textures are gray patterns (values in [~0.3, 1]): MuJoCo multiplies them by
the object's color, so "red stripes" are red and dark-red stripes whatever the
color. Table textures are the same patterns mapped between two RGB tints. Every
image is a pure function of its name and size (fixed seeds), so the renderer is
deterministic.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

_LOW = 0.32  # darkest value of an object pattern: dark enough to see, light enough to keep the color


def _grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    t = (np.arange(size) + 0.5) / size
    return np.meshgrid(t, t, indexing="xy")


def _value_noise(size: int, cells: int, rng: np.random.Generator) -> np.ndarray:
    """Smooth periodic noise in [0, 1] (bilinear interpolation of a random lattice)."""
    lattice = rng.random((cells, cells))
    x, y = _grid(size)
    gx, gy = x * cells, y * cells
    x0, y0 = np.floor(gx).astype(int) % cells, np.floor(gy).astype(int) % cells
    x1, y1 = (x0 + 1) % cells, (y0 + 1) % cells
    fx, fy = gx - np.floor(gx), gy - np.floor(gy)
    fx, fy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
    top = lattice[y0, x0] * (1 - fx) + lattice[y0, x1] * fx
    bottom = lattice[y1, x0] * (1 - fx) + lattice[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def _stripes(size: int, rng: np.random.Generator) -> np.ndarray:
    x, y = _grid(size)
    return (np.sin(2 * math.pi * 3 * (x + y)) > 0).astype(float)


def _polka_dot(size: int, rng: np.random.Generator) -> np.ndarray:
    x, y = _grid(size)
    n = 4
    dx, dy = (x * n) % 1 - 0.5, (y * n) % 1 - 0.5
    return (dx * dx + dy * dy > 0.28**2).astype(float)


def _checker(size: int, rng: np.random.Generator) -> np.ndarray:
    x, y = _grid(size)
    n = 4
    return ((np.floor(x * n) + np.floor(y * n)) % 2).astype(float)


def _swirl(size: int, rng: np.random.Generator) -> np.ndarray:
    x, y = _grid(size)
    dx, dy = x - 0.5, y - 0.5
    r, a = np.hypot(dx, dy), np.arctan2(dy, dx)
    return 0.5 + 0.5 * np.sin(4 * a + 30 * r)


def _wood(size: int, rng: np.random.Generator) -> np.ndarray:
    x, y = _grid(size)
    noise = _value_noise(size, 6, rng)
    grain = np.sin(2 * math.pi * (6 * y + 1.5 * noise + 0.3 * np.sin(2 * math.pi * x)))
    fine = _value_noise(size, 48, rng)
    return np.clip(0.55 + 0.35 * grain + 0.2 * (fine - 0.5), 0, 1)


def _granite(size: int, rng: np.random.Generator) -> np.ndarray:
    speckle = rng.random((size, size))
    base = 0.5 * _value_noise(size, 16, rng) + 0.5 * _value_noise(size, 64, rng)
    dark = speckle < 0.12
    light = speckle > 0.9
    return np.clip(np.where(dark, 0.1, np.where(light, 1.0, 0.35 + 0.6 * base)), 0, 1)


def _zigzag(size: int, rng: np.random.Generator) -> np.ndarray:
    x, y = _grid(size)
    tri = np.abs((x * 4) % 1 - 0.5)
    return (np.sin(2 * math.pi * 4 * (y + 0.5 * tri)) > 0).astype(float)


PATTERNS: dict[str, Callable[[int, np.random.Generator], np.ndarray]] = {
    "checker": _checker,
    "granite": _granite,
    "polka_dot": _polka_dot,
    "stripes": _stripes,
    "swirl": _swirl,
    "wood": _wood,
    "zigzag": _zigzag,
}


def pattern(name: str, size: int = 256) -> np.ndarray:
    """The pattern `name` as a (size, size) float array in [0, 1]."""
    if name not in PATTERNS:
        raise KeyError(f"unknown texture pattern '{name}' (known: {', '.join(sorted(PATTERNS))})")
    seed = sum(ord(c) * 31**i for i, c in enumerate(name)) % (2**32)
    return PATTERNS[name](size, np.random.default_rng(seed))


def object_texture(name: str, size: int = 256) -> np.ndarray:
    """A gray (size, size, 3) uint8 image that the object's color multiplies."""
    value = _LOW + (1 - _LOW) * pattern(name, size)
    gray = np.round(255 * value).astype(np.uint8)
    return np.repeat(gray[:, :, None], 3, axis=2)


def tinted_texture(name: str, dark: Sequence[float], light: Sequence[float], size: int = 512) -> np.ndarray:
    """The pattern mapped from RGB `dark` (0) to RGB `light` (1), as a (size, size, 3) uint8 image."""
    p = pattern(name, size)[:, :, None]
    rgb = np.asarray(dark, float) * (1 - p) + np.asarray(light, float) * p
    return np.round(255 * np.clip(rgb, 0, 1)).astype(np.uint8)
