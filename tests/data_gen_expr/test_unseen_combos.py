"""Held-out (shape, color) pairs of split L2 are never named in other splits, not even as absent."""

import re

import numpy as np

from gcmp.data_gen.expressions import ExpressionConfig, ExpressionEngine

from expr_scenes import graph, obj


RED_HEART = re.compile(r"\bred hearts?\b")


def test_unseen_combos_are_not_named():
    engine = ExpressionEngine(ExpressionConfig(per_scene=8, no_target_rate=0.6, multi_target_rate=0.0))
    scene = graph(obj(0, "heart", "blue", -0.2, 0.0), obj(1, "star", "green", 0.0, 0.1), obj(2, "cup", "white", 0.2, 0.0))
    free, held = set(), set()
    for seed in range(40):
        free |= {t for e in engine.generate(scene, np.random.default_rng(seed)) for t in [e.text]}
        held |= {t for e in engine.generate(scene, np.random.default_rng(seed), unseen_combos=[("heart", "red")])
                 for t in [e.text]}
    assert any(RED_HEART.search(t) for t in free), "without the hold-out, 'red heart' is asked about as absent"
    assert not any(RED_HEART.search(t) for t in held)
