"""On CPU the training step's arithmetic comes out the same on every run, to the bit.

Two runs of the same config and seed must give the same weights (docs/model.md). A kernel that
adds in the order its threads arrive breaks that: the backward of `features[image_index]` (an
accumulating index_put_ with atomic float adds, 2+ threads) did, so runs drifted apart in the
last bits after about 20 steps, from a batch where the threads' adds into one image raced. A
race does not show on demand; what does is that such a kernel is not the one torch runs in
its deterministic mode, whose gradient the default one must equal.
"""

from __future__ import annotations

import torch


def _features_gradient(model, features, prompts: int) -> bytes:
    n = model.vision.num_tokens
    # prompts that differ, so their gradients do (equal addends sum alike in any order)
    ids = torch.randint(0, len(model.tokenizer), (prompts, 4), generator=torch.Generator().manual_seed(0))
    leaf = features.clone().requires_grad_()
    embeds, _ = model.encoder_inputs(ids, torch.ones_like(ids), None, leaf, torch.zeros(prompts, dtype=torch.long))
    (embeds[:, :n] * embeds[:, n:].mean(1, keepdim=True)).sum().backward()
    return leaf.grad.numpy().tobytes()


def test_the_shared_image_features_gradient_equals_torchs_deterministic_one(tiny_model):
    torch.set_num_threads(2)  # the atomic adds run where torch splits the work between threads
    g = torch.Generator().manual_seed(0)
    features = torch.randn(1, tiny_model.vision.num_tokens, tiny_model.vision.width, generator=g)
    default = _features_gradient(tiny_model, features, 512)  # 512 prompts about one image
    torch.use_deterministic_algorithms(True)
    try:
        deterministic = _features_gradient(tiny_model, features, 512)
    finally:
        torch.use_deterministic_algorithms(False)
    assert default == deterministic
