"""On CPU the training step's arithmetic comes out the same on every run, to the bit.

Two runs of the same config and seed must give the same weights (docs/model.md). A kernel that
adds in the order its threads arrive breaks that: the backward of `features[image_index]` (an
accumulating index_put_ with atomic float adds, 2+ threads) did, so runs drifted apart in the
last bits after about 20 steps, from a batch where the threads' adds into one image raced. A
race cannot be made to show on demand (on a busy machine one thread finishes before the other
starts and the sums come out in order), so the test reads the autograd graph: no backward of
the image features may be an advanced-indexing one.
"""

from __future__ import annotations

import torch

# backward nodes whose CPU kernel accumulates with atomic adds when torch splits the work
RACY_BACKWARD = {"IndexBackward0", "IndexPutBackward0"}


def _backward_nodes(tensor: torch.Tensor) -> set[str]:
    seen, names, todo = set(), set(), [tensor.grad_fn]
    while todo:
        node = todo.pop()
        if node is None or node in seen:
            continue
        seen.add(node)
        names.add(type(node).__name__)
        todo.extend(fn for fn, _ in node.next_functions)
    return names


def test_the_shared_image_features_have_no_racy_backward(tiny_model):
    n = tiny_model.vision.num_tokens
    features = torch.randn(3, n, tiny_model.vision.width, requires_grad=True)
    ids = torch.ones(16, 4, dtype=torch.long)
    image_index = torch.tensor([0] * 5 + [1] * 5 + [2] * 6)  # 16 prompts about 3 images
    embeds, _ = tiny_model.encoder_inputs(ids, torch.ones_like(ids), None, features, image_index)
    nodes = _backward_nodes(embeds)
    assert not nodes & RACY_BACKWARD, nodes & RACY_BACKWARD
    assert "IndexSelectBackward0" in nodes  # the graph was read down to the features' pick
