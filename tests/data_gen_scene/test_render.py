"""Renderer labels against hand-computed scenes, visibility, determinism and camera math."""

import math

import cv2
import numpy as np
import pytest

from gcmp.data_gen import camera as camlib
from gcmp.data_gen.scene import AssetPool, CameraSpec, LightSpec, ObjectSpec, SceneConfig, SceneSpec, sample_scene


def _spec(objects, elevation=60.0, fovy=45.0, settle_steps=60):
    return SceneSpec(
        objects=tuple(objects),
        camera=CameraSpec(distance=0.6, elevation=elevation, azimuth=-90.0, target=(0.0, 0.0, 0.0), fovy=fovy),
        light=LightSpec(azimuth=-60.0, elevation=65.0, distance=1.6, diffuse=0.7, ambient=0.3),
        table_texture="granite", table_size=(2.0, 2.0), drop_height=0.002, settle_steps=settle_steps,
    )


def test_box_labels_match_the_projection_of_its_corners(renderer, catalogue):
    out = renderer.render(_spec([ObjectSpec("block", "red", "plain", "large", 0.03, -0.02, 0.3)]))
    obj = out.graph.objects[0]
    half = 0.022 * catalogue.sizes["large"]
    assert obj.position == pytest.approx((0.03, -0.02, half), abs=1e-3)  # settled on the table, did not move
    assert obj.yaw == pytest.approx(0.3, abs=1e-2)
    cam = out.graph.camera
    fy = 0.5 * 120 / math.tan(math.radians(45.0) / 2)
    assert cam.intrinsics == pytest.approx((fy, fy, 80.0, 60.0))
    # The 8 corners of the box at its settled pose, projected with the label camera.
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    corners = np.array([[sx * half, sy * half, sz * half] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = corners @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + np.array(obj.position)
    uv, z = camlib.project(cam, corners)
    assert np.all(z > 0)
    expected = (uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max())
    assert np.allclose(obj.bbox, expected, atol=1.5), (obj.bbox, expected)
    hull_area = cv2.contourArea(cv2.convexHull(uv.astype(np.float32)))
    assert obj.visible_pixels == pytest.approx(hull_area, rel=0.06)
    mask = out.masks[0]
    assert mask.sum() == obj.visible_pixels and obj.referable
    px, py = obj.point
    assert mask[int(py), int(px)] and px % 1 == 0.5 and py % 1 == 0.5
    # The point is the mask's innermost pixel: far from the box outline.
    assert min(px - obj.bbox[0], obj.bbox[2] - px, py - obj.bbox[1], obj.bbox[3] - py) > 3
    # Depth back-projects onto the box top at the point, and onto the table at a corner pixel.
    hit = camlib.pixel_to_world(cam, out.depth, obj.point)
    local = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) @ (hit - np.array(obj.position))
    assert np.all(np.abs(local) <= half + 2e-3)
    table = camlib.pixel_to_world(cam, out.depth, (1.5, 1.5))
    assert abs(table[2]) < 2e-3
    assert obj.cam_position == pytest.approx(tuple(camlib.to_camera_frame(cam, np.array([obj.position]))[0]))
    assert out.image.shape == (120, 160, 3) and out.image.dtype == np.uint8
    red = out.image[int(py), int(px)].astype(int)
    assert red[0] > red[1] + 40 and red[0] > red[2] + 40


def test_hidden_and_out_of_view_objects_are_not_referable(renderer):
    spec = _spec(
        [
            ObjectSpec("bottle", "blue", "plain", "large", 0.0, 0.0, 0.0),
            ObjectSpec("block", "yellow", "plain", "small", 0.0, 0.07, 0.0),  # behind the bottle
            ObjectSpec("block", "green", "plain", "small", 0.9, 0.9, 0.0),  # far corner, out of view
        ],
        elevation=25.0,
    )
    bottle, hidden, away = renderer.render(spec).graph.objects
    assert bottle.referable and bottle.visible_pixels > 300
    assert hidden.visible_pixels < renderer.cfg.min_visible_pixels and not hidden.referable
    assert away.visible_pixels == 0 and away.bbox is None and away.point is None and not away.referable
    assert away.position[:2] == pytest.approx((0.9, 0.9), abs=2e-3)


def test_same_spec_renders_identical_bytes(renderer, catalogue):
    cfg = SceneConfig()
    a, b = (sample_scene(cfg, catalogue, AssetPool(), np.random.default_rng([7, i])) for i in range(2))
    first = renderer.render(a)
    renderer.render(b)
    again = renderer.render(a)
    assert first.image.tobytes() == again.image.tobytes()
    assert first.depth.tobytes() == again.depth.tobytes()
    assert first.graph == again.graph
    assert len(first.masks) == len(a.objects) and len(first.graph.objects) == len(a.objects)
    assert first.meta["table_texture"] == a.table_texture


def test_sampled_scenes_render_their_objects_in_color(renderer, catalogue):
    cfg = SceneConfig(min_objects=5, max_objects=5)
    spec = sample_scene(cfg, catalogue, AssetPool(colors=["red", "blue", "green", "yellow"]), np.random.default_rng(11))
    out = renderer.render(spec)
    assert sum(o.referable for o in out.graph.objects) >= 4
    for mask, o in zip(out.masks, out.graph.objects):
        if o.visible_pixels > 100:
            x1, y1, x2, y2 = (int(v) for v in o.bbox)
            assert mask[y1:y2, x1:x2].sum() == o.visible_pixels
            assert not mask[:y1].any() and not mask[y2:].any()


def test_renderer_grows_its_slots_for_crowded_scenes(catalogue):
    from gcmp.data_gen.render import RenderConfig, SceneRenderer

    spec = _spec([ObjectSpec("block", "red", "plain", "small", -0.05, 0.0, 0.0),
                  ObjectSpec("sphere", "blue", "plain", "small", 0.05, 0.0, 0.0)], settle_steps=5)
    with SceneRenderer(RenderConfig(width=64, height=48, shadow_size=256, slots=1, min_visible_pixels=5), catalogue) as r:
        out = r.render(spec)
    assert [o.referable for o in out.graph.objects] == [True, True], [o.visible_pixels for o in out.graph.objects]


def test_project_unproject_round_trip():
    cam = camlib.make_camera(224, 224, 45.0, eye=(0.1, -0.6, 0.5), target=(0.0, 0.02, 0.0))
    uv, z = camlib.project(cam, np.array([[0.0, 0.02, 0.0]]))
    assert uv[0] == pytest.approx((112.0, 112.0))  # the target is at the image centre
    points = np.random.default_rng(0).uniform(-0.2, 0.2, size=(50, 3))
    uv, z = camlib.project(cam, points)
    assert np.allclose(camlib.unproject(cam, uv, z), points)
    w2c = camlib.world_to_camera(cam)
    assert np.allclose(w2c[:3, :3] @ w2c[:3, :3].T, np.eye(3))
    assert np.allclose(-w2c[:3, :3].T @ w2c[:3, 3], cam.position)
    # The camera's y axis (image down) points away from world up.
    assert w2c[1, :3] @ np.array([0, 0, 1.0]) < 0


def test_scene_graph_from_row_gives_back_the_rendered_graph(renderer, catalogue):
    import dataclasses

    from gcmp.data_gen.scene_graph import SceneGraph
    import pyarrow as pa

    from gcmp.data_gen.writer import SCHEMA, scene_row

    spec = sample_scene(SceneConfig(min_objects=6, max_objects=6), catalogue, AssetPool(), np.random.default_rng(5))
    out = renderer.render(spec)
    row = scene_row(scene_id="0-000000", scene_index=0, split="train", image=out.image, graph=out.graph,
                    expressions=[], masks=out.masks)
    row = pa.Table.from_pylist([row], schema=SCHEMA).to_pylist()[0]  # through the stored (float32) types
    assert row["objects"][0]["position"] != list(out.graph.objects[0].position)
    graph = SceneGraph.from_row(row)
    assert graph.camera == dataclasses.replace(
        out.graph.camera, fovy=pytest.approx(out.graph.camera.fovy), intrinsics=pytest.approx(out.graph.camera.intrinsics),
        world_to_camera=pytest.approx(out.graph.camera.world_to_camera, abs=1e-6),
        position=pytest.approx(out.graph.camera.position, abs=1e-6))
    assert graph.meta == out.graph.meta
    for got, want in zip(graph.objects, out.graph.objects, strict=True):
        # float32 storage: positions to 1e-7 m, camera-frame positions recomputed to 1e-6 m
        assert dataclasses.replace(got, position=want.position, cam_position=want.cam_position, yaw=want.yaw) == want
        assert got.position == pytest.approx(want.position, abs=1e-6)
        assert got.cam_position == pytest.approx(want.cam_position, abs=1e-5)
        assert got.yaw == pytest.approx(want.yaw, abs=1e-6)
