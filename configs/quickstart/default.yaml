# The quick start (`gcmp quickstart`): sized to finish within about 25 minutes on 2 CPU cores.
seed: 0
data_config: configs/data/default.yaml
num_scenes: 10000            # about 3 minutes; the tiny recipe overfits 1,600 training scenes
data_overrides: [render.width=128, render.height=128]   # what tiny_cpu's encoder reads: no resizing
workers: 2
train_config: configs/train/tiny_cpu.yaml
train_overrides: []         # tiny_cpu's own budget: 9,000 steps (18.0-19.7 minutes in the full runs on 2 cores)
eval_limit: 300
eval_batch_size: 32
eval_num_beams: 1
ramp_episodes: 2             # per task, level (L1-L4) and instruction variant, for each perceptor
ablate_episodes: 2
ramp_tasks: null
