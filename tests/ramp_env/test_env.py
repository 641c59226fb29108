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


@pytest.fixture()
def sweep_scene(env):
    """A three-sided rectangle (open towards -y) with a line inside it and two small blocks in front."""
    objects = [ObjectSpec("three_sided_rectangle", "blue", "plain", "small", 0.0, 0.05, 0.0),
               ObjectSpec("line", "red", "plain", "small", 0.0, 0.04, 0.0),
               ObjectSpec("block", "yellow", "plain", "tiny", -0.03, -0.09, 0.4),
               ObjectSpec("ring", "green", "plain", "small", 0.12, -0.08, 0.0)]
    spec = sample_view(env.cfg, env.catalogue, objects, np.random.default_rng(1))
    env.reset(EnvScene(spec, (0.0,) * len(objects)))
    return env


def test_the_spatula_sweeps_a_block_into_the_zone_over_the_line(sweep_scene):
    env = sweep_scene
    back = 0.05 + 0.076 * env.catalogue.sizes["small"]  # the back wall's inner face is just short of this
    zone = env.poses()[0][0].copy()
    assert env.sweep_world(env.poses()[2][0][:2], (-0.03, back + 0.05))  # aims past the back wall
    x, y, _ = env.poses()[2][0]
    assert 0.0 < y < back and abs(x + 0.03) < 0.02  # entered through the open side, stopped by the back wall
    assert env.events[-1].kind == "sweep" and env.events[-1].object_id == 2
    ys = [positions[2][1] for positions in env.trace]
    assert min(ys) < 0.04 < max(ys)  # the trace saw it cross the line: a marking is not felt
    assert np.allclose(env.poses()[0][0], zone)  # the fixture did not budge


def test_push_moves_what_is_in_the_way_and_fixtures_stay_put(sweep_scene):
    env = sweep_scene
    before = env.poses()[2][0].copy()
    assert env.push_world((-0.03, -0.13), (-0.03, -0.03))
    assert env.poses()[2][0][1] > before[1] + 0.03
    wall = (0.08 * env.catalogue.sizes["small"] / 0.8, 0.05)  # on the right side wall
    assert env.surface(wall)[1] == 0
    assert not env.pick_place_world(wall, (0.1, -0.1))  # a fixture does not come off the table
    assert not env.push_world((0.2, 0.2), (0.21, 0.2))  # pushing the bare table moves nothing


def test_a_marking_is_seen_and_never_felt(suite):
    """Any asset can be a marking: a tall cylinder marked so is pushed through, and is in the image."""
    from dataclasses import replace

    from ramp_lite.env import TabletopEnv

    cfg = replace(suite.config.env, markings=["cylinder"], render=replace(suite.config.env.render, width=64, height=64))
    objects = [ObjectSpec("cylinder", "red", "plain", "large", 0.0, -0.02, 0.0),
               ObjectSpec("block", "yellow", "plain", "tiny", 0.0, -0.1, 0.0)]
    with TabletopEnv(cfg, suite.catalogue) as env:
        env.reset(EnvScene(sample_view(cfg, suite.catalogue, objects, np.random.default_rng(3)), (0.0, 0.0)))
        assert env.observe().graph.by_id(0).visible_pixels > 0
        assert env.sweep_world(env.poses()[1][0][:2], (0.0, 0.06))
        assert env.poses()[1][0][1] > 0.04  # went through the cylinder


def test_sweep_goes_around_the_area_to_avoid(env):
    objects = [ObjectSpec("block", "yellow", "plain", "tiny", -0.03, -0.09, 0.4)]
    env.reset(EnvScene(sample_view(env.cfg, env.catalogue, objects, np.random.default_rng(2)), (0.0,)))
    area = (0.0, -0.04, 0.06, 0.003)  # across the straight way
    assert env.sweep_world(env.poses()[0][0][:2], (-0.02, 0.03), avoid=area)
    r = env.radius(0)
    for positions in env.trace:
        x, y = positions[0][:2]
        assert math.hypot(max(abs(x) - 0.06, 0.0), max(abs(y + 0.04) - 0.003, 0.0)) >= r
    assert math.dist(env.poses()[0][0][:2], (-0.02, 0.03)) < 0.015


def test_a_box_target_is_sucked_on_the_body_of_a_hollow_shape(sweep_scene):
    env = sweep_scene
    ring = Box(*env.observe().graph.by_id(3).bbox)
    assert env.surface(env.pixel_to_world(ring.center)[:2])[1] is None  # the box centre is the hole
    point = env.grasp_point(ring)
    assert env.surface(env.pixel_to_world(point)[:2])[1] == 3
    assert env.pick_place(ring, env.free_spot()) and env.events[-1].object_id == 3
