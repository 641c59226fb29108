# The quick start (`gcmp quickstart`): sized to finish within about 25 minutes on 2 CPU cores.
seed: 0
data_config: configs/data/default.yaml
num_scenes: 1500
workers: 2
train_config: configs/train/tiny_cpu.yaml
train_overrides: [max_steps=3000]   # about 10 minutes: measured 5.0-5.6 steps/s (batch 16) on 2 cores
eval_limit: 300
eval_batch_size: 32
eval_num_beams: 1
ramp_episodes: 5
ablate_episodes: 2
ramp_tasks: null
