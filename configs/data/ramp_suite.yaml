# The ramp_lite task suite's own scenes: each scene is the first frame of an episode of a suite
# task, laid out by ramp_lite.tasks.Suite.episode and built, settled and rendered by ramp_lite's
# environment with the tasks file's env settings (objects, containers, distractors, table,
# camera, lighting and image size all come from configs/ramp/tasks.yaml, not from this file).
# Expressions are written by the same engine as for random scenes, planner phrasings included.
# Every key not set here takes the default of gcmp.data_gen.config.DataConfig.
#   gcmp-data generate --config configs/data/ramp_suite.yaml --out DIR --num-scenes 2000
# Mixed with random scenes (what the quick start trains on): configs/data/mix.yaml.
# The suite's level-L3 objects must be held out (splits.heldout_objects), and no object or
# combination the suite shows outside L3 may be (configs/data/mix.yaml).
seed: 0
num_scenes: 1000
scenes_per_chunk: 25
rows_per_file: 1000

sources:
  ramp_suite: 1.0

ramp_suite:
  tasks_file: null          # ramp_lite's configs/ramp/tasks.yaml
  tasks: null               # the L1 tasks, each equally often
  fractions: {train: 0.9, val: 0.05, test_suite: 0.05}
  moved: 0.0                # share of scenes shown after random moves of the robot (docs/dataset_format.md)
  max_moves: 2
  into: 0.5                 # chance that a move goes into a container rather than onto a free spot

expressions:
  per_scene: 8
  no_target_rate: 0.1
  multi_target_rate: 0.2
  spatial_margin: 0.03

splits:
  heldout_combos: [[arch, red], [pyramid, blue], [sphere, green], [tray, yellow]]
  heldout_objects: [cone, orange, letter_R, diamond, hexagon, star, pallet, pan]
