# The quick start (`gcmp quickstart`): every stage in at most 25 minutes on the 2-core development
# machine, so tiny_cpu trains for 2,400 of its 9,000 steps on 4,000 scenes of the training mix.
# configs/quickstart/full.yaml is the same with the whole budget (1 h 02 min on that machine).
seed: 0
data_config: configs/data/mix.yaml
num_scenes: 4000             # 2,800 random + 1,200 suite scenes; a suite scene costs about 4x a random one
# The training mix: 70% random scenes rendered at 128x128 (what tiny_cpu's encoder reads: no
# resizing) and 30% scenes of the ramp_lite task suite, as its environment renders them (224x224,
# from configs/ramp/tasks.yaml: the perceptor trains on what it sees in the planner's episodes).
data_overrides: [render.width=128, render.height=128]
workers: 2
train_config: configs/train/tiny_cpu.yaml
train_overrides: [max_steps=2400]   # of tiny_cpu's 9,000 (full.yaml): 7.6 to 12.3 minutes on the 2-core machines measured
eval_limit: 300
eval_batch_size: 32
eval_num_beams: 1
ramp_episodes: 2             # per task, level (L1-L4) and instruction variant, for each perceptor
ablate_episodes: 2
ramp_tasks: null
threads: null               # the libraries' default: every core
smoke: false
