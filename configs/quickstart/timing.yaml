# Seconds of work on the 2-core development machine, for the quick start's estimates
# ("[2/5] train: ..., about 18 min"). First fitted to the stage times of the 22 min 15 s quick start
# (`gcmp quickstart`: data 129 s, training 1,080 s, evaluation 43 s, ramp_lite 81 s; its
# OUT/.stages/<stage>.json); `scene` and `train_step` refitted to the 2026-12-15 run of the
# training mix (configs/data/mix.yaml, 6,000 scenes: data 248 s; training 5,161 CPU-s over
# 9,000 steps on a machine where the same commit trained 1.6x slower than before). While it runs, the quick start rescales what is left by how fast
# the finished stages went against these, so a shared or faster machine corrects itself.
command: 1.8            # start-up of one sub-command (interpreter and library imports)
ramp_command: 6.0       # start-up of one `ramp-lite` command (also SentenceBERT, the simulator)
scene: 0.08             # one scene of the mix (random 128x128, suite 224x224) with its expressions, per worker
train_fixed: 20.0       # a training run's start-up, validation and checkpoints
train_step: 0.29        # one step of configs/train/tiny_cpu.yaml on the mix (batch 16, 2 threads; CPU-s / 2)
expression: 0.0125      # one expression predicted by the trained tiny GCMP (about 80/s)
episode: 0.1            # one `ramp-lite run` episode (plan, simulate, check)
perceive_episode: 0.05  # one `ramp-lite perceive` episode (plan, one frame)
ablate_episode: 0.3     # one task x variant x episode of `ramp-lite ablate` (all its rows)
report: 5.0             # the report stage
