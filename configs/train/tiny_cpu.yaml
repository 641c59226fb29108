# A tiny GCMP (1.47M parameters) trained from scratch on 2 CPU cores in 18-20 minutes
# (9000 steps; 17.7 to 20.0 minutes in five runs on a 2-core machine), on a dataset of the default data
# config with 10,000 scenes. The decoder points at image patches (pointer location tokens),
# at a relation's anchor first, and each box is read from the pointed patch and refined from
# the pixels around it; answers are still BoxCodec text. What each ingredient gave,
# measured: docs/tiny_recipe.md.
# gcmp-train --config configs/train/tiny_cpu.yaml data_dir=DATA output_dir=runs/tiny
data_dir: ""
output_dir: runs/tiny_cpu
seed: 0
epochs: 20
max_steps: 9000            # the time budget: 18-20 minutes on 2 cores (10,000 steps took 20.4)
batch_size: 16
effective_batch_size: 16
mixed_precision: "no"
checkpoint_every: 500
keep_checkpoints: 2
flush_denormal: true       # without it, CPU steps slow down as weights get small
model:
  vision:
    name: vit_tiny_patch16_224
    pretrained: false
    layer: -2
    freeze: false
    model_kwargs: {img_size: 128, patch_size: 16, depth: 4, embed_dim: 96, num_heads: 3, mlp_ratio: 2.0}
  projector: {kind: mlp2x_gelu, layer_norm: true}
  lm:
    name: null
    t5_config: {d_model: 128, d_ff: 256, d_kv: 32, num_heads: 4, num_layers: 2, num_decoder_layers: 2,
                dropout_rate: 0.0, feed_forward_proj: gated-gelu}
    freeze: false
    lora: {enabled: false}
  tokenizer: null          # built from the training split's text into OUTPUT_DIR/tokenizer
  max_prompt_tokens: 48
  max_target_tokens: 96
  # pointer tokens over the 8x8 patches, boxes from a dense head trained on every object and
  # refined by a small CNN on the image crop; relations point at their anchor first, with a
  # position term relative to it; word match with two step-gated heads; set decoding
  pointer: {enabled: true, box_weight: 1.0, centre_weight: 1.0, max_targets: 8, word_match: true,
            refine: true, step_gate: true, word_match_heads: 2, anchors: true, relative: true,
            set_decoding: true}
  # per-patch colour/shape classes scored against the words' embeddings (free generator labels)
  aux: {enabled: true, weight: 0.5, tie_words: true}
# half the training expressions get one made-up word (3-7 letters) somewhere: the model learns
# to read past words it does not know (new phrasings: test_l4_templates simple 5.5% -> 64%)
data: {train_split: train, val_split: val, point_ratio: 0.2, num_workers: 0, pairs_per_image: 4, noise_words: 0.5}
optim:
  lr_projector: 1.0e-3
  lr_lm: 1.0e-3
  lr_vision: 1.0e-3
  lr_lora: 1.0e-3
  weight_decay: 0.01
  warmup_steps: 50
  min_lr_ratio: 0.1
  max_grad_norm: 1.0
eval: {every: 1000, val_samples: 64, num_beams: 1, max_new_tokens: 64}
tracking: {log_with: [], project: gcmp-tiny, log_every: 10}
