# `gcmp quickstart --smoke`: every stage on a few dozen scenes and a few training steps (tests).
seed: 0
data_config: configs/data/mix.yaml
num_scenes: 36
data_overrides: [render.width=128, render.height=128, "ramp_suite.task_weights={sweep_without_exceeding: 3}"]
workers: 1
train_config: configs/train/tiny_cpu.yaml
# the default's data mix and model (the crops, their pretraining, the class and same match, three refiner
# passes, owned cells, the growing refiner), so that
# every stage runs through the same code paths as the real quick start
train_overrides: [max_steps=4, eval.every=0, eval.val_samples=8, checkpoint_every=2, tracking.log_every=1,
                  model.aux.centre_cells=true, model.pointer.crops=true, model.pointer.crop_jitters=4,
                  model.pointer.crop_image_size=224, crop_pretrain.steps=2, model.pointer.crop_class_match=true,
                  model.pointer.refine_passes=3, model.pointer.crop_same_match=true, model.pointer.crop_proposals=12,
                  model.pointer.crop_nms=0.5, model.pointer.set_more=0.25, model.pointer.owned_cells=true,
                  model.pointer.refine_grow=true]
predict_overrides: [model.pointer.crop_fact_match=true]
eval_limit: 16
eval_batch_size: 16
eval_num_beams: 1
ramp_episodes: 1
ablate_episodes: 1
ramp_tasks: [visual_manipulation, spatial, knowledge]
threads: 1                  # tiny batches: a second thread costs more than it gives
smoke: true                 # the report says its figures mean nothing
