# Seconds of work on the 2-core development machine, for the quick start's estimates
# ("[2/5] train: ..., about 12 min"). Refitted to the stage times of the 25-minute quick start of
# 2026-12-15 (`gcmp quickstart --out runs/qs25`, configs/quickstart/default.yaml: 4,000 scenes of
# the training mix, 2,400 steps; data 207 s, training 740 s, evaluation 128 s, ramp_lite 284 s
# over 53 task-levels, from its OUT/.stages/<stage>.json and OUT/logs/ramp.log). While it runs, the
# quick start rescales what is left by how fast the finished stages went against these, so a
# shared or faster machine corrects itself (the machine of 2026-12-18 ran the same job in 13 min
# 34 s: data 96 s, training 455 s, evaluation 88 s, ramp_lite 173 s; these stay the slower fit).
# tests/quickstart checks that the default's estimate stays within 25 minutes.
command: 1.8            # start-up of one sub-command (interpreter and library imports)
ramp_command: 6.0       # start-up of one `ramp-lite` command (also SentenceBERT, the simulator)
scene: 0.1              # one scene of the mix (random 128x128, suite 224x224) with its expressions, per worker
train_fixed: 20.0       # a training run's start-up, validation and checkpoints
train_step: 0.3         # one step of configs/train/tiny_cpu.yaml on the mix (batch 16, 2 threads)
expression: 0.06        # one expression of one test split: GCMP's prediction, the baselines', scoring, the report
episode: 0.2            # one `ramp-lite run` episode (plan, simulate, check), at every level
perceive_episode: 0.6   # one `ramp-lite perceive` episode (plan both variants, one frame)
ablate_episode: 0.85    # one task x variant x episode of `ramp-lite ablate` (all its rows)
report: 5.0             # the report stage
