# Default data config: the dataset the quick start and the tiny recipe use.
# Every key not set here takes the default of gcmp.data_gen.config.DataConfig
# (the full config is saved as config.yaml beside every generated dataset).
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

splits:
  fractions:
    train: 0.8
    val: 0.05
    test: 0.05
    test_l2_combos: 0.035
    test_l3_objects: 0.035
    test_l4_templates: 0.03
  # L2: attribute-object combinations never seen in train/val/test.
  heldout_combos: [[heart, red], [star, blue], [block, green], [cup, yellow]]
  # L3: objects never seen in train/val/test.
  heldout_objects: [pentagon, orange]
  # L4: templates used only in test_l4_templates (one per reference type).
  heldout_templates: [simple_see, simple_bare, attr_same_every, spatial_ordinal_counting, spatial_between_that, know_all]
