# Seconds of work on the 2-core development machine, for the quick start's estimates
# ("[2/5] train: ..., about 14 min"). Refitted to the stage times of the default quick start of
# 2026-12-20 (`gcmp quickstart --out runs/qsT`, configs/quickstart/default.yaml: 4,000 scenes of
# the training mix, 2,400 steps with the crops and 2,000 crop pretraining steps; data 112 s,
# training 863 s of which pretraining 224 s, evaluation 102 s, ramp_lite 192 s over 53
# task-levels, from its OUT/.stages/<stage>.json and the step-0 line of OUT/train/metrics.jsonl)
# and, for a step without the crops, to the default of 2026-12-19 (`runs/qs_base`: 2,400 steps in
# 366 s). While it runs, the quick start rescales what is left by how fast the finished stages went
# against these, so a shared or slower machine corrects itself: the 2-core machine of 2026-12-15
# ran the same kind of job about 2x slower (the 2,400-step default without the crops in 22 min
# 42 s), where today's default would take about 40 minutes.
# tests/quickstart checks that the default's estimate stays within 25 minutes.
command: 1.8            # start-up of one sub-command (interpreter and library imports)
ramp_command: 6.0       # start-up of one `ramp-lite` command (also SentenceBERT, the simulator)
scene: 0.055            # one scene of the mix (random 128x128, suite 224x224) with its expressions, per worker
train_fixed: 20.0       # a training run's start-up, validation and checkpoints
train_step: 0.143       # one step of configs/train/tiny_cpu.yaml on the mix (batch 16, 2 threads)
crop_step: 0.115        # what model.pointer.crops (224 px crops, 4 jittered copies) adds to a step
crop_pretrain_step: 0.112  # one crop_pretrain step (128 crops; pools cut from 4,096 scenes)
expression: 0.045       # one expression of one test split: GCMP's prediction, the baselines', scoring, the report
episode: 0.13           # one `ramp-lite run` episode (plan, simulate, check), at every level
perceive_episode: 0.4   # one `ramp-lite perceive` episode (plan both variants, one frame)
ablate_episode: 0.57    # one task x variant x episode of `ramp-lite ablate` (all its rows)
report: 5.0             # the report stage
