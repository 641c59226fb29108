"""The tabletop: physics of pick and place, rotation, observations, pixel -> world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcmp.data_gen.scene import ObjectSpec
from gcmp.errors import GcmpError
from ramp_lite.api import Box, Point
from ramp_lite.env import EnvScene, sample_view


@pytest.fixture()
def scene(env):
    objects = [ObjectSpec("bowl", "green", "plain", "large", 0.10, 0.0, 0.3),
               ObjectSpec("block", "red", "stripes", "small", -0.10, 0.05, 0.5),
               ObjectSpec("star", "blue", "plain", "small", -0.05, -0.08, 0.1)]
    spec = sample_view(env.cfg, env.catalogue, objects, np.random.default_rng(0))
    env.reset(EnvScene(spec, (0.0, 0.0, 0.0)))
    return env


def test_observation_has_image_depth_camera_and_boxes(scene):
    obs = scene.observe()
    h, w = scene.cfg.render.height, scene.cfg.render.width
    assert obs.image.shape == (h, w, 3) and obs.image.dtype == np.uint8
    assert obs.depth.shape == (h, w) and 0.2 < float(obs.depth.min()) < float(obs.depth.max()) < 10
    assert obs.camera.width == w and len(obs.camera.intrinsics) == 4
    assert all(o.referable and o.bbox is not None for o in obs.graph.objects)
    assert scene.observe() is obs  # cached until the scene changes


def test_pixel_to_world_lands_on_the_object(scene):
    obs = scene.observe()
    block = obs.graph.by_id(1)
    xyz = scene.pixel_to_world(Point(*block.point))
    assert math.dist(xyz[:2], block.position[:2]) < 0.02
    assert abs(xyz[2] - scene.height(1)) < 0.01  # the top face of the block
    with pytest.raises(GcmpError, match="pixel target"):
        scene.pixel_to_world(None)


def test_pick_place_puts_a_block_into_the_bowl(scene):
    obs = scene.observe()
    before = scene.poses()
    assert scene.pick_place(Box(*obs.graph.by_id(1).bbox), Box(*obs.graph.by_id(0).bbox))
    after = scene.poses()
    bowl, block = after[0][0], after[1][0]
    assert math.dist(before[1][0][:2], block[:2]) > 0.15  # it really moved
    assert math.hypot(*(block[:2] - bowl[:2])) < scene.radius(0)  # inside the bowl's outline
    assert bowl[2] < block[2] < scene.height(0)  # fell in: above the bowl bottom, below its rim
    assert np.abs(scene.data.qvel.reshape(-1, 6)[:, :3]).max() < 0.02  # settled
    assert scene.container_of(1) == 0 and scene.container_of(2) is None
    assert scene.events[-1].object_id == 1 and scene.events[-1].container_id == 0
    assert scene.observe() is not obs  # the image is rendered again after an action


def test_rotate_turns_in_place(scene):
    (p0, yaw0) = scene.poses()[2]
    assert scene.rotate(Point(*scene.observe().graph.by_id(2).point), 90)
    (p1, yaw1) = scene.poses()[2]
    turned = math.degrees(math.atan2(math.sin(yaw1 - yaw0), math.cos(yaw1 - yaw0)))
    assert abs(turned - 90) < 5
    assert math.dist(p0[:2], p1[:2]) < 0.01


def test_picking_the_bare_table_grasps_nothing(scene):
    spot = scene.free_spot()
    before = scene.poses()
    assert not scene.pick_place(spot, Box(*scene.observe().graph.by_id(0).bbox))
    assert all(np.allclose(a[0], b[0], atol=1e-4) for a, b in zip(before, scene.poses()))
    assert scene.events[-1].object_id is None
