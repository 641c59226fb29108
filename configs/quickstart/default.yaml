# The quick start (`gcmp quickstart`): meant to take at most 25 minutes on the 2-core development
# machine, so tiny_cpu trains for 2,400 of its 9,000 steps on 4,000 scenes of the training mix
# (15 min 42 s end to end on the 2-core machine of 2026-12-24's seventh session, runs/qs; about
# 42 min 40 s on the slower 2-core machines of that day's earlier sessions: README.md).
# configs/quickstart/full.yaml is the same with the whole budget (1 h 02 min on the machine of 2026-12-15).
seed: 0
data_config: configs/data/mix.yaml
num_scenes: 4000             # 2,800 random + 1,200 suite scenes; a suite scene costs about 4x a random one
# The training mix: 70% random scenes rendered at 128x128 (what tiny_cpu's encoder reads: no
# resizing) and 30% scenes of the ramp_lite task suite, as its environment renders them (224x224,
# from configs/ramp/tasks.yaml: the perceptor trains on what it sees in the planner's episodes).
# sweep_without_exceeding, the only L1 task whose scenes hold the suite's zones and lines, is drawn
# 3x as often as each other task (164 training scenes instead of about 57; docs/tiny_recipe.md,
# "Zones and lines get boxes").
data_overrides: [render.width=128, render.height=128, "ramp_suite.task_weights={sweep_without_exceeding: 3}"]
workers: 2
train_config: configs/train/tiny_cpu.yaml
# 2,400 of tiny_cpu's 9,000 steps, with the object-centred crops (docs/model.md: the refiner's CNN
# names each proposal's colour and shape from 224 px crops, trained alone first for 2,000 steps,
# and the pointer scores the classes the words name at each proposal): on the same data they
# moved task success from 22.6-26.2% to 36.1% for 2.4x the training time; three refiner passes
# at prediction; and "the same X as" scored from the crops' classes against the anchor's
# (`crop_same_match`: `test` "same colour as" 35 -> 74%, task success 31.7 -> 37.7%; docs/tiny_recipe.md,
# "The same as the anchor"). The crops' textures (`model.aux.texture=true`) lift `test` further
# but not the planner's success, and cost a fifth more time: off. At prediction, 12 proposals
# kept apart by non-maximum suppression (`crop_nms`: the 8 likeliest cells went to the
# neighbouring cells of a few large objects and missed small ones) and answers that go on to
# further targets more readily (`set_more`): docs/tiny_recipe.md, "Proposals for every object".
# Each object points at a cell of its own (`owned_cells`: a zone's centre cell is often its line's),
# and the refiner also trains from a one-cell box at any of an object's cells towards its box
# (`refine_grow`), so passes at prediction grow a one-cell box towards a zone's (zone IoU 0.24 -> 0.54
# at two passes, 0.57 at three; both sweep tasks succeed in some episodes now; docs/tiny_recipe.md,
# "Zones and lines get boxes").
train_overrides: [max_steps=2400, model.aux.centre_cells=true, model.pointer.crops=true, model.pointer.crop_jitters=4,
                  optim.lr_refiner=3.0e-3, model.pointer.crop_image_size=224, crop_pretrain.steps=2000,
                  model.pointer.crop_class_match=true, model.pointer.refine_passes=3,
                  model.pointer.crop_same_match=true, model.pointer.crop_proposals=12, model.pointer.crop_nms=0.5,
                  model.pointer.set_more=0.25, model.pointer.owned_cells=true, model.pointer.refine_grow=true]
# Evaluated and planned with knowledge phrases naming the crops' classes (`crop_fact_match`, no new
# weights: train/predict is train/final with it in its config.json): on this recipe's checkpoint the
# knowledge task went 0 -> 50% and nothing else moved, while training with it on lowered the other
# tasks (docs/tiny_recipe.md, "Knowledge phrases name the crops' classes"). A second, object-sized crop
# inside each large proposal (`model.pointer.inner_proposals=1.2`: an object lying in a bowl or on a
# pad shares the container's cell) got run-time calls 11 more right and 2 fewer on two checkpoints and
# task success within one episode, but `test` mAP@0.5 complex 0.568 -> 0.542: not added here
# (docs/tiny_recipe.md, "The README's command again, inner proposals and longer crop pretraining").
predict_overrides: [model.pointer.crop_fact_match=true]
eval_limit: 300
eval_batch_size: 32
eval_num_beams: 1
ramp_episodes: 2             # per task, level (L1-L4) and instruction variant, for each perceptor
ablate_episodes: 2
ramp_tasks: null
threads: null               # the libraries' default: every core
smoke: false
