# The quick start (`gcmp quickstart`): sized for about 25 minutes on the 2-core machine it was first
# measured on; its 2026-12-15 run took 1 h 02 min on a machine that trained 1.6x slower (README).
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
