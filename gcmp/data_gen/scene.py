"""Scene sampling: which objects, where, and the camera, light and table of a scene.

`sample_scene(cfg, catalogue, pool, rng)` is pure numpy (no MuJoCo): it draws the
object count, assets, colors, textures and sizes from an `AssetPool`, places the
objects on the table without overlap (rejection sampling on footprint discs with
clearance; after `placement_retries` failures for one object the whole scene is
re-sampled, up to `scene_resamples` times), and draws camera, lighting and table
texture within the configured ranges. The result, a `SceneSpec`, is everything the
renderer needs; the same spec always renders the same image.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from gcmp.config import config_error
from gcmp.data_gen.catalogue import PLAIN, Catalogue

# Discs dropped one by one at random places jam at 54.7% coverage (random sequential adsorption),
# far below the densest packing (90.7%): the most objects the sampler can place.
_PACKING_DENSITY = 0.547


@dataclass
class CameraRanges:
    """Camera pose ranges. The camera looks at the table centre (plus jitter) from `distance`.

    Args:
        distance: range of camera-to-target distance (m).
        elevation_deg: range of the camera's elevation above the table plane.
        azimuth_deg: mean azimuth of the camera around the table (-90: on the -y side, looking +y).
        azimuth_jitter_deg: azimuth is drawn within +- this of `azimuth_deg`.
        lookat_jitter: the target point moves within +- this on x and y (m).
        fovy_deg: range of the vertical field of view.
    """

    distance: tuple[float, float] = (0.55, 0.68)
    elevation_deg: tuple[float, float] = (50.0, 72.0)
    azimuth_deg: float = -90.0
    azimuth_jitter_deg: float = 15.0
    lookat_jitter: float = 0.02
    fovy_deg: tuple[float, float] = (40.0, 46.0)

    def validate(self) -> None:
        for key in ("distance", "elevation_deg", "fovy_deg"):
            lo, hi = getattr(self, key)
            if not lo <= hi:
                raise config_error(f"scene.camera.{key}", f"range [{lo}, {hi}] is empty")
        if not 0 < self.distance[0]:
            raise config_error("scene.camera.distance", "must be positive")
        if not (0 < self.elevation_deg[0] and self.elevation_deg[1] < 90):
            raise config_error("scene.camera.elevation_deg", "must lie in (0, 90) degrees")
        if not (1 <= self.fovy_deg[0] and self.fovy_deg[1] <= 150):
            raise config_error("scene.camera.fovy_deg", "must lie in [1, 150] degrees")


@dataclass
class LightRanges:
    """Ranges of the one shadow-casting spot light (placed `distance` from the table centre) and ambient light.

    Args:
        azimuth_deg: range of the light's azimuth around the table.
        elevation_deg: range of the light's elevation.
        diffuse: range of the light's diffuse intensity (gray level).
        ambient: range of the ambient light intensity.
        distance: distance of the light from the table centre (m).
    """

    azimuth_deg: tuple[float, float] = (-180.0, 180.0)
    elevation_deg: tuple[float, float] = (50.0, 80.0)
    diffuse: tuple[float, float] = (0.55, 0.8)
    ambient: tuple[float, float] = (0.25, 0.4)
    distance: float = 1.6

    def validate(self) -> None:
        for key in ("azimuth_deg", "elevation_deg", "diffuse", "ambient"):
            lo, hi = getattr(self, key)
            if not lo <= hi:
                raise config_error(f"scene.light.{key}", f"range [{lo}, {hi}] is empty")
        if not (0 < self.elevation_deg[0] and self.elevation_deg[1] <= 90):
            raise config_error("scene.light.elevation_deg", "must lie in (0, 90] degrees")
        if self.diffuse[0] < 0 or self.ambient[0] < 0:
            raise config_error("scene.light", "intensities must be >= 0")
        if self.distance <= 0:
            raise config_error("scene.light.distance", "must be positive")


@dataclass
class SceneConfig:
    """How scenes are sampled.

    Args:
        min_objects: fewest objects in a scene.
        max_objects: most objects in a scene. The count is drawn uniformly from
            [min_objects, max_objects]; when the drawn objects cannot be placed the scene is drawn
            again with a new count, so counts that rarely fit (many large objects) come out less
            often than uniform. More than fit of the smallest objects is an error.
        table_size: width (x) and depth (y) of the table top (m).
        placement_area: width and depth of the centred region objects are placed in (m).
        clearance: smallest gap between two objects' footprint discs (m).
        placement_retries: tries to place one object before the scene is re-sampled.
        scene_resamples: re-sampled scenes before giving up with an error.
        texture_prob: probability that an object takes a texture other than plain.
        sizes: size names (from the catalogue) objects are drawn from.
        size_twins: probability that a scene's last drawn object is replaced by a copy of another
            of its objects (asset, color, texture) in another size, so that "the small star" has
            something to tell apart (0: never, and no random draw is spent on it). A pool's
            `must_include` object is put in afterwards and may take the twin's place.
        table_textures: table texture names (from the catalogue) to draw from.
        drop_height: objects start this far above the table before settling (m).
        settle_steps: physics steps (2 ms each) to let objects settle.
        camera: camera pose ranges.
        light: lighting ranges.
    """

    min_objects: int = 3
    max_objects: int = 8
    table_size: tuple[float, float] = (2.0, 2.0)
    placement_area: tuple[float, float] = (0.36, 0.27)
    clearance: float = 0.012
    placement_retries: int = 60
    scene_resamples: int = 20
    texture_prob: float = 0.3
    sizes: list[str] = field(default_factory=lambda: ["small", "large"])
    size_twins: float = 0.0
    table_textures: list[str] = field(default_factory=lambda: ["checker", "dark_wood", "granite", "light_wood", "linen", "slate"])
    drop_height: float = 0.003
    settle_steps: int = 60
    camera: CameraRanges = field(default_factory=CameraRanges)
    light: LightRanges = field(default_factory=LightRanges)

    def validate(self) -> None:
        """Checks that need no catalogue; see `check_scene_setup` for the rest."""
        if self.min_objects < 1:
            raise config_error("scene.min_objects", "must be at least 1")
        if self.max_objects < self.min_objects:
            raise config_error("scene.max_objects", f"must be >= scene.min_objects ({self.min_objects})")
        for key in ("table_size", "placement_area"):
            if min(getattr(self, key)) <= 0:
                raise config_error(f"scene.{key}", "must be positive")
        if any(a > t for a, t in zip(self.placement_area, self.table_size)):
            raise config_error("scene.placement_area", f"must fit on the table ({list(self.table_size)})")
        if self.clearance < 0:
            raise config_error("scene.clearance", "must be >= 0")
        if self.placement_retries < 1:
            raise config_error("scene.placement_retries", "must be at least 1")
        if self.scene_resamples < 1:
            raise config_error("scene.scene_resamples", "must be at least 1")
        if not 0 <= self.texture_prob <= 1:
            raise config_error("scene.texture_prob", "must lie in [0, 1]")
        if not self.sizes:
            raise config_error("scene.sizes", "must not be empty")
        if not 0 <= self.size_twins <= 1:
            raise config_error("scene.size_twins", f"is a probability in [0, 1], got {self.size_twins}")
        if not self.table_textures:
            raise config_error("scene.table_textures", "must not be empty")
        if self.drop_height < 0 or self.settle_steps < 0:
            raise config_error("scene.settle_steps", "drop_height and settle_steps must be >= 0")
        self.camera.validate()
        self.light.validate()


@dataclass
class AssetPool:
    """Which assets and colors a scene may use (train and held-out splits differ here).

    Args:
        assets: asset names to draw from (None: every catalogue asset).
        colors: color names to draw from (None: every catalogue color).
        forbidden: (asset, color) pairs never drawn (held-out combinations).
        must_include: (asset, color or None) pairs of which one is put in every scene
            (a held-out combination or object); they override `forbidden`.
    """

    assets: list[str] | None = None
    colors: list[str] | None = None
    forbidden: list[tuple[str, str]] = field(default_factory=list)
    must_include: list[tuple[str, str | None]] = field(default_factory=list)


@dataclass(frozen=True)
class ObjectSpec:
    """One object to place: its look and its pose on the table (before settling)."""

    asset: str
    color: str
    texture: str
    size: str
    x: float
    y: float
    yaw: float  # radians


@dataclass(frozen=True)
class CameraSpec:
    """Camera pose: looks at `target` from `distance` at `azimuth`/`elevation` (degrees)."""

    distance: float
    elevation: float
    azimuth: float
    target: tuple[float, float, float]
    fovy: float

    @property
    def eye(self) -> tuple[float, float, float]:
        """Camera centre in the world frame."""
        el, az = math.radians(self.elevation), math.radians(self.azimuth)
        d = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        return tuple(t + self.distance * c for t, c in zip(self.target, d))  # type: ignore[return-value]


@dataclass(frozen=True)
class LightSpec:
    """The spot light (direction from the table centre towards the light) and ambient level."""

    azimuth: float
    elevation: float
    distance: float
    diffuse: float
    ambient: float

    @property
    def position(self) -> tuple[float, float, float]:
        el, az = math.radians(self.elevation), math.radians(self.azimuth)
        return (
            self.distance * math.cos(el) * math.cos(az),
            self.distance * math.cos(el) * math.sin(az),
            self.distance * math.sin(el),
        )


@dataclass(frozen=True)
class SceneSpec:
    """Everything the renderer needs to build, settle and render one scene."""

    objects: tuple[ObjectSpec, ...]
    camera: CameraSpec
    light: LightSpec
    table_texture: str
    table_size: tuple[float, float]
    drop_height: float
    settle_steps: int

    def to_dict(self) -> dict:
        """Plain JSON-ready form."""
        return asdict(self)


def _pool_choices(catalogue: Catalogue, pool: AssetPool) -> list[tuple[str, tuple[str, ...]]]:
    """(asset, allowed colors) for every asset the pool can draw, sorted by asset name."""
    for key in ("assets", "colors"):
        if getattr(pool, key) is not None and not getattr(pool, key):
            raise config_error(f"pool.{key}", "is an empty list (leave it out to allow every catalogue entry)")
    for i, name in enumerate(pool.assets or ()):
        if name not in catalogue.assets:
            raise config_error(f"pool.assets[{i}]", f"unknown asset '{name}'")
    for i, name in enumerate(pool.colors or ()):
        if name not in catalogue.colors:
            raise config_error(f"pool.colors[{i}]", f"unknown color '{name}'")
    names = sorted(set(pool.assets)) if pool.assets is not None else sorted(catalogue.assets)
    colors = set(pool.colors) if pool.colors is not None else set(catalogue.colors)
    forbidden = {tuple(p) for p in pool.forbidden}
    choices = []
    for name in names:
        allowed = tuple(c for c in catalogue.assets[name].colors if c in colors and (name, c) not in forbidden)
        if allowed:
            choices.append((name, allowed))
    if not choices:
        raise config_error("pool.colors", "no asset of the pool can take any allowed color (empty color list?)")
    return choices


def check_scene_setup(cfg: SceneConfig, catalogue: Catalogue, pool: AssetPool) -> None:
    """Raise `ConfigError` for names the catalogue lacks or object counts that cannot fit."""
    cfg.validate()
    for i, size in enumerate(cfg.sizes):
        if size not in catalogue.sizes:
            raise config_error(f"scene.sizes[{i}]", f"unknown size '{size}' (known: {', '.join(catalogue.sizes)})")
    for i, tex in enumerate(cfg.table_textures):
        if tex not in catalogue.table_textures:
            raise config_error(f"scene.table_textures[{i}]", f"unknown table texture '{tex}' (known: {', '.join(catalogue.table_textures)})")
    for i, (asset, color) in enumerate(pool.must_include):
        if asset not in catalogue.assets:
            raise config_error(f"pool.must_include[{i}]", f"unknown asset '{asset}'")
        if color is not None and color not in catalogue.assets[asset].colors:
            raise config_error(f"pool.must_include[{i}]", f"asset '{asset}' cannot take color '{color}'")
    choices = _pool_choices(catalogue, pool)
    smallest = min(catalogue.sizes[s] for s in cfg.sizes)
    radius = min(catalogue.assets[a].footprint for a, _ in choices) * smallest
    width, depth = cfg.placement_area
    if 2 * radius > min(width, depth):
        raise config_error("scene.placement_area", f"{width} x {depth} m cannot hold even the smallest object ({2 * radius:.3f} m across)")
    disc = math.pi * (radius + cfg.clearance / 2) ** 2
    fit = int(width * depth * _PACKING_DENSITY / disc)
    if cfg.max_objects > fit:
        raise config_error("scene.max_objects", f"{cfg.max_objects} objects cannot fit on a {width} x {depth} m placement area (at most {fit} of the smallest, placed one by one at random)")


def _draw_object(catalogue, cfg, rng, asset: str, colors: tuple[str, ...]) -> tuple[str, str, str, str]:
    color = colors[rng.integers(len(colors))]
    textured = [t for t in catalogue.assets[asset].textures if t != PLAIN]
    if textured and rng.random() < cfg.texture_prob:
        texture = textured[rng.integers(len(textured))]
    else:
        texture = PLAIN if PLAIN in catalogue.assets[asset].textures else textured[rng.integers(len(textured))]
    size = cfg.sizes[rng.integers(len(cfg.sizes))]
    return asset, color, texture, size


def _place(radii: list[float], cfg: SceneConfig, rng: np.random.Generator) -> list[tuple[float, float]] | None:
    """Rejection-sample disc centres inside the placement area; None when one disc does not fit."""
    placed: list[tuple[float, float, float]] = []
    for r in radii:
        hx, hy = cfg.placement_area[0] / 2 - r, cfg.placement_area[1] / 2 - r
        for _ in range(cfg.placement_retries):
            x, y = rng.uniform(-hx, hx), rng.uniform(-hy, hy)
            if all(math.hypot(x - px, y - py) >= r + pr + cfg.clearance for px, py, pr in placed):
                placed.append((x, y, r))
                break
        else:
            return None
    return [(x, y) for x, y, _ in placed]


def sample_scene(cfg: SceneConfig, catalogue: Catalogue, pool: AssetPool, rng: np.random.Generator) -> SceneSpec:
    """Draw one scene; see the module docstring. Raises `ConfigError` if no placement works."""
    check_scene_setup(cfg, catalogue, pool)
    choices = _pool_choices(catalogue, pool)
    for _ in range(cfg.scene_resamples):
        count = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
        drawn = [_draw_object(catalogue, cfg, rng, *choices[rng.integers(len(choices))]) for _ in range(count)]
        if cfg.size_twins > 0 and count >= 2 and len(set(cfg.sizes)) >= 2 and rng.random() < cfg.size_twins:
            asset, color, texture, size = drawn[int(rng.integers(count - 1))]
            others = sorted(set(cfg.sizes) - {size})
            drawn[-1] = (asset, color, texture, others[int(rng.integers(len(others)))])
        if pool.must_include:
            asset, color = pool.must_include[rng.integers(len(pool.must_include))]
            colors = (color,) if color is not None else catalogue.assets[asset].colors
            drawn[rng.integers(count)] = _draw_object(catalogue, cfg, rng, asset, colors)
        radii = [catalogue.size_of(a, s) for a, _, _, s in drawn]
        xy = _place(radii, cfg, rng)
        if xy is not None:
            break
    else:
        raise config_error(
            "scene.max_objects",
            f"could not place {cfg.min_objects}..{cfg.max_objects} objects with clearance {cfg.clearance} m on a "
            f"{cfg.placement_area[0]} x {cfg.placement_area[1]} m area in {cfg.scene_resamples} tries; "
            "lower max_objects or enlarge scene.placement_area",
        )
    objects = tuple(
        ObjectSpec(asset=a, color=c, texture=t, size=s, x=float(x), y=float(y), yaw=float(rng.uniform(-math.pi, math.pi)))
        for (a, c, t, s), (x, y) in zip(drawn, xy)
    )
    cam = cfg.camera
    jitter = rng.uniform(-cam.lookat_jitter, cam.lookat_jitter, size=2)
    camera = CameraSpec(
        distance=float(rng.uniform(*cam.distance)),
        elevation=float(rng.uniform(*cam.elevation_deg)),
        azimuth=float(cam.azimuth_deg + rng.uniform(-cam.azimuth_jitter_deg, cam.azimuth_jitter_deg)),
        target=(float(jitter[0]), float(jitter[1]), 0.0),
        fovy=float(rng.uniform(*cam.fovy_deg)),
    )
    li = cfg.light
    light = LightSpec(
        azimuth=float(rng.uniform(*li.azimuth_deg)),
        elevation=float(rng.uniform(*li.elevation_deg)),
        distance=float(li.distance),
        diffuse=float(rng.uniform(*li.diffuse)),
        ambient=float(rng.uniform(*li.ambient)),
    )
    table = cfg.table_textures[rng.integers(len(cfg.table_textures))]
    return SceneSpec(
        objects=objects,
        camera=camera,
        light=light,
        table_texture=table,
        table_size=tuple(cfg.table_size),  # type: ignore[arg-type]
        drop_height=float(cfg.drop_height),
        settle_steps=int(cfg.settle_steps),
    )
