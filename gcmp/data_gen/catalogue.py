"""The asset catalogue: colors, textures, sizes and assets, loaded from YAML.

The built-in catalogue is `assets/catalogue.yaml` (its header documents the part
format). Users add assets, colors or table textures in their own YAML files,
passed as `Catalogue.load(extra=[path, ...])`; a user asset may use a mesh file
(OBJ or STL, relative to its YAML file). Everything is validated when loaded, with
errors naming the file and the entry; no name may be two concepts (a shape, a
category, a fact: `lexicon.check_concepts`). All mappings are sorted by name, so
nothing depends on file order or hash seeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from gcmp.data_gen import meshes
from gcmp.data_gen.lexicon import check_concepts
from gcmp.data_gen.meshes import MeshData
from gcmp.data_gen.textures import PATTERNS
from gcmp.errors import ConfigError, GcmpError

BUILTIN_PATH = Path(__file__).parent / "assets" / "catalogue.yaml"
PLAIN = "plain"
GEOMETRIES = ("box", "cylinder", "sphere", "extrude", "lathe", "tube", "file")
_PART_KEYS = {"pos", "euler", "color", "scale"}
_ASSET_KEYS = {"kind", "shape", "category", "facts", "colors", "textures", "parts"}


@dataclass(frozen=True)
class Part:
    """One piece of an asset's geometry, as written in the catalogue."""

    geometry: str  # one of GEOMETRIES
    params: Any  # the geometry's parameters from YAML (a file part: its resolved Path)
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: str | None = None  # a fixed color name; None = the object's sampled color
    scale: float = 1.0


@dataclass(frozen=True)
class Asset:
    """A catalogue entry: what an object is, what it may look like, and its geometry."""

    name: str
    kind: str  # "shape" or "object"
    shape: str  # the shape word (for everyday objects, the noun)
    category: str
    facts: tuple[str, ...]
    colors: tuple[str, ...]
    textures: tuple[str, ...]
    parts: tuple[Part, ...]
    source: str  # the YAML file that defined it
    footprint: float = 0.0  # radius of the footprint disc at scale 1 (m)
    height: float = 0.0  # at scale 1 (m)


@dataclass
class Catalogue:
    """Colors, textures, sizes and assets; see the module docstring."""

    assets: dict[str, Asset]
    colors: dict[str, tuple[float, float, float]]
    textures: list[str]  # every object texture, "plain" first
    sizes: dict[str, float]
    table_textures: dict[str, dict[str, Any]]  # name -> {pattern, dark, light}
    _meshes: dict[str, tuple[tuple[MeshData, str | None], ...]] = field(default_factory=dict, repr=False)

    @classmethod
    def load(cls, extra: Sequence[str | Path] = ()) -> Catalogue:
        """The built-in catalogue plus the assets, colors and table textures of each `extra` YAML file."""
        raw: dict[str, dict[str, tuple[Any, Path]]] = {"assets": {}, "colors": {}, "table_textures": {}}
        sizes: dict[str, float] = {}
        textures: list[str] = []
        for path in [BUILTIN_PATH, *[Path(p) for p in extra]]:
            data = _read(path)
            unknown = sorted(set(data) - {"assets", "colors", "sizes", "textures", "table_textures"})
            if unknown:
                raise ConfigError(f"{path}: unknown top-level key '{unknown[0]}'")
            for section in raw:
                entries = data.get(section) or {}
                if not isinstance(entries, dict):
                    raise ConfigError(f"{path}: '{section}' must be a mapping of name -> entry")
                for name, entry in entries.items():
                    if name in raw[section]:
                        raise ConfigError(f"{path}: {section[:-1]} '{name}' is already defined in {raw[section][name][1]}")
                    raw[section][str(name)] = (entry, path)
            if "sizes" in data:
                sizes.update(_sizes(data["sizes"], path))
            if "textures" in data:
                textures += [t for t in _texture_list(data["textures"], path) if t not in textures]
        colors = {name: _color(name, value, path) for name, (value, path) in sorted(raw["colors"].items())}
        if not colors:
            raise ConfigError(f"{BUILTIN_PATH}: the catalogue defines no colors")
        table = {name: _table_texture(name, value, path) for name, (value, path) in sorted(raw["table_textures"].items())}
        all_textures = [PLAIN, *sorted(textures)]
        defined = {name: _asset(name, entry, path, colors, all_textures) for name, (entry, path) in raw["assets"].items()}
        if not defined:
            raise ConfigError(f"{BUILTIN_PATH}: the catalogue defines no assets")
        check_concepts(defined.values())  # in file order: the error names the entry that clashes
        assets = dict(sorted(defined.items()))
        catalogue = cls(assets=assets, colors=colors, textures=all_textures, sizes=dict(sorted(sizes.items())), table_textures=table)
        for name, asset in assets.items():
            parts = catalogue.meshes(name)
            verts = np.concatenate([m.vertices for m, _ in parts])
            catalogue.assets[name] = _with_extent(asset, verts)
        return catalogue

    def meshes(self, name: str, scale: float = 1.0) -> tuple[tuple[MeshData, str | None], ...]:
        """The asset's geometry as meshes grouped by color (None = the sampled color), at `scale`.

        The footprint centre is at x = y = 0 and the bottom at z = 0.
        """
        if name not in self._meshes:
            self._meshes[name] = _build_meshes(self.assets[name])
        return tuple((m.scaled(scale), color) for m, color in self._meshes[name])

    def part_meshes(self, name: str, scale: float = 1.0) -> tuple[MeshData, ...]:
        """Each part of the asset as its own mesh, placed as in `meshes` (for per-part collision,
        e.g. the walls of a hollow shape whose convex hull would be solid)."""
        parts, shift = _placed_parts(self.assets[name])
        return tuple(m.transformed(shift).scaled(scale) for m in parts)

    def size_of(self, name: str, size: str) -> float:
        """Footprint radius (m) of asset `name` at size `size`."""
        return self.assets[name].footprint * self.sizes[size]


class _UniqueKeyLoader(yaml.SafeLoader):
    """A YAML loader that rejects a key given twice in one mapping (PyYAML keeps the last)."""

    def construct_mapping(self, node, deep=False):
        keys = [self.construct_object(k, deep=deep) for k, _ in node.value]
        for i, key in enumerate(keys):
            if key in keys[:i]:
                raise yaml.constructor.ConstructorError(None, None, f"duplicate name '{key}'", node.start_mark)
        return super().construct_mapping(node, deep)


def _read(path: Path) -> dict:
    if not path.is_file():
        raise ConfigError(f"catalogue file not found: {path}")
    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=_UniqueKeyLoader) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def _numbers(value: Any, count: int | None, where: str) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or (count is not None and len(value) != count):
        raise ConfigError(f"{where}: expected a list of {count or 'some'} numbers, got {value!r}")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ConfigError(f"{where}: expected numbers, got {value!r}")
    return tuple(float(v) for v in value)


def _color(name: str, value: Any, path: Path) -> tuple[float, float, float]:
    rgb = _numbers(value, 3, f"{path}: color '{name}'")
    if not all(0.0 <= c <= 1.0 for c in rgb):
        raise ConfigError(f"{path}: color '{name}': RGB values must lie in [0, 1], got {list(rgb)}")
    return rgb  # type: ignore[return-value]


def _sizes(value: Any, path: Path) -> dict[str, float]:
    if not isinstance(value, dict) or not value:
        raise ConfigError(f"{path}: 'sizes' must be a non-empty mapping of name -> scale factor")
    out = {}
    for name, factor in value.items():
        if isinstance(factor, bool) or not isinstance(factor, (int, float)) or factor <= 0:
            raise ConfigError(f"{path}: size '{name}': expected a positive scale factor, got {factor!r}")
        out[str(name)] = float(factor)
    return out


def _texture_list(value: Any, path: Path) -> list[str]:
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{path}: 'textures' must be a non-empty list of pattern names")
    for name in value:
        if name not in PATTERNS:
            raise ConfigError(f"{path}: texture '{name}' is not a known pattern ({', '.join(sorted(PATTERNS))})")
    return [str(v) for v in value]


def _table_texture(name: str, value: Any, path: Path) -> dict[str, Any]:
    where = f"{path}: table texture '{name}'"
    if not isinstance(value, dict) or sorted(value) != ["dark", "light", "pattern"]:
        raise ConfigError(f"{where}: expected {{pattern, dark, light}}, got {value!r}")
    if value["pattern"] not in PATTERNS:
        raise ConfigError(f"{where}: unknown pattern '{value['pattern']}' ({', '.join(sorted(PATTERNS))})")
    return {"pattern": value["pattern"], "dark": _numbers(value["dark"], 3, where), "light": _numbers(value["light"], 3, where)}


def _name_list(value: Any, known: Sequence[str], what: str, where: str) -> tuple[str, ...]:
    if value == "all":
        return tuple(known)
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where}: '{what}' must be a non-empty list (or 'all')")
    for name in value:
        if name not in known:
            raise ConfigError(f"{where}: unknown {what[:-1]} '{name}' (known: {', '.join(known)})")
    if len(set(value)) != len(value):
        raise ConfigError(f"{where}: '{what}' lists a name twice")
    return tuple(str(v) for v in value)


def _asset(name: str, entry: Any, path: Path, colors: dict, textures: list[str]) -> Asset:
    where = f"{path}: asset '{name}'"
    if not isinstance(entry, dict):
        raise ConfigError(f"{where}: expected a mapping")
    unknown = sorted(set(entry) - _ASSET_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key '{unknown[0]}' (known: {', '.join(sorted(_ASSET_KEYS))})")
    kind = entry.get("kind", "object")
    if kind not in ("shape", "object"):
        raise ConfigError(f"{where}: kind must be 'shape' or 'object', got {kind!r}")
    category = entry.get("category", "shape" if kind == "shape" else None)
    if not isinstance(category, str) or not category:
        raise ConfigError(f"{where}: an everyday object needs a 'category' (fruit, tool, container, ...)")
    facts = entry.get("facts", [])
    if not isinstance(facts, list) or not all(isinstance(f, str) and f for f in facts):
        raise ConfigError(f"{where}: 'facts' must be a list of fact ids")
    parts = entry.get("parts")
    if not isinstance(parts, list) or not parts:
        raise ConfigError(f"{where}: 'parts' must be a non-empty list")
    return Asset(
        name=name,
        kind=kind,
        shape=str(entry.get("shape", name.replace("_", " "))),
        category=category,
        facts=tuple(sorted(facts)),
        colors=_name_list(entry.get("colors", "all"), list(colors), "colors", where),
        textures=_name_list(entry.get("textures", "all"), textures, "textures", where),
        parts=tuple(_part(p, f"{where} part {i}", path, colors) for i, p in enumerate(parts)),
        source=str(path),
    )


def _part(entry: Any, where: str, path: Path, colors: dict) -> Part:
    if not isinstance(entry, dict):
        raise ConfigError(f"{where}: expected a mapping")
    geometry = [k for k in entry if k in GEOMETRIES]
    unknown = sorted(set(entry) - set(GEOMETRIES) - _PART_KEYS)
    if unknown or len(geometry) != 1:
        raise ConfigError(f"{where}: needs exactly one of {', '.join(GEOMETRIES)} (plus pos, euler, color, scale)")
    kind = geometry[0]
    params = entry[kind]
    if kind == "file":
        params = (path.parent / str(params)).resolve()
    color = entry.get("color")
    if color is not None and color not in colors:
        raise ConfigError(f"{where}: unknown color '{color}' (known: {', '.join(colors)})")
    scale = entry.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or scale <= 0:
        raise ConfigError(f"{where}: 'scale' must be a positive number")
    return Part(
        geometry=kind,
        params=params,
        pos=_numbers(entry.get("pos", [0, 0, 0]), 3, f"{where} pos"),  # type: ignore[arg-type]
        euler=_numbers(entry.get("euler", [0, 0, 0]), 3, f"{where} euler"),  # type: ignore[arg-type]
        color=color,
        scale=float(scale),
    )


def _polygon(spec: Any) -> np.ndarray:
    if not isinstance(spec, dict) or len(spec) != 1:
        raise ValueError("polygon must be one of regular, star, heart, cross, arch, points")
    (kind, p), = spec.items()
    if kind == "points":
        return np.asarray(p, float)
    makers = {
        "regular": lambda p: meshes.regular_polygon(int(p["sides"]), p["radius"], p.get("rotation", 90.0)),
        "star": lambda p: meshes.star_polygon(int(p["points"]), p["outer"], p["inner"]),
        "heart": lambda p: meshes.heart_polygon(p["size"]),
        "cross": lambda p: meshes.cross_polygon(p["arm"], p["half_width"]),
        "arch": lambda p: meshes.arch_polygon(p["width"], p["height"], p["radius"]),
    }
    if kind not in makers:
        raise ValueError(f"unknown polygon '{kind}'")
    return makers[kind](p)


def _part_mesh(part: Part) -> MeshData:
    p = part.params
    if part.geometry == "file":
        return meshes.load_mesh_file(p)
    if part.geometry == "box":
        return meshes.box(p)
    if part.geometry == "cylinder":
        return meshes.cylinder(p["radius"], p["half_height"])
    if part.geometry == "sphere":
        return meshes.sphere(p["radius"])
    if part.geometry == "extrude":
        return meshes.extrude(_polygon(p["polygon"]), p["height"])
    if part.geometry == "lathe":
        return meshes.lathe(p["profile"], int(p.get("segments", 32)), bool(p.get("smooth", False)))
    return meshes.tube(p["path"], p["radius"])


def _placed_parts(asset: Asset) -> tuple[list[MeshData], tuple[float, float, float]]:
    """Each part's mesh at its pose, and the shift that re-centres the asset (footprint centre,
    bottom at z = 0)."""
    placed = []
    for i, part in enumerate(asset.parts):
        try:
            placed.append(_part_mesh(part).scaled(part.scale).transformed(part.pos, part.euler))
        except GcmpError as exc:
            raise GcmpError(f"{asset.source}: asset '{asset.name}' part {i}: {exc}") from None
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ConfigError(f"{asset.source}: asset '{asset.name}' part {i} ({part.geometry}): bad parameters ({exc!r})") from None
    verts = np.concatenate([m.vertices for m in placed])
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    return placed, (-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2])


def _build_meshes(asset: Asset) -> tuple[tuple[MeshData, str | None], ...]:
    """Part meshes placed, merged per color role, then re-centred (footprint centre, bottom at z = 0)."""
    parts, shift = _placed_parts(asset)
    placed: dict[str | None, list[MeshData]] = {}
    for part, mesh in zip(asset.parts, parts):
        placed.setdefault(part.color, []).append(mesh)
    # Sampled color first, then fixed colors by name: a stable order of geoms.
    roles = sorted(placed, key=lambda c: (c is not None, c or ""))
    return tuple((meshes.merge(placed[r]).transformed(shift), r) for r in roles)


def _with_extent(asset: Asset, verts: np.ndarray) -> Asset:
    footprint = float(np.max(np.hypot(verts[:, 0], verts[:, 1])))
    height = float(verts[:, 2].max())
    if not (math.isfinite(footprint) and footprint > 1e-4 and height > 1e-4):
        raise ConfigError(f"{asset.source}: asset '{asset.name}' has no volume (footprint {footprint}, height {height})")
    return Asset(**{**asset.__dict__, "footprint": footprint, "height": height})
