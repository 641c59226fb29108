# The training mix the quick start uses: configs/data/default.yaml's random scenes (70%) and the
# ramp_lite task suite's own scenes (30%: first frames of level-L1 episodes of the L1 tasks,
# laid out, settled and rendered by ramp_lite's environment with configs/ramp/tasks.yaml's env
# settings). The suite's asset catalogue (configs/ramp/assets.yaml) joins the dataset's, and
# its level-L3 objects (letter_R, diamond, hexagon, star; containers pallet, pan) are held out
# of every training split here, so a perceptor trained on this mix has never seen the objects
# of the suite's novel-object level; and the held-out objects and combinations of the dataset's
# own L2/L3 splits are ones the suite never shows (default.yaml's pentagon and red heart, blue
# triangle, green block, yellow cup are objects of the suite's L1 episodes: a perceptor that never
# saw them was asked for them there; `gcmp-data generate` refuses such a list). Everything else
# equals default.yaml.
# Every key not set here takes the default of gcmp.data_gen.config.DataConfig.
#   gcmp-data generate --config configs/data/mix.yaml --out DIR
seed: 0
num_scenes: 1000
scenes_per_chunk: 25
rows_per_file: 1000

scene:
  min_objects: 3
  max_objects: 8

render:
  width: 224
  height: 224
  shadow_size: 2048
  msaa_samples: 4
  min_visible_pixels: 50

expressions:
  per_scene: 8
  no_target_rate: 0.1
  multi_target_rate: 0.2
  spatial_margin: 0.03

sources:
  random: 0.7
  ramp_suite: 0.3

ramp_suite:
  tasks_file: null          # ramp_lite's configs/ramp/tasks.yaml
  tasks: null               # the L1 tasks, each equally often
  fractions: {train: 0.9, val: 0.05, test_suite: 0.05}
  moved: 0.0                # share of scenes shown after random moves of the robot (docs/dataset_format.md)
  max_moves: 2
  into: 0.5                 # chance that a move goes into a container rather than onto a free spot

splits:
  fractions:
    train: 0.8
    val: 0.05
    test: 0.05
    test_l2_combos: 0.035
    test_l3_objects: 0.035
    test_l4_templates: 0.03
  # L2: attribute-object combinations never seen in train/val/test (of assets the suite does not use).
  heldout_combos: [[arch, red], [pyramid, blue], [sphere, green], [tray, yellow]]
  # L3: objects never seen in train/val/test: two the suite does not use and the suite's L3 objects.
  heldout_objects: [cone, orange, letter_R, diamond, hexagon, star, pallet, pan]
  # L4: templates used only in test_l4_templates (one per reference type).
  heldout_templates: [simple_see, simple_bare, attr_same_every, spatial_ordinal_counting, spatial_between_that, know_all]
