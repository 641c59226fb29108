"""Scene sampling: non-overlapping placement, pools, determinism and impossible configs."""

import dataclasses
import math

import numpy as np
import pytest

from gcmp.config import load_config
from gcmp.data_gen.scene import AssetPool, SceneConfig, sample_scene
from gcmp.errors import ConfigError


def _scenes(cfg, catalogue, pool, count=40, seed=0):
    return [sample_scene(cfg, catalogue, pool, np.random.default_rng([seed, i])) for i in range(count)]


def test_placements_never_overlap_and_stay_in_the_area(catalogue):
    cfg = SceneConfig(min_objects=6, max_objects=10, clearance=0.015)
    # 6..10 objects on 0.36 x 0.27 m is near the packing limit: about 2% of draws find no placement
    # in scene_resamples tries and raise (measured over 400 scenes); those are not scenes to check
    specs = []
    for i in range(40):
        try:
            specs.append(sample_scene(cfg, catalogue, AssetPool(), np.random.default_rng([0, i])))
        except ConfigError:
            pass
    assert len(specs) >= 37
    for spec in specs:
        assert cfg.min_objects <= len(spec.objects) <= cfg.max_objects
        radii = [catalogue.size_of(o.asset, o.size) for o in spec.objects]
        for i, (a, ra) in enumerate(zip(spec.objects, radii)):
            assert abs(a.x) + ra <= cfg.placement_area[0] / 2 + 1e-9
            assert abs(a.y) + ra <= cfg.placement_area[1] / 2 + 1e-9
            for b, rb in zip(spec.objects[i + 1:], radii[i + 1:]):
                assert math.hypot(a.x - b.x, a.y - b.y) >= ra + rb + cfg.clearance - 1e-9


def test_sampling_is_a_function_of_the_generator_seed(catalogue):
    cfg, pool = SceneConfig(), AssetPool()
    assert _scenes(cfg, catalogue, pool, 5, seed=3) == _scenes(cfg, catalogue, pool, 5, seed=3)
    assert _scenes(cfg, catalogue, pool, 5, seed=3) != _scenes(cfg, catalogue, pool, 5, seed=4)


def test_size_twins_give_a_scene_one_object_in_two_sizes_and_cost_no_draw_when_off(catalogue):
    def twins(spec):
        looks = [(o.asset, o.color, o.texture) for o in spec.objects]
        return any(looks.count(k) >= 2 and len({o.size for o in spec.objects if (o.asset, o.color, o.texture) == k}) >= 2
                   for k in looks)

    on, off, pool = SceneConfig(size_twins=1.0), SceneConfig(), AssetPool()
    assert all(twins(spec) for spec in _scenes(on, catalogue, pool))
    assert sum(twins(spec) for spec in _scenes(off, catalogue, pool)) <= 4  # a chance pair now and then
    # off, no random draw is spent: the first scene is the one drawn before the key existed
    first = sample_scene(off, catalogue, pool, np.random.default_rng([0, 0]))
    assert [(o.asset, o.color, o.texture, o.size, round(o.x, 4)) for o in first.objects] == [
        ("orange", "orange", "plain", "large", -0.1356), ("cup", "red", "stripes", "small", 0.0523),
        ("ring", "pink", "plain", "large", 0.1405), ("tray", "purple", "plain", "large", -0.0949),
        ("star", "cyan", "wood", "small", 0.0076), ("sphere", "orange", "plain", "small", -0.0046),
        ("screwdriver", "red", "plain", "small", 0.1169), ("letter_E", "black", "plain", "small", -0.0508)]
    half = _scenes(SceneConfig(size_twins=0.5), catalogue, pool, count=80)
    assert 25 <= sum(twins(spec) for spec in half) <= 55


def test_randomized_view_stays_within_the_configured_ranges(catalogue):
    cfg = SceneConfig()
    for spec in _scenes(cfg, catalogue, AssetPool(), 20):
        assert cfg.camera.distance[0] <= spec.camera.distance <= cfg.camera.distance[1]
        assert cfg.camera.elevation_deg[0] <= spec.camera.elevation <= cfg.camera.elevation_deg[1]
        assert abs(spec.camera.azimuth - cfg.camera.azimuth_deg) <= cfg.camera.azimuth_jitter_deg
        assert cfg.light.diffuse[0] <= spec.light.diffuse <= cfg.light.diffuse[1]
        assert spec.table_texture in cfg.table_textures
        for obj in spec.objects:
            asset = catalogue.assets[obj.asset]
            assert obj.color in asset.colors and obj.texture in asset.textures and obj.size in cfg.sizes


def test_pool_restricts_forbids_and_includes(catalogue):
    pool = AssetPool(assets=["block", "heart", "star"], colors=["red", "blue"],
                     forbidden=[("heart", "red")], must_include=[("banana", None), ("heart", "red")])
    seen_must = set()
    for spec in _scenes(SceneConfig(), catalogue, pool, 60):
        pairs = [(o.asset, o.color) for o in spec.objects]
        included = [p for p in pairs if p[0] == "banana" or p == ("heart", "red")]
        assert included, pairs
        seen_must.update(p[0] for p in included)
        regular = [p for p in pairs if p[0] != "banana" and p != ("heart", "red")]
        assert all(a in pool.assets and c in pool.colors for a, c in regular)
        assert pairs.count(("heart", "red")) <= 1  # only ever the one put in by must_include
    assert seen_must == {"banana", "heart"}


@pytest.mark.parametrize(
    "cfg, pool, key",
    [
        (SceneConfig(min_objects=3, max_objects=400), AssetPool(), "scene.max_objects"),
        (SceneConfig(), AssetPool(colors=[]), "pool.colors"),
        (SceneConfig(), AssetPool(colors=["mauve"]), "pool.colors[0]"),
        (SceneConfig(), AssetPool(assets=["unicorn"]), "pool.assets[0]"),
        (SceneConfig(), AssetPool(assets=["banana"], colors=["blue"]), "pool.colors"),
        (SceneConfig(table_textures=["lava"]), AssetPool(), "scene.table_textures[0]"),
        (SceneConfig(min_objects=5, max_objects=4), AssetPool(), "scene.max_objects"),
        (SceneConfig(placement_area=(3.0, 0.3)), AssetPool(), "scene.placement_area"),
        (SceneConfig(placement_area=(0.02, 0.02)), AssetPool(), "scene.placement_area"),
        (SceneConfig(sizes=[]), AssetPool(), "scene.sizes"),
        (SceneConfig(size_twins=1.5), AssetPool(), "scene.size_twins"),
    ],
)
def test_impossible_configs_name_the_key(catalogue, cfg, pool, key):
    with pytest.raises(ConfigError, match=f"'{key}'".replace("[", r"\[").replace("]", r"\]")):
        sample_scene(cfg, catalogue, pool, np.random.default_rng(0))


def test_crowded_config_fails_after_the_retry_budget(catalogue):
    # Within the bound of the upfront check, but random placement of 3 large pans rarely finds room.
    cfg = SceneConfig(min_objects=3, max_objects=3, placement_area=(0.45, 0.35), sizes=["large"],
                      placement_retries=5, scene_resamples=3)
    with pytest.raises(ConfigError, match="could not place"):
        sample_scene(cfg, catalogue, AssetPool(assets=["pan"]), np.random.default_rng(0))


def test_scene_config_loads_through_the_config_loader(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text("min_objects: 4\ncamera:\n  distance: [0.5, 0.6]\n")
    cfg = load_config(SceneConfig, path)
    assert cfg.min_objects == 4 and cfg.camera.distance == (0.5, 0.6)
    assert dataclasses.asdict(cfg)["light"]["distance"] == SceneConfig().light.distance
    path.write_text("camera:\n  distanse: [0.5, 0.6]\n")
    with pytest.raises(ConfigError, match="camera.distanse"):
        load_config(SceneConfig, path)
