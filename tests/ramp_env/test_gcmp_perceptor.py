"""The gcmp perceptor: a (tiny, untrained) checkpoint through `from_pretrained` and `predict`."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gcmp.config import from_dict
from gcmp.errors import GcmpError
from gcmp.model import GCMP, GCMPConfig
from gcmp.model.tokenizer import build_tokenizer
from ramp_lite.api import Box
from ramp_lite.executor import execute
from ramp_lite.perceptors import make_perceptor
from ramp_lite.sandbox import SandboxLimits

TINY = {
    "vision": {"name": "vit_tiny_patch16_224", "freeze": False,
               "model_kwargs": {"img_size": 32, "patch_size": 8, "depth": 2, "embed_dim": 32, "num_heads": 2}},
    "projector": {"kind": "mlp2x_gelu", "layer_norm": True},
    "lm": {"t5_config": {"d_model": 32, "d_ff": 64, "d_kv": 8, "num_heads": 4, "num_layers": 2,
                         "num_decoder_layers": 2, "dropout_rate": 0.0}},
}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = GCMP.build(from_dict(GCMPConfig, TINY), build_tokenizer(["the red block", "the green bowl"]))
    folder = tmp_path_factory.mktemp("gcmp") / "tiny"
    model.save_pretrained(folder)
    return folder


def test_gcmp_perceptor_answers_boxes_and_runs_programs(suite, env, checkpoint):
    perceptor = make_perceptor(f"gcmp:{checkpoint}")
    episode = suite.episode("visual_manipulation", 0)
    env.reset(episode.scene)
    boxes = perceptor.detect(f"the {episode.slots['obj']}", env.observe())
    assert all(isinstance(b, Box) for b in boxes)
    assert [b.score for b in boxes] == sorted((b.score for b in boxes), reverse=True)
    code = f'pick_place(locate("the {episode.slots["obj"]}"), locate("the {episode.slots["container"]}"))\n'
    # the model answers each API call in this process: a generous wall limit, since the contract is tested, not speed
    result = execute(suite, env, perceptor, episode, code, limits=SandboxLimits(max_seconds=120))
    # an untrained model points anywhere: the episode completes with a task outcome, not a crash
    assert result.success or result.reason in {"program raised NoTarget", "a target is not in its goal container",
                                               "a distractor was moved into a goal container",
                                               "an object left the workspace"}, result.error


def test_missing_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(GcmpError, match="not found"):
        make_perceptor(f"gcmp:{tmp_path / 'nope'}")


def test_gcmp_perceptor_gives_the_model_the_frame_and_uses_its_scores(suite, env, checkpoint):
    from gcmp.model.gcmp import Prediction
    from ramp_lite.api import Point

    perceptor = make_perceptor(f"gcmp:{checkpoint}")
    episode = suite.episode("visual_manipulation", 1)
    env.reset(episode.scene)
    obs = env.observe()
    calls = []
    answers = {"box": Prediction(boxes=[[1, 2, 3, 4], [5, 6, 7, 8]], scores=[0.2, 0.9], raw_text=""),
               "point": Prediction(boxes=[], scores=[0.3, 0.8], raw_text="", points=[[1, 1], [9, 9]])}

    def predict(images, texts, mode):
        calls.append((images, texts, mode))
        return [answers[mode]]

    perceptor.model.predict = predict
    boxes = perceptor.detect("The red block.", obs)
    assert [(b.x1, b.score) for b in boxes] == [(5.0, 0.9), (1.0, 0.2)]  # best score first
    assert perceptor.locate("the bowl", obs) == Point(9.0, 9.0)  # a point asked as a point
    (images, texts, mode), _ = calls
    assert images[0] is obs.image and texts == ["the red block"] and mode == "box"
    # "none" (no boxes) is an empty answer, so the program's own no-target path runs
    answers["box"] = Prediction(boxes=[], scores=[], raw_text="none")
    answers["point"] = Prediction(boxes=[], scores=[], raw_text="none")
    assert perceptor.detect("the purple star", obs) == [] and perceptor.locate("the purple star", obs) is None


def test_a_located_point_beside_a_thin_body_is_moved_onto_it(env, checkpoint):
    """GCMP's `locate` point one or two pixels off a ring's band (on the table) is met on the band;
    one on a body, or with nothing raised within `snap` px, stays as the model said it."""
    from gcmp.model.gcmp import Prediction
    from ramp_lite.api import Point
    from ramp_lite.env import EnvScene, ObjectSpec, sample_view
    from ramp_lite.perceptors import GCMPPerceptor, on_surface

    objects = [ObjectSpec("ring", "green", "plain", "small", 0.0, 0.0, 0.0)]
    env.reset(EnvScene(sample_view(env.cfg, env.catalogue, objects, np.random.default_rng(1)), (0.0,)))
    obs = env.observe()
    band = Point(*obs.graph.by_id(0).point)
    on_table = lambda p: env.surface(env.pixel_to_world(p)[:2])[1] is None  # noqa: E731
    assert not on_table(band)
    beside = next(Point(band.x + dx, band.y + dy) for dx, dy in [(d, 0) for d in (1, 2, 3, -1, -2, -3)] +
                  [(0, d) for d in (1, 2, 3, -1, -2, -3)] if on_table(Point(band.x + dx, band.y + dy)))
    perceptor = GCMPPerceptor(str(checkpoint))
    answer = {}
    perceptor.model.predict = lambda images, texts, mode: [Prediction([], [1.0], "", points=[answer["point"]])]
    answer["point"] = [beside.x, beside.y]
    moved = perceptor.locate("the ring", obs)
    assert moved != beside and not on_table(moved) and math.dist((moved.x, moved.y), (beside.x, beside.y)) <= 8
    assert env.pick_place(moved, env.free_spot()) and env.events[-1].object_id == 0
    env.reset(EnvScene(sample_view(env.cfg, env.catalogue, objects, np.random.default_rng(1)), (0.0,)))
    answer["point"] = [band.x, band.y]
    assert perceptor.locate("the ring", obs) == band  # on the body: as said
    far = Point(5.0, 5.0)  # the image corner: table only, nothing raised within 8 px
    assert on_table(far) and on_surface(far, obs, 8) == far
    assert on_surface(beside, obs, 0) == beside  # snap 0: the model's point as it is
    with pytest.raises(GcmpError, match="snap"):
        GCMPPerceptor(str(checkpoint), snap=-1)
    assert make_perceptor(f"gcmp:{checkpoint}").snap == 8 and make_perceptor(f"gcmp:{checkpoint}", snap=0).snap == 0


def test_on_surface_goes_to_the_nearest_body_and_into_it(env):
    """On a depth image with drawn bodies: a point beside a one-pixel stroke goes onto the stroke,
    not into a larger body a little further away; beside a large body it goes 2 px inside it; a
    point on a body, or with no body within the radius, stays."""
    from ramp_lite.api import Point
    from ramp_lite.env import EnvScene, Observation, ObjectSpec, raised_pixels, sample_view
    from ramp_lite.perceptors import on_surface

    far = [ObjectSpec("block", "red", "plain", "small", 0.16, 0.11, 0.0)]  # a corner of the table, out of the way
    env.reset(EnvScene(sample_view(env.cfg, env.catalogue, far, np.random.default_rng(1)), (0.0,)))
    obs = env.observe()
    depth = obs.depth.copy()
    ys, xs = np.mgrid[0:depth.shape[0], 0:depth.shape[1]]
    assert not raised_pixels(depth, obs.camera, xs, ys)[30:121, 30:125].any()  # table where the bodies are drawn
    depth[90:111, 100] -= 0.05  # a stroke one pixel wide
    depth[95:106, 103:114] -= 0.05  # a body 11 px wide, 2 px of table away from the stroke
    depth[40:61, 40:61] -= 0.05  # a body 21 px wide
    drawn = Observation(obs.image, depth, obs.camera, obs.graph)
    raised = raised_pixels(depth, obs.camera, xs, ys)
    assert raised[100, 100] and raised[100, 108] and raised[50, 50] and not raised[100, 99] and not raised[100, 101]
    assert on_surface(Point(99.0, 100.0), drawn, 8) == Point(100.0, 100.0)  # the stroke, not the body 4 px off
    assert on_surface(Point(37.0, 50.0), drawn, 8) == Point(42.0, 50.0)  # 3 px to the edge, then 2 px in
    assert on_surface(Point(37.0, 50.0), drawn, 4) == Point(40.0, 50.0)  # 2 px in lies beyond 4 px: the edge
    assert on_surface(Point(50.5, 50.5), drawn, 8) == Point(50.5, 50.5)  # on the body: as it is
    assert on_surface(Point(80.0, 80.0), drawn, 8) == Point(80.0, 80.0)  # nothing raised within 8 px


def test_snap_through_the_cli_reaches_the_perceptor_and_the_results(tmp_path, checkpoint):
    import json

    from ramp_lite import cli

    out = tmp_path / "run"
    code = cli.main(["run", "--perceptor", f"gcmp:{checkpoint}", "--snap", "3", "--generator", "template",
                     "--episodes", "1", "--level", "L1", "--only", "rotate", "--variants", "plain", "--out", str(out)])
    assert code == 0  # an untrained model may fail the episode; the run itself completes
    assert json.loads((out / "results.json").read_text())["config"]["snap"] == 3
