# The full quick start (`gcmp quickstart --config configs/quickstart/full.yaml`): the default's
# stages with tiny_cpu's whole budget (9,000 steps) on 6,000 scenes of the training mix: the
# recipe whose figures docs/tiny_recipe.md and docs/ramp_lite.md report. 1 h 02 min on the 2-core
# development machine of 2026-12-15 (training 51.5 min of it); 22-24 min on the machine the
# budget was first set on, which trained 2.5-3x faster.
seed: 0
data_config: configs/data/mix.yaml
num_scenes: 6000             # 4,200 random + 1,800 suite scenes; a suite scene costs about 4x a random one
# The training mix: 70% random scenes rendered at 128x128 (what tiny_cpu's encoder reads: no
# resizing) and 30% scenes of the ramp_lite task suite, as its environment renders them (224x224,
# from configs/ramp/tasks.yaml: the perceptor trains on what it sees in the planner's episodes).
data_overrides: [render.width=128, render.height=128]
workers: 2
train_config: configs/train/tiny_cpu.yaml
train_overrides: []         # tiny_cpu's own budget: 9,000 steps (18.0-19.7 minutes earlier; 51.5 min on 2026-12-15)
eval_limit: 300
eval_batch_size: 32
eval_num_beams: 1
ramp_episodes: 2             # per task, level (L1-L4) and instruction variant, for each perceptor
ablate_episodes: 2
ramp_tasks: null
threads: null               # the libraries' default: every core
smoke: false
