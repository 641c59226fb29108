"""Crop pretraining (`crop_pretrain`, `gcmp.train.crop_pretrain`) through the real `gcmp-train`: it
trains the crops' CNN and classes and nothing else, lowers their loss, is logged at step 0, runs
once (a resumed run does not run it again), cuts more crops of objects lying in or on others with
`held_copies`, crops at `model.pointer.crop_context`, repaints backgrounds with `background`, and
refuses bad values with the key."""

from __future__ import annotations

import json

import torch
from safetensors.torch import load_file

from gcmp.data_gen.reader import load_split
from gcmp.errors import run_cli
from gcmp.model import GCMP
from gcmp.model.aux_head import held, visible_largest_first
from gcmp.model.refine import jitter_boxes
from gcmp.train.config import CropPretrainConfig
from gcmp.train.cli import main
from gcmp.train.crop_pretrain import crop_parameters, crop_pools

CROPS = ("model.pointer.enabled=true", "model.pointer.refine=true", "model.pointer.word_match=true",
         "model.pointer.crops=true", "model.aux.enabled=true", "model.aux.tie_words=true",
         "model.aux.centre_cells=true", "eval.val_samples=0", "data.max_train_pairs=16")
# the main loop's steps change nothing: what differs between two runs is what pretraining did
FROZEN_LOOP = ("max_steps=1", "optim.lr_projector=0.0", "optim.lr_lm=0.0", "optim.lr_vision=0.0",
               "optim.weight_decay=0.0")
PRETRAIN = ("crop_pretrain.steps=12", "crop_pretrain.batch=16", "crop_pretrain.chunk=3", "crop_pretrain.epochs=2")


def _state(final) -> dict[str, torch.Tensor]:
    return {f"{f}:{k}": v for f in ("pointer.safetensors", "lm.safetensors", "vision.safetensors",
                                    "projector.safetensors") for k, v in load_file(final / f).items()}


def _crop_loss(model, data_dir) -> float:
    """The crop classes' loss on one fixed pool of the training split's crops."""
    crops, labels = next(crop_pools(model, load_split(str(data_dir), "train"), CropPretrainConfig(chunk=8), seed=5))
    with torch.no_grad():
        return float(model.pointer_head.crop_loss(model.pointer_head.refiner.embed_crops(crops.float()), labels))


def test_crop_pretraining_trains_the_crops_alone_and_lowers_their_loss(tiny_args, data_dir, tmp_path, capsys):
    plain, pre, again = tmp_path / "plain", tmp_path / "pre", tmp_path / "again"
    assert main(tiny_args(plain, *CROPS, *FROZEN_LOOP)) == 0
    capsys.readouterr()
    assert main(tiny_args(pre, *CROPS, *FROZEN_LOOP, *PRETRAIN)) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["crop_pretrain_s"] > 0 and summary["crop_pretrain_loss"] > 0
    first = json.loads((pre / "metrics.jsonl").read_text().splitlines()[0])
    assert first["step"] == 0 and first["crop_pretrain_loss"] == summary["crop_pretrain_loss"]

    before, after = _state(plain / "final"), _state(pre / "final")
    model = GCMP.from_pretrained(pre / "final")
    names = {id(p): n for n, p in model.pointer_head.named_parameters()}
    mine = {f"pointer.safetensors:{names[id(p)]}" for p in crop_parameters(model)}
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed and changed <= mine  # the CNN, its embedding, the crop classes; not refiner.fc, not the LM
    assert any(k.startswith("pointer.safetensors:refiner.cnn.") for k in changed)
    assert _crop_loss(model, data_dir) < _crop_loss(GCMP.from_pretrained(plain / "final"), data_dir)

    assert main(tiny_args(again, *CROPS, *FROZEN_LOOP, *PRETRAIN)) == 0  # same config and seed: same weights
    assert all(torch.equal(v, _state(again / "final")[k]) for k, v in after.items())


def _obj(box, z, color="red", shape="heart"):
    return {"bbox": list(box), "point": [(box[0] + box[2]) / 2, (box[1] + box[3]) / 2], "position": [0.0, 0.0, z],
            "color": color, "shape": shape, "referable": True}


def test_held_objects_lie_inside_a_larger_lower_box():
    bowl = _obj((10, 10, 50, 50), 0.01, "white", "bowl")
    inside = _obj((20, 20, 30, 30), 0.03)  # its point in the bowl's box, higher, a sixteenth of its area
    beside = _obj((60, 10, 70, 20), 0.03)  # higher, but outside
    under = _obj((25, 25, 35, 35), 0.0)  # inside the box but lower: the bowl stands on it, not the reverse
    big = _obj((0, 0, 30, 30), 0.05)  # higher and overlapping, but not half the bowl's area or less
    assert held([bowl, inside, beside, under, big]) == [False, True, False, False, False]
    block = _obj((30, 30, 40, 40), 0.02, "green", "block")
    on_block = _obj((32, 32, 38, 38), 0.04)  # on a small holder: 100 >= 2 x 36
    assert held([block, on_block]) == [False, True]
    assert held([block, _obj((31, 31, 39, 39), 0.04)]) == [False, False]  # 100 < 2 x 64: side by side, not on it
    unseen = {**bowl, "bbox": None, "point": None}  # an object without a box holds nothing and lies on nothing
    assert held([unseen, inside]) == [False, False] and held([bowl, {**inside, "point": None}]) == [False, False]


def test_held_copies_add_crops_of_the_held_objects_only(tiny_args, data_dir, tmp_path):
    """With `held_copies` N, a pool holds every object's `copies` crops and then N more of each held
    one, labelled with the held object's classes; without it, the pool is the same as before."""
    out = tmp_path / "model"
    assert main(tiny_args(out, *CROPS, *FROZEN_LOOP)) == 0
    model = GCMP.from_pretrained(out / "final")
    rows = load_split(str(data_dir), "train").select([0])

    def in_a_box(row):  # the largest object becomes a holder under the image's other objects
        objs = sorted(row["objects"], key=lambda o: -(o["bbox"][2] - o["bbox"][0]) * (o["bbox"][3] - o["bbox"][1]))
        objs[0] = {**objs[0], "bbox": [0.0, 0.0, float(row["width"]), float(row["height"])],
                   "position": [*objs[0]["position"][:2], -1.0]}
        return {"objects": objs}

    rows = rows.map(in_a_box)
    objects = __import__("gcmp.model.aux_head", fromlist=["x"]).visible_largest_first(rows[0]["objects"])
    assert held(objects) == [False] + [True] * (len(objects) - 1) and len(objects) >= 3
    base_crops, base_labels = next(crop_pools(model, rows, CropPretrainConfig(chunk=1, copies=2), seed=5))
    crops, labels = next(crop_pools(model, rows, CropPretrainConfig(chunk=1, copies=2, held_copies=3), seed=5))
    n = len(objects)
    assert len(base_crops) == 2 * n and len(crops) == 2 * n + 3 * (n - 1)
    assert torch.equal(labels[:2 * n], base_labels)  # the same crops first (the jitter's first draws too)
    assert torch.equal(crops[:2 * n], base_crops)
    assert torch.equal(labels[2 * n:], base_labels[1:n].repeat(3, 1))  # then the held ones, three times
    assert not torch.equal(crops[2 * n:3 * n - 1], crops[1:n])  # jittered anew


def test_a_resumed_run_does_not_pretrain_again(tiny_args, tmp_path):
    """Pretraining runs at step 0 only: a run taken back to its step-2 checkpoint (what a kill after
    it leaves) and resumed ends with the weights of the uninterrupted run, and logs pretraining once."""
    import shutil

    ref, out = tmp_path / "ref", tmp_path / "out"
    common = (*CROPS, *PRETRAIN, "checkpoint_every=2", "max_steps=4")
    assert main(tiny_args(ref, *common)) == 0
    shutil.copytree(ref, out)
    shutil.rmtree(out / "final")
    shutil.rmtree(out / "checkpoints" / "step-4")
    assert main(tiny_args(out, *common, "--resume")) == 0
    assert all(torch.equal(v, _state(out / "final")[k]) for k, v in _state(ref / "final").items())
    steps = [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert steps == [0, 1, 2, 3, 4]
    # killed before its first checkpoint: the resume starts over and logs pretraining once
    shutil.rmtree(out / "final")
    shutil.rmtree(out / "checkpoints")
    assert main(tiny_args(out, *common, "--resume")) == 0
    steps = [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert steps == [0, 1, 2, 3, 4]
    assert all(torch.equal(v, _state(out / "final")[k]) for k, v in _state(ref / "final").items())


def test_bad_crop_pretraining_values_are_one_line_errors(tiny_args, tmp_path, capsys):
    for more, key in [(("crop_pretrain.steps=3",), "crop_pretrain.steps"),  # without model.pointer.crops
                      ((*CROPS, "crop_pretrain.steps=3", "crop_pretrain.batch=0"), "crop_pretrain.batch"),
                      ((*CROPS, "crop_pretrain.steps=-1"), "crop_pretrain.steps"),
                      ((*CROPS, "crop_pretrain.steps=3", "crop_pretrain.held_copies=-2"), "crop_pretrain.held_copies"),
                      ((*CROPS, "crop_pretrain.steps=3", "crop_pretrain.lr=-0.1"), "crop_pretrain.lr"),
                      ((*CROPS, "crop_pretrain.steps=3", "crop_pretrain.background=1.5"), "crop_pretrain.background"),
                      ((*CROPS, "crop_pretrain.steps=3", "crop_pretrain.background=-0.1"), "crop_pretrain.background")]:
        out = tmp_path / key
        assert run_cli(main, tiny_args(out, *more)) == 2
        err = capsys.readouterr().err.strip()
        assert key in err and len(err.splitlines()) == 1, err
        assert not out.exists()


def test_with_the_aux_texture_the_crops_name_textures_too(tiny_args, data_dir, tmp_path):
    """`model.aux.texture` with `crops`: a third crop classifier over the aux head's textures, trained
    on the objects' textures (pools and the main loop), scored by the class match ("swirly") and
    compared by `crop_same_match`'s texture feature."""
    out = tmp_path / "tex"
    assert main(tiny_args(out, *CROPS, *FROZEN_LOOP, *PRETRAIN, "model.aux.texture=true", "model.aux.textures=[plain,swirl]",
                          "model.pointer.anchors=true",
                          "model.pointer.crop_class_match=true", "model.pointer.crop_same_match=true")) == 0
    model = GCMP.from_pretrained(out / "final")
    aux, head = model.config.aux, model.pointer_head
    assert len(head.crop_classes) == 3 and len(head.crop_classes[2].bias) == len(aux.textures) + 1 == 3
    rows = load_split(str(data_dir), "train")
    crops, labels = next(crop_pools(model, rows, CropPretrainConfig(chunk=2, copies=1), seed=5))
    from gcmp.model.aux_head import visible_largest_first

    order = __import__("numpy").random.default_rng(5).permutation(len(rows)).tolist()[:2]
    objects = [o for i in order for o in visible_largest_first(rows[i]["objects"])]
    assert labels[:, 2].tolist() == [aux.textures.index(o["texture"]) + 1 for o in objects]
    forms = {tuple(f): c for f, c in zip(model._mention_forms, model._mention_classes)}
    swirl = 1 + len(aux.colors) + 1 + len(aux.shapes) + 1 + aux.textures.index("swirl")
    assert forms[tuple(model._word_ids("swirly"))] == swirl and model._mention_columns == swirl + len(aux.textures) - \
        aux.textures.index("swirl")
    probs = torch.zeros(1, model.vision.num_tokens, model._mention_columns)
    probs[0, [1, 2], swirl] = 1.0  # two swirly crops (`class_probs` has the mention columns)
    probs[0, 1, [1, len(aux.colors) + 2]] = 1.0  # colour 1, shape 1
    probs[0, 2, [2, len(aux.colors) + 3]] = 1.0  # colour 2, shape 2
    has = torch.zeros(1, model.vision.num_tokens)
    has[0, [1, 2]] = 1.0
    with torch.no_grad():
        head.same.bias.copy_(torch.tensor([0.0, 0.0, 0.0, 1.0]))  # weight on "same texture"
        term = head.same_logits(torch.zeros(1, 2, model.lm.config.d_model), torch.tensor([[-1, 1]]), probs, has)
    assert float(term[0, 1, 2]) > 0 == float(term[0, 0, 2])  # once the anchor is pointed at, the other swirly
    with torch.no_grad():  # crop agrees with its texture; a plain one would not
        probs[0, 2, [swirl, swirl - 1]] = torch.tensor([0.0, 1.0])
        assert float(head.same_logits(torch.zeros(1, 2, model.lm.config.d_model), torch.tensor([[-1, 1]]), probs,
                                      has)[0, 1, 2]) < 0


def test_the_pool_crops_at_the_crop_context(tiny_args, data_dir, tmp_path):
    """`model.pointer.crop_context`: the pool's crops are the jittered boxes enlarged that many times
    (`embed_regions`), the crops `embed` reads, not the refiner's own (twice the box)."""
    out = tmp_path / "model"
    assert main(tiny_args(out, *CROPS, *FROZEN_LOOP, "model.pointer.crop_context=1.25")) == 0
    model = GCMP.from_pretrained(out / "final")
    refiner = model.pointer_head.refiner
    assert (refiner.embed_context, refiner.context) == (1.25, 2.0)  # kept in the checkpoint's config
    rows = load_split(str(data_dir), "train").select([0])
    crops, _ = next(crop_pools(model, rows, CropPretrainConfig(chunk=1, copies=1), seed=5))
    row = rows[0]
    objs = visible_largest_first(row["objects"])
    scale = torch.tensor([row["width"], row["height"]] * 2, dtype=torch.float32)
    boxes = jitter_boxes(torch.tensor([o["bbox"] for o in objs], dtype=torch.float32) / scale,
                         generator=torch.Generator().manual_seed(5)).clamp(0.0, 1.0)
    pixels, index = model.preprocess([row["image"]]), torch.zeros(len(boxes), dtype=torch.long)
    assert torch.equal(crops, refiner.crops(pixels, index, refiner.regions(boxes, 1.25)).half())
    assert not torch.equal(crops, refiner.crops(pixels, index, refiner.regions(boxes)).half())


def test_background_repaints_each_crop_outside_its_objects_mask(tiny_args, data_dir, tmp_path):
    """`crop_pretrain.background` 1: every crop of an object with a stored mask keeps the pixels the
    cropped mask covers whole and shows one colour of its own where it covers nothing; the labels
    and the jitter are the pool's without it; a row without masks is left as it is."""
    from pycocotools import mask as mask_utils

    out = tmp_path / "model"
    assert main(tiny_args(out, *CROPS, *FROZEN_LOOP)) == 0
    model = GCMP.from_pretrained(out / "final")
    refiner = model.pointer_head.refiner
    rows = load_split(str(data_dir), "train").select([0])
    row = rows[0]
    objs = visible_largest_first(row["objects"])
    assert all(o["mask"] for o in objs)  # random scenes store their masks
    plain, labels = next(crop_pools(model, rows, CropPretrainConfig(chunk=1, copies=1), seed=5))
    painted, painted_labels = next(crop_pools(model, rows, CropPretrainConfig(chunk=1, copies=1, background=1.0), seed=5))
    assert torch.equal(labels, painted_labels)
    scale = torch.tensor([row["width"], row["height"]] * 2, dtype=torch.float32)
    boxes = jitter_boxes(torch.tensor([o["bbox"] for o in objs], dtype=torch.float32) / scale,
                         generator=torch.Generator().manual_seed(5)).clamp(0.0, 1.0)
    masks = torch.stack([torch.from_numpy(mask_utils.decode({"size": [row["height"], row["width"]],
                                                             "counts": o["mask"].encode("ascii")}).astype("float32"))
                         for o in objs])[:, None]
    inside = refiner.crops(masks, torch.arange(len(objs)), refiner.embed_regions(boxes))[:, 0]  # (K, s, s)
    colours = []
    for k in range(len(objs)):
        whole, none = inside[k] >= 1.0, inside[k] <= 0.0
        assert whole.any() and none.any()
        assert torch.equal(painted[k][:, whole], plain[k][:, whole])
        background = painted[k][:, none]
        assert torch.equal(background, background[:, :1].expand_as(background))  # one colour
        assert not torch.equal(background, plain[k][:, none])
        colours.append(background[:, 0])
    assert len({tuple(c.tolist()) for c in colours}) == len(objs)  # a colour of its own each
    bare = rows.map(lambda r: {"objects": [{**o, "mask": ""} for o in r["objects"]]})
    kept, _ = next(crop_pools(model, bare, CropPretrainConfig(chunk=1, copies=1, background=1.0), seed=5))
    assert torch.equal(kept, plain)
